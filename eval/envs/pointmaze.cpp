// pointmaze.cpp — the PointMaze U-maze environment (D4RL maze2d as used by DINO-WM / JEPA-WMs) on
// MuJoCo 2.2.2, rendered top-down through the shared OSMesa renderer; and its uniform-random data policy.
// Step (environments.md §2.3): u = clip(a, ±1); qvel = clip(qvel, ±5) + mj_forward; ctrl = u; 5 × mj_step.
#include <algorithm>
#include <cmath>

#include "base/check.h"
#include "eval/envs/mt19937_numpy.h"
#include "eval/envs/mujoco_render.h"
#include "eval/envs/pointmaze_model.h"
#include "eval/envs/policy.h"
#include "eval/envs/registry.h"

namespace jwm {
namespace {

// Free space of the ball centre in qpos coordinates (environments.md §2.2: walls at integer world
// coordinates, world = qpos + 1.2, ball radius 0.1), widened by kFreeTol for the soft contacts' penetration
// (~0.0015 at rest, more during an impact). A start state outside it would begin inside a wall.
constexpr double kFreeTol = 0.05;
constexpr double kFreeLo = 0.4 - kFreeTol, kFreeHi = 3.2 + kFreeTol;
constexpr double kBlockXLo = 1.2 + kFreeTol, kBlockXHi = 2.4 - kFreeTol, kBlockYHi = 2.4 - kFreeTol;
// Velocities are clipped to ±5 before every step; a state beyond ±100 is not one the maze produces.
constexpr double kStateVelMax = 100;

bool pointmaze_in_free_space(double x, double y) {
  if (x < kFreeLo || x > kFreeHi || y < kFreeLo || y > kFreeHi) return false;
  return !(x > kBlockXLo && x < kBlockXHi && y < kBlockYHi);
}

class PointMazeEnv final : public Env {
 public:
  PointMazeEnv() : m_(mujoco_model_from_xml(pointmaze_mjcf())), d_(mj_makeData(m_.get())) {
    spec_.name = "pointmaze";
    spec_.action_dim = 2;
    spec_.proprio_dim = 4;
    spec_.state_dim = 4;
    spec_.control_hz = 1.0 / (m_->opt.timestep * kPointMazeFrameSkip);  // 20 Hz
    spec_.render_size = kPointMazeRender;
    spec_.max_episode_steps = 30;
    // with_target=False: set_marker parks the target site at (11, 11, 0), outside the camera's view.
    const int tsid = mj_name2id(m_.get(), mjOBJ_SITE, "target_site");
    JWM_CHECK(tsid >= 0, "pointmaze: model has no target_site");
    m_->site_pos[3 * tsid + 0] = 11;
    m_->site_pos[3 * tsid + 1] = 11;
    m_->site_pos[3 * tsid + 2] = 0;
    mj_forward(m_.get(), d_.get());
    // Free camera of prepare_for_render: lookat = median of geom_xpos = (3, 3, 0), distance = stat.extent,
    // straight down (image right = world +x, framebuffer row 0 = world -y side).
    mjv_defaultCamera(&cam_);
    cam_.type = mjCAMERA_FREE;
    cam_.lookat[0] = 3;
    cam_.lookat[1] = 3;
    cam_.lookat[2] = 0;
    cam_.distance = m_->stat.extent;
    cam_.azimuth = 90;
    cam_.elevation = -90;
  }
  const EnvSpec& spec() const override { return spec_; }

  void reset(uint64_t seed) override {
    const PointMazeInitGoal ig = pointmaze_sample_init_goal(seed32(seed));
    mj_resetData(m_.get(), d_.get());
    set_state(ig.init);
  }
  void set_state(std::span<const double> s) override {
    JWM_CHECK(s.size() == 4, "pointmaze: state has {} values, expected 4 (x, y, vx, vy)", s.size());
    for (double v : s) JWM_CHECK(std::isfinite(v), "pointmaze: state has a non-finite value ({})", v);
    JWM_CHECK(pointmaze_in_free_space(s[0], s[1]),
              "pointmaze: state position ({}, {}) is inside a wall or outside the maze: expected x, y in [{}, {}] and "
              "not inside the inner block x in ({}, {}), y < {}",
              s[0], s[1], kFreeLo, kFreeHi, kBlockXLo, kBlockXHi, kBlockYHi);
    for (int i = 2; i < 4; ++i)
      JWM_CHECK(std::abs(s[i]) <= kStateVelMax, "pointmaze: state velocity {} out of range: expected |v| <= {}", s[i],
                kStateVelMax);
    d_->qpos[0] = s[0];
    d_->qpos[1] = s[1];
    d_->qvel[0] = s[2];
    d_->qvel[1] = s[3];
    mj_forward(m_.get(), d_.get());
  }
  std::vector<double> state() const override { return {d_->qpos[0], d_->qpos[1], d_->qvel[0], d_->qvel[1]}; }
  std::vector<double> proprio() const override { return state(); }

