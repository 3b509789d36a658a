// tabletop.cpp — the MuJoCo tabletop arm: an MJCF scene built in code (an actuated xyz + rotation end-
// effector with a 2-finger gripper over a table with a cube and an optional wall, DROID-like exterior
// cameras), 7-d cartesian delta actions at 4 Hz, the Metaworld-style reach / reach-wall tasks and the
// scripted experts. Design and deviations: docs/environments/tabletop.md.
#include <fmt/format.h>

#include <algorithm>
#include <cmath>
#include <cstring>

#include "base/check.h"
#include "base/rng.h"
#include "eval/envs/mujoco_render.h"
#include "eval/envs/policy.h"
#include "eval/envs/registry.h"
#include "eval/envs/tabletop_env.h"

namespace jwm {
namespace {

constexpr double kPi = 3.14159265358979323846;
constexpr double kTimestep = 0.005;
constexpr int kSubsteps = 50;            // 0.25 s per env step → 4 Hz, DROID's training rate
constexpr double kFingerTravel = 0.04;   // finger slide range (m); gripper closure g = q / travel
constexpr double kWallTop = 0.15;        // wall height above the table top (z = 0)
constexpr double kWallHalfY = 0.015;
constexpr int kNq = 15, kNv = 14;

double rng_range(uint64_t& s, double lo, double hi) { return lo + (hi - lo) * rng_uniform(s); }

// MuJoCo camera orientation (x right, y up, looking along −z) for a camera at p looking at t.
std::string lookat_xyaxes(std::array<double, 3> p, std::array<double, 3> t) {
  double f[3] = {t[0] - p[0], t[1] - p[1], t[2] - p[2]};
  const double fn = std::sqrt(f[0] * f[0] + f[1] * f[1] + f[2] * f[2]);
  for (double& v : f) v /= fn;
  double x[3] = {f[1], -f[0], 0};  // f × (0, 0, 1)
  const double xn = std::hypot(x[0], x[1]);
  x[0] /= xn, x[1] /= xn;
  const double y[3] = {-(f[1] * x[2] - f[2] * x[1]), -(f[2] * x[0] - f[0] * x[2]), -(f[0] * x[1] - f[1] * x[0])};
  return fmt::format("{:.6f} {:.6f} {:.6f} {:.6f} {:.6f} {:.6f}", x[0], x[1], x[2], y[0], y[1], y[2]);
}

struct CameraDef {
  const char* name;
  std::array<double, 3> pos, target;
};
// Exterior cameras facing the robot (whose base sits at x ≈ 0) from the two front corners of the table,
// like DROID's two exterior ZED cameras; ext1 = "left" (the loader's default view).
constexpr CameraDef kExtCams[2] = {{"ext1", {1.05, 0.55, 0.55}, {0.5, 0.0, 0.05}},
                                   {"ext2", {1.05, -0.55, 0.55}, {0.5, 0.0, 0.05}}};

std::string tabletop_xml() {
  std::string cams;
  for (const auto& c : kExtCams)
    cams += fmt::format(R"(<camera name="{}" pos="{} {} {}" xyaxes="{}" fovy="50"/>)", c.name, c.pos[0], c.pos[1],
                        c.pos[2], lookat_xyaxes(c.pos, c.target));
  const std::string wrist = lookat_xyaxes({0, -0.11, 0.1}, {0, 0.03, -0.04});
  return fmt::format(R"(<mujoco model="jwm_tabletop">
  <compiler angle="radian" inertiafromgeom="true" autolimits="true"/>
  <option timestep="{}" integrator="Euler" gravity="0 0 -9.81" cone="elliptic"/>
  <visual>
    <headlight ambient="0.35 0.35 0.35" diffuse="0.5 0.5 0.5" specular="0.1 0.1 0.1"/>
    <map znear="0.01"/>
    <quality shadowsize="0" offsamples="0"/>
  </visual>
  <asset>
    <texture name="wood" type="2d" builtin="checker" rgb1="0.58 0.44 0.30" rgb2="0.52 0.39 0.27" width="64" height="64"/>
    <material name="table" texture="wood" texrepeat="8 8"/>
    <texture name="floor" type="2d" builtin="checker" rgb1="0.26 0.26 0.29" rgb2="0.21 0.21 0.23" width="64" height="64"/>
    <material name="floor" texture="floor" texrepeat="10 10"/>
  </asset>
  <worldbody>
    <light pos="0.6 0.3 1.6" dir="-0.1 -0.2 -1" directional="true" diffuse="0.55 0.55 0.55" castshadow="false"/>
    <geom name="floor" type="plane" size="3 3 0.1" pos="0 0 -0.76" rgba="0.25 0.25 0.28 1"/>
    <geom name="table" type="box" size="0.45 0.55 0.02" pos="0.5 0 -0.02" rgba="0.56 0.42 0.29 1"/>
    <geom name="robot_base" type="cylinder" size="0.07 0.09" pos="0.0 0 0.09" rgba="0.2 0.2 0.22 1" contype="0" conaffinity="0"/>
    <geom name="wall" type="box" size="0.2 {} {}" pos="0.5 0 {}" rgba="0.72 0.74 0.80 1"/>
    <body name="hand" pos="0 0 0">
      <joint name="hx" type="slide" axis="1 0 0" range="0.15 0.85" damping="60"/>
      <joint name="hy" type="slide" axis="0 1 0" range="-0.45 0.45" damping="60"/>
      <joint name="hz" type="slide" axis="0 0 1" range="-0.01 0.5" damping="60"/>
      <joint name="rz" type="hinge" axis="0 0 1" range="-2.5 2.5" damping="1" armature="0.02"/>
      <joint name="ry" type="hinge" axis="0 1 0" range="-0.7 0.7" damping="1" armature="0.02"/>
      <joint name="rx" type="hinge" axis="1 0 0" range="-0.7 0.7" damping="1" armature="0.02"/>
      <site name="ee" pos="0 0 0" size="0.005" rgba="1 1 0 0"/>
      <geom name="palm" type="box" size="0.062 0.022 0.012" pos="0 0 0.072" rgba="0.16 0.16 0.18 1" mass="0.6"/>
      <geom name="wrist" type="cylinder" size="0.032 0.04" pos="0 0 0.124" rgba="0.86 0.86 0.88 1" mass="0.4"/>
      <geom name="forearm" type="capsule" size="0.03" fromto="0 0 0.17 -0.12 0 0.42" rgba="0.86 0.86 0.88 1" mass="0.05" contype="0" conaffinity="0"/>
      <camera name="wrist" pos="0 -0.11 0.1" xyaxes="{}" fovy="70"/>
      <body name="finger_l">
        <joint name="fl" type="slide" axis="-1 0 0" range="0 {}" damping="4"/>
        <geom name="finger_l" type="box" size="0.006 0.012 0.03" pos="0.05 0 0.03" rgba="0.32 0.32 0.35 1" mass="0.05" friction="1.5 0.01 0.0002"/>
      </body>
      <body name="finger_r">
        <joint name="fr" type="slide" axis="1 0 0" range="0 {}" damping="4"/>
        <geom name="finger_r" type="box" size="0.006 0.012 0.03" pos="-0.05 0 0.03" rgba="0.32 0.32 0.35 1" mass="0.05" friction="1.5 0.01 0.0002"/>
      </body>
    </body>
    <body name="cube" pos="0.5 0.2 0.025">
      <freejoint name="cube_free"/>
      <geom name="cube" type="box" size="0.025 0.025 0.025" mass="0.1" rgba="0.85 0.2 0.15 1" friction="1.5 0.01 0.0002"/>
    </body>
    {}
  </worldbody>
  <actuator>
    <position name="ahx" joint="hx" kp="800" ctrlrange="0.15 0.85"/>
    <position name="ahy" joint="hy" kp="800" ctrlrange="-0.45 0.45"/>
    <position name="ahz" joint="hz" kp="800" ctrlrange="-0.01 0.5"/>
    <position name="arz" joint="rz" kp="10" ctrlrange="-2.5 2.5"/>
    <position name="ary" joint="ry" kp="10" ctrlrange="-0.7 0.7"/>
    <position name="arx" joint="rx" kp="10" ctrlrange="-0.7 0.7"/>
    <position name="afl" joint="fl" kp="300" ctrlrange="0 {}"/>
    <position name="afr" joint="fr" kp="300" ctrlrange="0 {}"/>
  </actuator>
</mujoco>
)",
                     kTimestep, kWallHalfY, kWallTop / 2, kWallTop / 2, wrist, kFingerTravel, kFingerTravel, cams,
                     kFingerTravel, kFingerTravel);
}

Mat3 mat_mul(const Mat3& a, const Mat3& b) {
  Mat3 r{};
  for (int i = 0; i < 3; ++i)
    for (int j = 0; j < 3; ++j)
      for (int k = 0; k < 3; ++k) r[i * 3 + j] += a[i * 3 + k] * b[k * 3 + j];
  return r;
}
Mat3 mat_transpose(const Mat3& a) {
  return {a[0], a[3], a[6], a[1], a[4], a[7], a[2], a[5], a[8]};
}

class TabletopEnvImpl final : public TabletopEnv {
 public:
  explicit TabletopEnvImpl(TabletopTask task) : task_(task) {
    m_.reset(mujoco_model_from_xml(tabletop_xml()));
    d_.reset(mj_makeData(m_.get()));
    JWM_CHECK(m_->nq == kNq && m_->nv == kNv, "tabletop: model has nq={} nv={}, expected {} {}", m_->nq, m_->nv, kNq,
              kNv);
    wall_geom_ = mj_name2id(m_.get(), mjOBJ_GEOM, "wall");
    hand_body_ = mj_name2id(m_.get(), mjOBJ_BODY, "hand");
    cube_body_ = mj_name2id(m_.get(), mjOBJ_BODY, "cube");
    for (int i = 0; i < 3; ++i) wall_pos_[i] = m_->geom_pos[3 * wall_geom_ + i];
    spec_.name = "tabletop";
    spec_.action_dim = 7;
    spec_.proprio_dim = 7;
    spec_.state_dim = kTabletopStateDim;
    spec_.control_hz = 1.0 / (kTimestep * kSubsteps);
    spec_.render_size = 224;
    spec_.max_episode_steps = 100;
    reset(0);
  }

