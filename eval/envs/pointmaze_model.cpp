// pointmaze_model.cpp — U-maze MJCF text and the numpy-RandomState init/goal sampler.
// Unfused multiply-adds so uniform() rounds like numpy (see mt19937_numpy.h).
#pragma GCC optimize("fp-contract=off")
#include "eval/envs/pointmaze_model.h"

#include <fmt/format.h>

#include "eval/envs/mt19937_numpy.h"

namespace jwm {

std::string pointmaze_mjcf() {
  // Row w of the layout is world x = w + 1, column h is world y = h + 1; 'G' (goal cell) is free.
  const char* rows[5] = {"#####", "#GOO#", "###O#", "#OOO#", "#####"};
  std::string walls;
  for (int w = 0; w < 5; ++w)
    for (int h = 0; h < 5; ++h)
      if (rows[w][h] == '#')
        walls += fmt::format(
            "    <geom conaffinity=\"1\" type=\"box\" name=\"wall_{}_{}\" material=\"wall\" pos=\"{} {} 0\" "
            "size=\"0.5 0.5 0.2\"/>\n",
            w, h, w + 1.0, h + 1.0);
  return R"(<mujoco model="point_maze">
  <compiler inertiafromgeom="true" angle="radian" coordinate="local"/>
  <option timestep="0.01" gravity="0 0 0" iterations="20" integrator="Euler"/>
  <default>
    <joint damping="1" limited="false"/>
    <geom friction=".5 .1 .1" density="1000" margin="0.002" condim="1" contype="2" conaffinity="1"/>
  </default>
  <asset>
    <texture type="2d" name="groundplane" builtin="checker" rgb1="0.2 0.3 0.4" rgb2="0.1 0.2 0.3" width="100" height="100"/>
    <texture name="skybox" type="skybox" builtin="gradient" rgb1=".4 .6 .8" rgb2="0 0 0" width="800" height="800"/>
    <material name="groundplane" texture="groundplane" texrepeat="20 20"/>
    <material name="wall" rgba=".7 .5 .3 1"/>
    <material name="target" rgba=".6 .3 .3 1"/>
  </asset>
  <visual>
    <headlight ambient=".4 .4 .4" diffuse=".8 .8 .8" specular="0.1 0.1 0.1"/>
    <map znear=".01"/>
    <quality shadowsize="2048"/>
  </visual>
  <worldbody>
    <geom name="ground" size="40 40 0.25" pos="0 0 -0.1" type="plane" contype="1" conaffinity="0" material="groundplane"/>
    <body name="particle" pos="1.2 1.2 0">
      <geom name="particle_geom" type="sphere" size="0.1" rgba="0.0 0.0 1.0 0.0" contype="1"/>
      <site name="particle_site" pos="0.0 0.0 0" size="0.2" rgba="0.3 0.6 0.3 1"/>
      <joint name="ball_x" type="slide" pos="0 0 0" axis="1 0 0"/>
      <joint name="ball_y" type="slide" pos="0 0 0" axis="0 1 0"/>
    </body>
    <site name="target_site" pos="0 0 0" size="0.2" material="target"/>
)" + walls + R"(  </worldbody>
  <actuator>
    <motor joint="ball_x" ctrlrange="-1.0 1.0" ctrllimited="true" gear="100"/>
    <motor joint="ball_y" ctrlrange="-1.0 1.0" ctrllimited="true" gear="100"/>
  </actuator>
</mujoco>
)";
}

bool pointmaze_in_sampler_region(double x, double y) {
  const bool arms = ((0.5 <= x && x <= 1.1) || (2.5 <= x && x <= 3.1)) && (0.5 <= y && y <= 3.1);
  const bool bridge = (1.1 < x && x < 2.5) && (2.5 <= y && y <= 3.1);
  return arms || bridge;
}

PointMazeInitGoal pointmaze_sample_init_goal(uint32_t seed) {
  NumpyRandomState rs(seed);
  auto generate_state = [&] {
    double x, y;
    do {
      x = rs.uniform(0.5, 3.1);
      y = rs.uniform(0.5, 3.1);
    } while (!pointmaze_in_sampler_region(x, y));
    const double vx = rs.uniform(-kPointMazeVelRange, kPointMazeVelRange);
    const double vy = rs.uniform(-kPointMazeVelRange, kPointMazeVelRange);
    return std::array<double, 4>{x, y, vx, vy};
  };
  PointMazeInitGoal ig;
  ig.init = generate_state();
  ig.goal = generate_state();
  return ig;
}

}  // namespace jwm
