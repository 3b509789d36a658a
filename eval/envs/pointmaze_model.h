// pointmaze_model.h — the D4RL maze2d U-maze (environments.md §2.1) as an MJCF string, plus the
// reference's init/goal sampler. eval/envs/pointmaze.cpp builds the Env on top of these.
// defines: pointmaze_mjcf, pointmaze_sample_init_goal, pointmaze_in_sampler_region, kPointMaze* constants
#pragma once
#include <array>
#include <cstdint>
#include <string>

namespace jwm {

inline constexpr int kPointMazeFrameSkip = 5;       // mj_steps per env step (DINO-WM frame_skip)
inline constexpr double kPointMazeVelClip = 5.0;    // |qvel| clipped before every env step
inline constexpr double kPointMazeSuccessDist = 0.5;
inline constexpr double kPointMazeVelRange = 5.2262554;  // STATE_RANGES velocity bound of the sampler
inline constexpr int kPointMazeRender = 224;

// maze_model.py::point_maze(U_MAZE): 18 wall boxes at world (w+1, h+1), a point mass on two slide joints
// starting at world (1.2, 1.2), Euler at h = 0.01, motors with gear 100.
std::string pointmaze_mjcf();

// sample_random_init_goal_states(seed): np.random.RandomState(seed); per state, rejection-sample
// (x, y) ~ U(0.5, 3.1)² into the U, then vx, vy ~ U(±5.2262554); init first, then goal. (x, y, vx, vy).
struct PointMazeInitGoal {
  std::array<double, 4> init, goal;
};
PointMazeInitGoal pointmaze_sample_init_goal(uint32_t seed);

// The sampler's acceptance region (qpos coordinates).
bool pointmaze_in_sampler_region(double x, double y);

}  // namespace jwm