  const EnvSpec& spec() const override { return spec_; }
  TabletopTask task() const override { return task_; }
  void reset(uint64_t seed) override { set_state(sample_init_goal(seed).init_state); }

  void set_state(std::span<const double> s) override {
    JWM_CHECK(s.size() == kTabletopStateDim, "tabletop: state has {} values, expected {}", s.size(), kTabletopStateDim);
    for (double v : s) JWM_CHECK(std::isfinite(v), "tabletop: state contains a non-finite value");
    mj_resetData(m_.get(), d_.get());
    std::copy(s.begin(), s.begin() + kNq, d_->qpos);
    std::copy(s.begin() + kNq, s.begin() + kNq + kNv, d_->qvel);
    set_wall(s[kNq + kNv] > 0.5);
    // Hold the current pose until the first action arrives.
    for (int i = 0; i < 6; ++i) d_->ctrl[i] = d_->qpos[i];
    d_->ctrl[6] = d_->qpos[6];
    d_->ctrl[7] = d_->qpos[7];
    mj_forward(m_.get(), d_.get());
    // mj_forward normalizes the cube quaternion in place; keep the caller's exact values (the next
    // mj_step normalizes them again) so set_state/state round-trips bit for bit.
    std::copy(s.begin(), s.begin() + kNq, d_->qpos);
  }