  void step(std::span<const double> a) override {
    JWM_CHECK(a.size() == 2, "pointmaze: action has {} values, expected 2", a.size());
    // Finite actions are clipped to [-1, 1] as the reference does (np.clip in step); non-finite ones are refused.
    for (double v : a) JWM_CHECK(std::isfinite(v), "pointmaze: action has a non-finite value ({})", v);
    // clip_velocity() goes through set_state, i.e. with an mj_forward.
    d_->qvel[0] = std::clamp(d_->qvel[0], -kPointMazeVelClip, kPointMazeVelClip);
    d_->qvel[1] = std::clamp(d_->qvel[1], -kPointMazeVelClip, kPointMazeVelClip);
    mj_forward(m_.get(), d_.get());
    d_->ctrl[0] = std::clamp(a[0], -1.0, 1.0);
    d_->ctrl[1] = std::clamp(a[1], -1.0, 1.0);
    // No mj_forward after the substeps: like mujoco-py, the next render shows the kinematics computed at
    // the start of the last mj_step (a one-substep lag of the drawn ball).
    for (int k = 0; k < kPointMazeFrameSkip; ++k) mj_step(m_.get(), d_.get());
  }

  void render(uint8_t* rgb, int h, int w) override {
    JWM_CHECK(h > 0 && w > 0, "pointmaze: render size {}x{} must be positive", h, w);
    if (!renderer_ || renderer_->max_h() < h || renderer_->max_w() < w) {
      renderer_.reset();
      renderer_ = std::make_unique<MujocoRenderer>(m_.get(), std::max(h, kPointMazeRender), std::max(w, kPointMazeRender));
    }
    // mujoco-py's read_pixels is not flipped and DINO-WM stores it as is: keep mjr_readPixels order.
    renderer_->render(rgb, d_.get(), cam_, h, w, /*flip_vertical=*/false);
  }

  bool success(std::span<const double> g) const override {
    JWM_CHECK(g.size() >= 2, "pointmaze: goal state has {} values, expected 4", g.size());
    const double dx = g[0] - d_->qpos[0], dy = g[1] - d_->qpos[1];
    return std::sqrt(dx * dx + dy * dy) < kPointMazeSuccessDist;
  }
  EpisodeInit sample_init_goal(uint64_t seed) override {
    const PointMazeInitGoal ig = pointmaze_sample_init_goal(seed32(seed));
    return {{ig.init.begin(), ig.init.end()}, {ig.goal.begin(), ig.goal.end()}};
  }

 private:
  static uint32_t seed32(uint64_t seed) {
    JWM_CHECK(seed <= 0xffffffffull,
              "pointmaze: seed {} out of range: expected an integer in [0, 2^32) like numpy RandomState", seed);
    return static_cast<uint32_t>(seed);
  }

  EnvSpec spec_;
  MujocoModelPtr m_;
  MujocoDataPtr d_;
  mjvCamera cam_;
  std::unique_ptr<MujocoRenderer> renderer_;  // created at the first render (OSMesa context per env)
};

// I.i.d. uniform actions in [-1, 1]² (the released data's action std 0.577 = 1/√3). Episodes start from
// the evaluation sampler's position distribution at rest: from a random ±5.2 velocity the ball would
// spend the first steps bouncing off walls rather than following the actions.
class PointMazeDataPolicy final : public DataPolicy {
 public:
  explicit PointMazeDataPolicy(int64_t steps) : steps_(steps), rs_(0) {}
  void begin_episode(Env& env, uint64_t episode_seed) override {
    rs_.seed_init(static_cast<uint32_t>(episode_seed ^ (episode_seed >> 32)));
    double x, y;
    do {
      x = rs_.uniform(0.5, 3.1);
      y = rs_.uniform(0.5, 3.1);
    } while (!pointmaze_in_sampler_region(x, y));
    const double s[4] = {x, y, 0, 0};
    env.set_state(s);
  }
  std::vector<double> act(Env&) override { return {rs_.uniform(-1, 1), rs_.uniform(-1, 1)}; }
  int64_t episode_steps() const override { return steps_; }

 private:
  int64_t steps_;
  NumpyRandomState rs_;
};

}  // namespace

std::unique_ptr<Env> env_make_pointmaze() { return std::make_unique<PointMazeEnv>(); }

std::unique_ptr<DataPolicy> data_policy_pointmaze(const DataPolicyOptions& o) {
  return std::make_unique<PointMazeDataPolicy>(o.steps > 0 ? o.steps : 100);
}

// PointMaze's row of the registry (registry.h): 2000 reference episodes (environments.md §2.6); one task.
EnvInfo env_info_pointmaze() {
  TaskInfo pointmaze{.name = "pointmaze",
                     .make = env_make_pointmaze,
                     .goal_source = GoalSource::random_state,
                     .dist_dims = 2,  // ball xy
                     .success_dist = kPointMazeSuccessDist,
                     .budget = {.episodes = 96, .max_steps = 30, .act_steps = 6, .planner_iterations = 30},
                     .stats = {.action_mean = {7.821e-5f, 6.004e-4f},
                               .action_std = {0.576913f, 0.577588f},
                               .proprio_mean = {1.813056f, 1.937713f, -0.003928f, -0.019778f},
                               .proprio_std = {1.005501f, 0.963009f, 1.680277f, 1.931931f}},
                     // state (4): qpos x, y, qvel x, y
                     .probe_targets = {{"x", 0}, {"y", 1}, {"vx", 2}, {"vy", 3}}};
  return {.name = "pointmaze", .make = env_make_pointmaze, .data_policy = data_policy_pointmaze,
          .reference_episodes = 2000, .state_dim = 4, .tasks = {pointmaze}};
}

}  // namespace jwm
