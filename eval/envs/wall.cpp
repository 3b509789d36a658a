// wall.cpp — the Wall environment (DotWall of DINO-WM / JEPA-WMs) behind the Env interface, and its
// random-walk data policy for `jwm gen-data --env wall`. The physics and pixels live in wall_sim.cpp.
#include <cmath>
#include <numbers>

#include "base/check.h"
#include "eval/envs/mt19937_numpy.h"
#include "eval/envs/policy.h"
#include "eval/envs/registry.h"
#include "eval/envs/wall_sim.h"

namespace jwm {
namespace {

uint32_t wall_seed32(uint64_t seed) {
  // numpy RandomState refuses seeds >= 2^32; so do we, rather than silently folding them.
  JWM_CHECK(seed <= 0xffffffffull, "wall: seed {} out of range: expected an integer in [0, 2^32) like numpy RandomState",
            seed);
  return static_cast<uint32_t>(seed);
}

void check_finite(std::span<const double> v, const char* what) {
  for (double x : v) JWM_CHECK(std::isfinite(x), "wall: {} has a non-finite value ({})", what, x);
}

// The reference never clips Wall actions (its declared Box(-1,1) is unused, data reach |a| ≈ 2), so neither
// do we: it simulates whatever a planner proposes, and CMA-ES on a flat cost proposes components in the
// thousands (1138 and 2833 seen on a barely trained model; a bound of 1000 used to end such an evaluation). Only
// beyond ±kWallActionMax is an action refused: near ±1e308 the proposed position overflows and the wall test
// returns NaN, and 1e6 keeps every position (the door quirk lets one long step leave the arena) far inside the
// int range the renderer rounds to.
constexpr double kWallActionMax = 1e6;

class WallEnv final : public Env {
 public:
  WallEnv() {
    spec_.name = "wall";
    spec_.action_dim = 2;
    spec_.proprio_dim = 2;
    spec_.state_dim = 2;
    spec_.control_hz = 10;  // the world has no time scale; nominal rate for videos and throughput figures
    spec_.render_size = kWallImg;
    spec_.max_episode_steps = 30;  // JEPA-WMs: frameskip 5 × goal_H 6
  }
  const EnvSpec& spec() const override { return spec_; }
  void reset(uint64_t seed) override { p_ = wall_sample_init_goal(wall_seed32(seed)).start; }
  void set_state(std::span<const double> s) override {
    JWM_CHECK(s.size() == 2, "wall: state has {} values, expected 2 (x, y)", s.size());
    check_finite(s, "state");
    JWM_CHECK(!wall_in_solid(s[0], s[1]),
              "wall: state ({}, {}) is inside a wall or outside the arena: expected a free position, x and y in "
              "({}, {}) and not in the wall x in [{}, {}] outside the door y in [{}, {}]",
              s[0], s[1], kWallBorderLo, kWallBorderHi, kWallLeftFace, kWallRightFace, kWallDoorLo, kWallDoorHi);
    p_ = {s[0], s[1]};
  }
  std::vector<double> state() const override { return {p_.x, p_.y}; }
  std::vector<double> proprio() const override { return {p_.x, p_.y}; }
  void step(std::span<const double> a) override {
    JWM_CHECK(a.size() == 2, "wall: action has {} values, expected 2", a.size());
    check_finite(a, "action");
    for (double x : a)
      JWM_CHECK(std::abs(x) <= kWallActionMax, "wall: action component {} out of range: expected |a| <= {} (not clipped)",
                x, kWallActionMax);
    const WallPos q = wall_step(p_, a[0], a[1]);
    JWM_CHECK(std::isfinite(q.x) && std::isfinite(q.y), "wall: step from ({}, {}) by ({}, {}) gave a non-finite position",
              p_.x, p_.y, a[0], a[1]);
    p_ = q;
  }
  void render(uint8_t* rgb, int h, int w) override {
    JWM_CHECK(h > 0 && w > 0, "wall: render size {}x{} must be positive", h, w);
    wall_render(rgb, p_, h, w);
  }
  bool success(std::span<const double> g) const override {
    JWM_CHECK(g.size() >= 2, "wall: goal state has {} values, expected 2", g.size());
    return wall_success(p_, {g[0], g[1]});
  }
  EpisodeInit sample_init_goal(uint64_t seed) override {
    const WallInitGoal ig = wall_sample_init_goal(wall_seed32(seed));
    return {{ig.start.x, ig.start.y}, {ig.goal.x, ig.goal.y}};
  }

 private:
  EnvSpec spec_;
  WallPos p_{16, 30};
};

// PLDM's action generator (env/wall/data/single.py::generate_actions), which matches the released
// data's action std ≈ 0.75: a heading doing a von Mises random walk (κ = 1/0.2) and i.i.d. step lengths
// from N(1, 0.4²) truncated to [0.2, 1.8]. Starts are uniform over the free area of both rooms.
class WallDataPolicy final : public DataPolicy {
 public:
  explicit WallDataPolicy(int64_t steps) : steps_(steps), rs_(0) {}
  void begin_episode(Env& env, uint64_t episode_seed) override {
    rs_.seed_init(static_cast<uint32_t>(episode_seed ^ (episode_seed >> 32)));
    const bool right = rs_.random_sample() < 0.5;
    const double x = right ? rs_.uniform(kWallRightFace + 0.5, kWallBorderHi - 0.5)
                           : rs_.uniform(kWallBorderLo + 0.5, kWallLeftFace - 0.5);
    const double y = rs_.uniform(kWallBorderLo + 0.5, kWallBorderHi - 0.5);
    const double s[2] = {x, y};
    env.set_state(s);
    heading_ = rs_.uniform(0, 2 * std::numbers::pi);
  }
  std::vector<double> act(Env&) override {
    double len;
    do {
      len = 1.0 + 0.4 * rs_.standard_normal();
    } while (len < 0.2 || len > 1.8);
    std::vector<double> a{len * std::cos(heading_), len * std::sin(heading_)};
    heading_ += rs_.vonmises(1.0 / 0.2);
    return a;
  }
  int64_t episode_steps() const override { return steps_; }

 private:
  int64_t steps_;
  NumpyRandomState rs_;
  double heading_ = 0;
};

}  // namespace

std::unique_ptr<Env> env_make_wall() { return std::make_unique<WallEnv>(); }

std::unique_ptr<DataPolicy> data_policy_wall(const DataPolicyOptions& o) {
  return std::make_unique<WallDataPolicy>(o.steps > 0 ? o.steps : 50);
}

// Wall's row of the registry (registry.h): 1920 reference episodes (environments.md §1.6); one task.
EnvInfo env_info_wall() {
  TaskInfo wall{.name = "wall",
                .make = env_make_wall,
                .goal_source = GoalSource::random_state,
                .dist_dims = 2,  // dot xy
                .success_dist = kWallSuccessDist,
                .budget = {.episodes = 96, .max_steps = 30, .act_steps = 6, .planner_iterations = 30},
                .stats = {.action_mean = {-0.005565f, 0.013198f},
                          .action_std = {0.752333f, 0.746690f},
                          .proprio_mean = {31.89451f, 31.81402f},
                          .proprio_std = {17.66352f, 17.27517f}},
                .probe_targets = {{"x", 0}, {"y", 1}}};  // state (2): dot x, y
  return {.name = "wall", .make = env_make_wall, .data_policy = data_policy_wall, .reference_episodes = 1920,
          .state_dim = 2, .tasks = {wall}};
}

}  // namespace jwm