  std::vector<double> state() const override {
    std::vector<double> s(kTabletopStateDim);  // (30) qpos, qvel, wall flag
    std::copy(d_->qpos, d_->qpos + kNq, s.begin());
    std::copy(d_->qvel, d_->qvel + kNv, s.begin() + kNq);
    s[kNq + kNv] = wall_ ? 1.0 : 0.0;
    return s;
  }

  std::vector<double> proprio() const override {
    const double* p = d_->xpos + 3 * hand_body_;
    Mat3 r;
    std::copy(d_->xmat + 9 * hand_body_, d_->xmat + 9 * hand_body_ + 9, r.begin());
    const auto e = mat_to_euler_xyz(r);
    const double g = std::clamp((d_->qpos[6] + d_->qpos[7]) / (2 * kFingerTravel), 0.0, 1.0);
    return {p[0], p[1], p[2], e[0], e[1], e[2], g};
  }

  void step(std::span<const double> a) override {
    JWM_CHECK(a.size() == 7, "tabletop: action has {} values, expected 7", a.size());
    for (double v : a) JWM_CHECK(std::isfinite(v), "tabletop: action contains a non-finite value");
    const auto pose = proprio();
    const auto t = pose_apply_delta(pose, a);
    const double tgt[8] = {t[0], t[1], t[2], t[5], t[4], t[3], kFingerTravel * t[6], kFingerTravel * t[6]};
    for (int i = 0; i < 8; ++i) {
      const double lo = m_->actuator_ctrlrange[2 * i], hi = m_->actuator_ctrlrange[2 * i + 1];
      d_->ctrl[i] = std::clamp(tgt[i], lo, hi);
    }
    for (int k = 0; k < kSubsteps; ++k) {
      // Gravity (and Coriolis) compensation of the arm and fingers, as a real arm's controller does.
      for (int i = 0; i < 8; ++i) d_->qfrc_applied[i] = d_->qfrc_bias[i];
      mj_step(m_.get(), d_.get());
    }
    mj_forward(m_.get(), d_.get());  // kinematics of the final state for proprio/render
    for (int i = 0; i < kNq; ++i)
      JWM_CHECK(std::isfinite(d_->qpos[i]), "tabletop: simulation diverged (qpos[{}] is not finite)", i);
  }

