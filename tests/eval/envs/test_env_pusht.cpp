// test_env_pusht.cpp — Push-T: PD controller against its closed-form recurrence, centred-push physics,
// determinism, set_state round trip, success rule on constructed states, rendering, expert success rate.
#include <gtest/gtest.h>

#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <random>

#include "base/check.h"
#include "eval/envs/policy.h"
#include "eval/envs/pusht_env.h"

namespace jwm {
namespace {

constexpr double kPi = 3.14159265358979323846;

TEST(PushT, SpecAndFactory) {
  auto env = env_make("pusht");
  EXPECT_EQ(env->spec().name, "pusht");
  EXPECT_EQ(env->spec().state_dim, 7);
  EXPECT_EQ(env->spec().action_dim, 2);
  EXPECT_EQ(env->spec().proprio_dim, 4);
  EXPECT_DOUBLE_EQ(env->spec().control_hz, 10);
}

// Far from the block the agent follows v += h(kp(T − p) − kv v), p += h v for 10 substeps (h = 0.01,
// kp = 100, kv = 20), with T fixed at the start of the env step.
TEST(PushT, FreeAgentMatchesPdRecurrence) {
  auto env = env_make("pusht");
  const std::vector<double> s0 = {100, 100, 300, 300, 0, 30, -10};
  env->set_state(s0);
  double px = 100, py = 100, vx = 30, vy = -10;
  const double actions[3][2] = {{0.2, 0.1}, {-0.3, 0.05}, {0.0, 0.0}};
  for (const auto& a : actions) {
    env->step(a);
    const double tx = px + 100 * a[0], ty = py + 100 * a[1];
    for (int i = 0; i < 10; ++i) {
      vx += 0.01 * (100 * (tx - px) - 20 * vx);
      vy += 0.01 * (100 * (ty - py) - 20 * vy);
      px += 0.01 * vx;
      py += 0.01 * vy;
    }
    const auto s = env->state();
    EXPECT_NEAR(s[0], px, 1e-9);
    EXPECT_NEAR(s[1], py, 1e-9);
    EXPECT_NEAR(s[5], vx, 1e-9);
    EXPECT_NEAR(s[6], vy, 1e-9);
    EXPECT_NEAR(s[2], 300, 1e-12);  // untouched block does not drift (damping 0, no gravity)
    EXPECT_NEAR(s[3], 300, 1e-12);
  }
  const auto p = env->proprio();
  ASSERT_EQ(p.size(), 4u);
  EXPECT_EQ(p[0], env->state()[0]);
  EXPECT_EQ(p[3], env->state()[6]);
}

// Pushing the stem tip straight along the T's axis through the centre of gravity translates the block
// without rotation; the block stops when the agent stops (no momentum with damping 0).
TEST(PushT, CentredPushTranslatesWithoutRotation) {
  auto env = env_make("pusht");
  // Block at angle 0: stem tip at world y = 256 + 120 = 376; agent just below it, moving up.
  env->set_state(std::vector<double>{256, 376 + 15 + 2, 256, 256, 0, 0, 0});
  for (int t = 0; t < 10; ++t) env->step(std::vector<double>{0, -0.2});
  auto s = env->state();
  EXPECT_LT(s[3], 256 - 30);      // moved up by tens of px
  EXPECT_NEAR(s[2], 256, 1e-6);   // no sideways drift
  const double ang = std::min(s[4], 2 * kPi - s[4]);
  EXPECT_LT(ang, 1e-6);           // no rotation
  // Stop: the agent brakes and leaves; within a few steps the block must be exactly still.
  for (int t = 0; t < 5; ++t) env->step(std::vector<double>{0, 0.3});
  const auto s1 = env->state();
  env->step(std::vector<double>{0, 0.3});
  const auto s2 = env->state();
  EXPECT_EQ(s1[2], s2[2]);
  EXPECT_EQ(s1[3], s2[3]);
}

// Off-centre push (bar end) rotates the T in the sign given by r × f about the centre of gravity.
TEST(PushT, OffCentrePushRotatesBySign) {
  auto env = env_make("pusht");
  // Push the bar's outer face (body y = 0, world y = 256) at body x = +45 toward +y: torque r × f with
  // r = (45, −45), f = (0, +1) is +45 → the angle increases.
  env->set_state(std::vector<double>{256 + 45, 256 - 15 - 2, 256, 256, 0, 0, 0});
  for (int t = 0; t < 5; ++t) env->step(std::vector<double>{0, 0.15});
  const double a = env->state()[4];
  EXPECT_GT(a, 0.02);
  EXPECT_LT(a, kPi);
}

// (The kinematic agent can squeeze the block through a wall, in the reference too, so no arena check.)
TEST(PushT, NoNanOverLongRandomRollout) {
  auto env = env_make("pusht");
  env->reset(7);
  std::mt19937_64 g(3);
  std::normal_distribution<double> n(0, 0.6);
  for (int t = 0; t < 3000; ++t) {
    // Pull the agent back toward the middle every so often so it keeps hitting the block and walls.
    auto s = env->state();
    std::vector<double> a = {n(g), n(g)};
    if (t % 7 == 0) a = {(s[2] - s[0]) / 100.0 + n(g) * 0.2, (s[3] - s[1]) / 100.0 + n(g) * 0.2};
    env->step(a);
    s = env->state();
    for (double v : s) ASSERT_TRUE(std::isfinite(v)) << "t=" << t;
    ASSERT_GE(s[4], 0);
    ASSERT_LT(s[4], 2 * kPi);
  }
  EXPECT_THROW(env->step(std::vector<double>{NAN, 0}), std::exception);
  EXPECT_THROW(env->step(std::vector<double>{0.1}), std::exception);
}

TEST(PushT, DeterministicBySeedAndRoundTrip) {
  auto a = env_make("pusht"), b = env_make("pusht");
  const auto ia = a->sample_init_goal(11), ib = b->sample_init_goal(11), ic = a->sample_init_goal(12);
  EXPECT_EQ(ia.init_state, ib.init_state);
  EXPECT_EQ(ia.goal_state, ib.goal_state);
  EXPECT_NE(ia.init_state, ic.init_state);
  a->reset(11);
  EXPECT_EQ(a->state(), ia.init_state);
  // Exact round trip, then identical futures from identical set_state calls.
  const std::vector<double> s = {123.25, 301.5, 250.125, 240.75, 5.5, 12.0, -7.5};
  a->set_state(s);
  EXPECT_EQ(a->state(), s);
  std::mt19937_64 g(5);
  std::normal_distribution<double> n(0, 0.3);
  std::vector<std::vector<double>> acts;
  for (int t = 0; t < 200; ++t) acts.push_back({n(g) + (s[2] - s[0]) / 400.0, n(g) + (s[3] - s[1]) / 400.0});
  for (const auto& act : acts) a->step(act);
  b->set_state(s);
  for (const auto& act : acts) b->step(act);
  EXPECT_EQ(a->state(), b->state());
}

// Goals imitate the reference's 30-step dataset replays: the goal is 30 expert steps after the start, so the
// agent cannot have travelled farther than 30 bounded steps, and the expert must actually move the block in
// a good share of episodes (otherwise the goals would only test agent motion).
TEST(PushT, InitGoalAre30ExpertStepsApart) {
  auto env = env_make("pusht");
  int block_moved = 0;
  for (uint64_t seed = 0; seed < 12; ++seed) {
    const auto e = env->sample_init_goal(seed);
    ASSERT_EQ(e.init_state.size(), 7u);
    ASSERT_EQ(e.goal_state.size(), 7u);
    EXPECT_NE(e.init_state, e.goal_state);
    for (double v : e.goal_state) EXPECT_TRUE(std::isfinite(v));
    const double agent = std::hypot(e.goal_state[0] - e.init_state[0], e.goal_state[1] - e.init_state[1]);
    EXPECT_LT(agent, 30 * 80.0);  // 45 px offsets + noise per step, PD-tracked
    const auto err = pusht_block_error(e.goal_state, pusht_block_pose(e.init_state));
    block_moved += err[0] > 5 || err[1] > 0.05;
  }
  EXPECT_GE(block_moved, 4);
}

TEST(PushT, SuccessRuleOnConstructedStates) {
  auto env = env_make("pusht");
  const std::vector<double> g = {200, 200, 300, 300, 0.1, 0, 0};
  auto at = [&](std::vector<double> s) {
    env->set_state(s);
    return env->success(g);
  };
  EXPECT_TRUE(at({200, 200, 300, 300, 0.1, 50, 50}));         // velocities are ignored
  EXPECT_TRUE(at({219.9, 200, 300, 300, 0.1, 0, 0}));
  EXPECT_FALSE(at({220.1, 200, 300, 300, 0.1, 0, 0}));
  EXPECT_TRUE(at({212, 200, 300, 315, 0.1, 0, 0}));            // hypot(12, 15) = 19.2 < 20 (joint norm)
  EXPECT_FALSE(at({212, 200, 300, 317, 0.1, 0, 0}));           // hypot(12, 17) = 20.8
  EXPECT_TRUE(at({200, 200, 300, 300, 0.1 + kPi / 9 - 1e-3, 0, 0}));
  EXPECT_FALSE(at({200, 200, 300, 300, 0.1 + kPi / 9 + 1e-3, 0, 0}));
  EXPECT_TRUE(at({200, 200, 300, 300, 2 * kPi - 0.2, 0, 0}));  // wraps: |0.1 − (2π − 0.2)| → 0.3
}

TEST(PushT, RenderShowsAgentBlockAnchorAndWhiteBackground) {
  auto env = env_make("pusht");
  // Block at angle 0 far from the anchor T, agent in the free space.
  env->set_state(std::vector<double>{100, 420, 380, 80, 0, 0, 0});
  std::vector<uint8_t> img(512 * 512 * 3);
  env->render(img.data(), 512, 512);
  auto px = [&](int x, int y) {
    const uint8_t* p = &img[(static_cast<size_t>(y) * 512 + x) * 3];
    return std::array<int, 3>{p[0], p[1], p[2]};
  };
  EXPECT_EQ(px(100, 420), (std::array<int, 3>{78, 126, 255}));   // agent inner disc
  EXPECT_EQ(px(380, 80 + 75), (std::array<int, 3>{142, 163, 183}));  // stem interior
  EXPECT_EQ(px(256, 290), (std::array<int, 3>{144, 238, 144}));  // anchor T (rotated π/4) interior
  EXPECT_EQ(px(60, 200), (std::array<int, 3>{255, 255, 255}));
  EXPECT_EQ(px(5, 200), (std::array<int, 3>{211, 211, 211}));    // left wall
  // Small render: bilinear downsample of the same picture, agent still the bluest spot.
  std::vector<uint8_t> small(32 * 32 * 3);
  env->render(small.data(), 32, 32);
  const uint8_t* ag = &small[(static_cast<size_t>(420 * 32 / 512) * 32 + 100 * 32 / 512) * 3];
  EXPECT_GT(ag[2], ag[0] + 80);
  const uint8_t* bg = &small[(static_cast<size_t>(12) * 32 + 4) * 3];
  EXPECT_EQ(bg[0], 255);
}

// The scripted expert must solve most of its own episodes: random_state starts, target = the reference
// anchor pose, 300 env steps, success = block within 20 px / π/9 of the target.
double expert_rate(double noise_px, int episodes, uint64_t seed0) {
  auto env = env_make("pusht");
  int solved = 0;
  for (int e = 0; e < episodes; ++e) {
    std::mt19937_64 g(seed0 + e);
    std::uniform_int_distribution<int> ua(50, 449), ub(100, 399);
    std::normal_distribution<double> n(0, 1);
    const std::vector<double> s0 = {double(ua(g)), double(ua(g)), double(ub(g)), double(ub(g)),
                                    std::fmod(std::fmod(n(g) * 2 * kPi - kPi, 2 * kPi) + 2 * kPi, 2 * kPi), 0, 0};
    env->set_state(s0);
    const PushTPose target{kPushTGoalX, kPushTGoalY, kPushTGoalAngle};
    PushTExpert ex(target, noise_px, 100 + e);
    bool ok = false;
    int t = 0;
    for (; t < 300 && !ok; ++t) {
      env->step(ex.act(env->state()));
      const auto err = pusht_block_error(env->state(), target);
      ok = err[0] < kPushTSuccessPos && err[1] < kPushTSuccessAngle;
    }
    solved += ok;
    if (std::getenv("PUSHT_VERBOSE")) std::printf("ep %d ok %d steps %d init err %.1f\n", e, ok, t, pusht_block_error(s0, target)[0]);
  }
  return double(solved) / episodes;
}

TEST(PushT, ExpertSolvesMostOfItsEpisodes) {
  const double r0 = expert_rate(0, 40, 1000), r5 = expert_rate(5, 20, 2000), r20 = expert_rate(20, 20, 3000);
  std::printf("Push-T expert success: noise 0 px %.2f (40 eps), 5 px %.2f (20 eps), 20 px %.2f (20 eps)\n", r0, r5,
              r20);
  EXPECT_GE(r0, 0.75);
  EXPECT_GE(r5, 0.6);
  EXPECT_GE(r20, 0.4);
}

TEST(PushT, DataPolicyEpisodeLengthsAndDeterminism) {
  DataPolicyOptions o;
  auto env = env_make("pusht");
  std::vector<int64_t> lens;
  std::vector<double> first_run;
  for (int rep = 0; rep < 2; ++rep) {
    for (uint64_t ep = 0; ep < 6; ++ep) {
      auto pol = data_policy_pusht(o);
      env->reset(ep);
      pol->begin_episode(*env, ep);
      if (rep == 0) lens.push_back(pol->episode_steps());
      for (int t = 0; t < 20; ++t) env->step(pol->act(*env));
      if (ep == 5 && rep == 0) first_run = env->state();
      if (ep == 5 && rep == 1) {
        EXPECT_EQ(env->state(), first_run);
      }
    }
  }
  bool varied = false;
  for (auto l : lens) {
    EXPECT_GE(l, 100);
    EXPECT_LE(l, 300);
    varied |= l != lens[0];
  }
  EXPECT_TRUE(varied);
}

// The reference does not clip Push-T actions; we refuse |a| > 10 (a target 1000 px away) instead. Before,
// 1e308 aborted the process inside Chipmunk ("Body's velocity is invalid") and 1e20 sent the agent to 3e21.
TEST(PushT, RefusesHugeActionsAndOutOfArenaStates) {
  auto env = env_make("pusht");
  env->reset(3);
  const auto before = env->state();
  for (double big : {1e308, 1e20, -1e4 - 0.5}) {  // beyond 10^6 px: what would make Chipmunk abort
    EXPECT_THROW(env->step(std::vector<double>{big, 0}), Error) << big;
    EXPECT_EQ(env->state(), before);
  }
  // far targets a planner may propose are simulated unclipped, as the reference does: the agent leaves the arena
  env->step(std::vector<double>{11.3, -11.3});
  EXPECT_GT(env->state()[0], 512.0);
  env->step(std::vector<double>{1e4, -1e4});
  for (double v : env->state()) EXPECT_TRUE(std::isfinite(v));
  std::vector<double> s = before;
  s[0] = 1e300;
  EXPECT_THROW(env->set_state(s), Error);
  s = before;
  s[3] = -600;
  EXPECT_THROW(env->set_state(s), Error);
  s = before;
  s[6] = 1e9;
  EXPECT_THROW(env->set_state(s), Error);
}

}  // namespace
}  // namespace jwm