  void render(uint8_t* rgb, int h, int w) override { render_camera(rgb, "ext1", h, w); }

  void render_camera(uint8_t* rgb, const std::string& camera, int h, int w) override {
    JWM_CHECK(h > 0 && w > 0, "tabletop: render size {}x{} must be positive", h, w);
    if (!renderer_ || renderer_->max_h() < h || renderer_->max_w() < w) {
      const int s = std::max({h, w, spec_.render_size});
      renderer_.reset();
      renderer_ = std::make_unique<MujocoRenderer>(m_.get(), s, s);
    }
    renderer_->render_camera(rgb, d_.get(), camera, h, w, /*flip_vertical=*/true);
  }

  std::array<double, 6> camera_pose(const std::string& camera) const override {
    const int id = mj_name2id(m_.get(), mjOBJ_CAMERA, camera.c_str());
    JWM_CHECK(id >= 0, "tabletop: no camera named '{}' (expected ext1, ext2, wrist)", camera);
    Mat3 r;
    std::copy(d_->cam_xmat + 9 * id, d_->cam_xmat + 9 * id + 9, r.begin());
    const auto e = mat_to_euler_xyz(r);
    const double* p = d_->cam_xpos + 3 * id;
    return {p[0], p[1], p[2], e[0], e[1], e[2]};
  }

  std::array<double, 3> cube_pos() const override {
    const double* p = d_->xpos + 3 * cube_body_;
    return {p[0], p[1], p[2]};
  }
  double cube_yaw() const override {
    const double* r = d_->xmat + 9 * cube_body_;
    return std::atan2(r[3], r[0]);
  }

  bool success(std::span<const double> g) const override {
    JWM_CHECK(g.size() == kTabletopStateDim, "tabletop: goal state has {} values, expected {}", g.size(),
              kTabletopStateDim);
    // The hand body origin is the end-effector point and its slide joints are world-aligned, so the goal's
    // end-effector xyz is its qpos[0:3].
    const auto p = proprio();
    return std::hypot(p[0] - g[0], p[1] - g[1], p[2] - g[2]) < kTabletopReachTol;
  }

  EpisodeInit sample_init_goal(uint64_t seed) override;
  std::vector<double> expert_act(std::span<const double> g) const override {
    JWM_CHECK(g.size() == kTabletopStateDim, "tabletop: goal state has {} values, expected {}", g.size(),
              kTabletopStateDim);
    return TabletopReachExpert({g[0], g[1], g[2]}).act(*this);  // the goal's end-effector xyz is its qpos[0:3]
  }

 private:
  void set_wall(bool on) {
    wall_ = on;
    // An absent wall is parked under the floor with collisions off; the model copy is this env's own.
    m_->geom_pos[3 * wall_geom_ + 2] = on ? wall_pos_[2] : -5.0;
    m_->geom_contype[wall_geom_] = on ? 1 : 0;
    m_->geom_conaffinity[wall_geom_] = on ? 1 : 0;
  }

  TabletopTask task_;
  EnvSpec spec_;
  MujocoModelPtr m_;
  MujocoDataPtr d_;
  std::unique_ptr<MujocoRenderer> renderer_;
  int wall_geom_ = -1, hand_body_ = -1, cube_body_ = -1;
  double wall_pos_[3] = {0, 0, 0};
  bool wall_ = false;
};

// Builds a state from hand pose / cube pose / wall flag.
std::vector<double> make_state(std::array<double, 3> hand, double yaw, double grip, std::array<double, 3> cube,
                               double cube_yaw, bool wall) {
  std::vector<double> s(kTabletopStateDim, 0.0);
  s[0] = hand[0], s[1] = hand[1], s[2] = hand[2];
  s[3] = yaw;  // rz; ry = rx = 0
  s[6] = s[7] = kFingerTravel * grip;
  s[8] = cube[0], s[9] = cube[1], s[10] = cube[2];
  s[11] = std::cos(cube_yaw / 2), s[14] = std::sin(cube_yaw / 2);
  s[kNq + kNv] = wall ? 1.0 : 0.0;
  return s;
}

// Metaworld-style episode: a start, a goal position, and the goal *state* produced by the scripted
// expert (100 env steps at most, stopping once within 1 cm), so the goal frame is a reachable hand pose.
EpisodeInit TabletopEnvImpl::sample_init_goal(uint64_t seed) {
  uint64_t r = seed ^ 0x7461626c65746f70ull;  // "tabletop"
  const bool wall = task_ == TabletopTask::reach_wall || (task_ == TabletopTask::mixed && rng_uniform(r) < 0.5);
  std::array<double, 3> hand, goal;
  if (wall) {
    const double side = rng_uniform(r) < 0.5 ? -1.0 : 1.0;
    hand = {rng_range(r, 0.35, 0.65), side * rng_range(r, 0.1, 0.25), rng_range(r, 0.04, 0.12)};
    goal = {rng_range(r, 0.35, 0.65), -side * rng_range(r, 0.1, 0.25), rng_range(r, 0.04, 0.12)};
  } else {
    hand = {rng_range(r, 0.35, 0.65), rng_range(r, -0.25, 0.25), rng_range(r, 0.05, 0.25)};
    goal = {rng_range(r, 0.35, 0.65), rng_range(r, -0.25, 0.25), rng_range(r, 0.05, 0.25)};
  }
  const double yaw = rng_range(r, -0.4, 0.4);
  std::array<double, 3> cube{};
  for (int tries = 0; tries < 100; ++tries) {
    cube = {rng_range(r, 0.33, 0.67), rng_range(r, -0.28, 0.28), 0.025};
    const bool clear_hand = std::hypot(cube[0] - hand[0], cube[1] - hand[1]) > 0.1;
    const bool clear_goal = std::hypot(cube[0] - goal[0], cube[1] - goal[1]) > 0.1;
    const bool clear_wall = !wall || std::fabs(cube[1]) > 0.07;
    if (clear_hand && clear_goal && clear_wall) break;
  }
  const double cyaw = rng_range(r, -kPi, kPi);
  EpisodeInit e;
  e.init_state = make_state(hand, yaw, 0.0, cube, cyaw, wall);
  // Roll the expert on this env (its state is restored by the caller's set_state/reset anyway).
  set_state(e.init_state);
  TabletopReachExpert expert(goal);
  for (int t = 0; t < spec_.max_episode_steps; ++t) {
    const auto p = proprio();
    if (std::hypot(p[0] - goal[0], p[1] - goal[1], p[2] - goal[2]) < 0.01) break;
    step(expert.act(*this));
  }
  e.goal_state = state();
  set_state(e.init_state);
  return e;
}

}  // namespace

Mat3 euler_xyz_to_mat(double ax, double ay, double az) {
  const double cx = std::cos(ax), sx = std::sin(ax), cy = std::cos(ay), sy = std::sin(ay), cz = std::cos(az),
               sz = std::sin(az);
  const Mat3 rx = {1, 0, 0, 0, cx, -sx, 0, sx, cx}, ry = {cy, 0, sy, 0, 1, 0, -sy, 0, cy},
             rz = {cz, -sz, 0, sz, cz, 0, 0, 0, 1};
  return mat_mul(rz, mat_mul(ry, rx));  // extrinsic x, then y, then z
}

std::array<double, 3> mat_to_euler_xyz(const Mat3& r) {
  const double ay = std::asin(std::clamp(-r[6], -1.0, 1.0));
  return {std::atan2(r[7], r[8]), ay, std::atan2(r[3], r[0])};
}

std::array<double, 7> pose_apply_delta(std::span<const double> pose, std::span<const double> d) {
  const Mat3 r = euler_xyz_to_mat(pose[3], pose[4], pose[5]);
  const Mat3 rd = euler_xyz_to_mat(d[3], d[4], d[5]);
  const auto e = mat_to_euler_xyz(mat_mul(rd, r));
  return {pose[0] + d[0], pose[1] + d[1], pose[2] + d[2], e[0], e[1], e[2], std::clamp(pose[6] + d[6], 0.0, 1.0)};
}

std::array<double, 7> pose_delta(std::span<const double> p0, std::span<const double> p1) {
  const Mat3 r0 = euler_xyz_to_mat(p0[3], p0[4], p0[5]), r1 = euler_xyz_to_mat(p1[3], p1[4], p1[5]);
  const auto e = mat_to_euler_xyz(mat_mul(r1, mat_transpose(r0)));
  return {p1[0] - p0[0], p1[1] - p0[1], p1[2] - p0[2], e[0], e[1], e[2], p1[6] - p0[6]};
}

std::unique_ptr<TabletopEnv> tabletop_make(TabletopTask task) { return std::make_unique<TabletopEnvImpl>(task); }
std::unique_ptr<Env> env_make_tabletop() { return tabletop_make(TabletopTask::mixed); }

namespace {
std::array<double, 3> clip_norm(std::array<double, 3> v, double maxn) {
  const double n = std::hypot(v[0], v[1], v[2]);
  if (n > maxn)
    for (double& x : v) x *= maxn / n;
  return v;
}
constexpr double kMaxStep = 0.06;  // m per env step (0.24 m/s)
}  // namespace

std::vector<double> TabletopReachExpert::act(const TabletopEnv& env) const {
  const auto p = env.proprio();
  std::array<double, 3> tgt = goal_;
  const bool wall = env.state()[kNq + kNv] > 0.5;
  constexpr double kClearY = 0.075, kClearZ = kWallTop + 0.07;
  const bool crossed = p[1] * goal_[1] > 0 && std::fabs(p[1]) > kClearY;
  if (wall && !crossed) {
    if (p[2] < kClearZ - 0.02) {
      // Rise first, backing off the wall if already above/next to it.
      const double side = p[1] >= 0 ? 1.0 : -1.0;
      tgt = {p[0], std::fabs(p[1]) < kClearY ? side * (kClearY + 0.02) : p[1], kClearZ + 0.01};
    } else {
      tgt = {goal_[0], goal_[1], kClearZ + 0.01};
    }
  }
  const auto d = clip_norm({tgt[0] - p[0], tgt[1] - p[1], tgt[2] - p[2]}, kMaxStep);
  return {d[0], d[1], d[2], 0, 0, 0, 0};
}

TabletopGraspScript::TabletopGraspScript(const TabletopEnv& env, uint64_t seed, double noise_m)
    : rng_(seed), noise_(noise_m) {
  lift_z_ = rng_range(rng_, 0.12, 0.3);
  carry_dx_ = rng_range(rng_, -0.12, 0.12);
  carry_dy_ = rng_range(rng_, -0.15, 0.15);
  cube0_ = env.cube_pos();
  // Align the fingers with a cube face: the cube's yaw modulo π/2, nearest to the hand's yaw.
  const double hand_yaw = env.proprio()[5];
  double y = env.cube_yaw();
  while (y - hand_yaw > kPi / 4) y -= kPi / 2;
  while (y - hand_yaw < -kPi / 4) y += kPi / 2;
  yaw_ = y;
}

std::vector<double> TabletopGraspScript::act(const TabletopEnv& env) {
  const auto p = env.proprio();
  const auto c = phase_ == 0 ? env.cube_pos() : cube0_;
  if (phase_ == 0) cube0_ = c;
  std::array<double, 3> tgt{};
  double grip = 0;
  const double grasp_z = 0.008;  // fingertips just above the table, fingers around the cube's centre
  switch (phase_) {
    case 0: tgt = {c[0], c[1], c[2] + 0.13}; grip = 0; break;   // above the cube
    case 1: tgt = {c[0], c[1], grasp_z}; grip = 0; break;         // descend
    case 2: tgt = {c[0], c[1], grasp_z}; grip = 1; break;         // close
    case 3: tgt = {c[0], c[1], lift_z_}; grip = 1; break;         // lift
    case 4: tgt = {c[0] + carry_dx_, c[1] + carry_dy_, lift_z_}; grip = 1; break;  // carry
    default: tgt = {p[0], p[1], p[2]}; grip = 1; break;           // hold
  }
  const double err = std::hypot(tgt[0] - p[0], tgt[1] - p[1], tgt[2] - p[2]);
  const double yaw_err = std::remainder(yaw_ - p[5], 2 * kPi);
  ++phase_steps_;
  const bool done = (phase_ == 2) ? phase_steps_ >= 3 : (err < 0.012 && std::fabs(yaw_err) < 0.05) || phase_steps_ > 30;
  if (done && phase_ < 5) phase_ += 1, phase_steps_ = 0;
  const auto d = clip_norm({tgt[0] - p[0], tgt[1] - p[1], tgt[2] - p[2]}, kMaxStep);
  std::vector<double> a = {d[0], d[1], d[2], 0, 0, std::clamp(yaw_err, -0.15, 0.15), std::clamp(grip - p[6], -1.0, 1.0)};
  // Rotation deltas about x/y keep the fingers vertical (counter any tilt).
  a[3] = std::clamp(-p[3], -0.1, 0.1);
  a[4] = std::clamp(-p[4], -0.1, 0.1);
  if (noise_ > 0) {
    for (int i = 0; i < 3; ++i) a[i] += noise_ * rng_normal(rng_);
    for (int i = 3; i < 6; ++i) a[i] += 3 * noise_ * rng_normal(rng_);
  }
  return a;
}

namespace {
// `jwm gen-data --env tabletop` (trajectory format). Scenes without the wall get the grasp-lift script of the
// DROID recorder; scenes with the wall (half of the mixed env's resets) get reach episodes that go back and
// forth over it between random goals, so models trained on the data have seen the reach-wall task's motion.
class TabletopDataPolicy final : public DataPolicy {
 public:
  explicit TabletopDataPolicy(const DataPolicyOptions& o) : o_(o) {}
  void begin_episode(Env& env, uint64_t episode_seed) override {
    auto* t = dynamic_cast<TabletopEnv*>(&env);
    JWM_CHECK(t != nullptr, "tabletop data policy: env '{}' is not the tabletop arm", env.spec().name);
    rng_ = episode_seed ^ 0x6772617370ull;
    const double levels[4] = {0, 0.003, 0.006, 0.01};
    noise_ = o_.noise >= 0 ? o_.noise : levels[rng_splitmix64(rng_) % 4];
    wall_ = env.state()[kNq + kNv] > 0.5;
    script_.reset();
    if (wall_)
      next_goal(env.proprio()[1]);
    else
      script_ = std::make_unique<TabletopGraspScript>(*t, rng_splitmix64(rng_), noise_);
  }
  std::vector<double> act(Env& env) override {
    auto& t = static_cast<TabletopEnv&>(env);
    if (script_) return script_->act(t);
    const auto p = t.proprio();
    if (std::hypot(p[0] - goal_[0], p[1] - goal_[1], p[2] - goal_[2]) < 0.02) next_goal(p[1]);
    auto a = TabletopReachExpert(goal_).act(t);
    for (int i = 0; i < 3; ++i) a[i] += noise_ * rng_normal(rng_);
    return a;
  }
  int64_t episode_steps() const override { return o_.steps > 0 ? o_.steps : 48; }

 private:
  void next_goal(double hand_y) {  // a low goal on the other side of the wall
    const double side = hand_y >= 0 ? -1.0 : 1.0;
    goal_ = {rng_range(rng_, 0.35, 0.65), side * rng_range(rng_, 0.1, 0.25), rng_range(rng_, 0.04, 0.14)};
  }
  DataPolicyOptions o_;
  std::unique_ptr<TabletopGraspScript> script_;
  uint64_t rng_ = 0;
  double noise_ = 0;
  bool wall_ = false;
  std::array<double, 3> goal_{};
};
}  // namespace

std::unique_ptr<DataPolicy> data_policy_tabletop(const DataPolicyOptions& o) {
  return std::make_unique<TabletopDataPolicy>(o);
}

// The tabletop arm's row of the registry (registry.h): 200 reference episodes (ours: the reference has no such
// dataset) and two reach tasks whose goals the scripted reach expert sets. Their protocol is Metaworld reach's:
// 100 env steps, replan every 3 model actions, 15 CEM iterations, 48 episodes; no reference DATA_STATS (identity).
EnvInfo env_info_tabletop() {
  const TaskBudget reach_budget{.episodes = 48, .max_steps = 100, .act_steps = 3, .planner_iterations = 15};
  const TaskStats identity{.action_mean = std::vector<float>(7, 0.0f),
                           .action_std = std::vector<float>(7, 1.0f),
                           .proprio_mean = std::vector<float>(7, 0.0f),
                           .proprio_std = std::vector<float>(7, 1.0f)};
  auto reach_task = [&](const char* name, std::unique_ptr<Env> (*make)()) {
    return TaskInfo{.name = name,
                    .make = make,
                    .goal_source = GoalSource::expert,
                    .dist_dims = 3,  // hand xyz
                    .success_dist = kTabletopReachTol,
                    .budget = reach_budget,
                    .stats = identity,
                    // state (30): qpos (hand x y z, ...), qvel, wall flag
                    .probe_targets = {{"hand_x", 0}, {"hand_y", 1}, {"hand_z", 2}}};
  };
  return {.name = "tabletop",
          .make = env_make_tabletop,
          .data_policy = data_policy_tabletop,
          .reference_episodes = 200,
          .state_dim = kTabletopStateDim,
          .tasks = {reach_task("tabletop-reach", [] { return std::unique_ptr<Env>(tabletop_make(TabletopTask::reach)); }),
                    reach_task("tabletop-reach-wall",
                               [] { return std::unique_ptr<Env>(tabletop_make(TabletopTask::reach_wall)); })}};
}

}  // namespace jwm
