// test_env_tabletop.cpp — tabletop arm: euler/pose conventions against an independent axis-angle
// construction, action realization, wall blocking, determinism and round trip, success rule, rendering,
// the reach expert's success and the grasp script lifting the cube.
#include <gtest/gtest.h>

#include <cmath>
#include <cstdio>
#include <random>

#include "eval/envs/policy.h"
#include "eval/envs/tabletop_env.h"

namespace jwm {
namespace {

// Rodrigues rotation about a unit axis, independent of the euler code under test.
Mat3 axis_angle(double ux, double uy, double uz, double a) {
  const double c = std::cos(a), s = std::sin(a), t = 1 - c;
  return {t * ux * ux + c,      t * ux * uy - s * uz, t * ux * uz + s * uy, t * ux * uy + s * uz, t * uy * uy + c,
          t * uy * uz - s * ux, t * ux * uz - s * uy, t * uy * uz + s * ux, t * uz * uz + c};
}
Mat3 mul(const Mat3& a, const Mat3& b) {
  Mat3 r{};
  for (int i = 0; i < 3; ++i)
    for (int j = 0; j < 3; ++j)
      for (int k = 0; k < 3; ++k) r[i * 3 + j] += a[i * 3 + k] * b[k * 3 + j];
  return r;
}

TEST(Tabletop, EulerXyzIsExtrinsicAndRoundTrips) {
  std::mt19937_64 g(1);
  std::uniform_real_distribution<double> u(-1.2, 1.2);
  for (int i = 0; i < 50; ++i) {
    const double ax = u(g) * 2, ay = u(g), az = u(g) * 2.5;
    // scipy "xyz": rotate about fixed x, then fixed y, then fixed z → R = Rz·Ry·Rx.
    const Mat3 ref = mul(axis_angle(0, 0, 1, az), mul(axis_angle(0, 1, 0, ay), axis_angle(1, 0, 0, ax)));
    const Mat3 r = euler_xyz_to_mat(ax, ay, az);
    for (int k = 0; k < 9; ++k) ASSERT_NEAR(r[k], ref[k], 1e-12);
    const auto e = mat_to_euler_xyz(r);
    EXPECT_NEAR(e[0], ax, 1e-9);
    EXPECT_NEAR(e[1], ay, 1e-9);
    EXPECT_NEAR(e[2], az, 1e-9);
    // poses_to_diffs and compute_new_pose are inverse: apply(p0, delta(p0, p1)) = p1.
    const std::vector<double> p0 = {0.1, 0.2, 0.3, ax * 0.3, ay * 0.3, az * 0.3, 0.4};
    const std::vector<double> p1 = {0.15, 0.1, 0.35, ax * 0.2, -ay * 0.2, az * 0.5, 0.9};
    const auto d = pose_delta(p0, p1);
    const auto q = pose_apply_delta(p0, d);
    for (int k = 0; k < 7; ++k) EXPECT_NEAR(q[k], p1[k], 1e-9);
  }
  // Gripper is clipped to [0, 1].
  const std::vector<double> p = {0, 0, 0, 0, 0, 0, 0.8}, d = {0, 0, 0, 0, 0, 0, 0.5};
  EXPECT_DOUBLE_EQ(pose_apply_delta(p, d)[6], 1.0);
}

TEST(Tabletop, SpecAndFactory) {
  auto env = env_make("tabletop");
  EXPECT_EQ(env->spec().action_dim, 7);
  EXPECT_EQ(env->spec().proprio_dim, 7);
  EXPECT_EQ(env->spec().state_dim, kTabletopStateDim);
  EXPECT_DOUBLE_EQ(env->spec().control_hz, 4);
  EXPECT_EQ(env->spec().max_episode_steps, 100);
}

std::vector<double> hand_state(double x, double y, double z, bool wall) {
  std::vector<double> s(kTabletopStateDim, 0.0);
  s[0] = x, s[1] = y, s[2] = z;
  s[8] = 0.4, s[9] = 0.25, s[10] = 0.025, s[11] = 1;  // cube resting on the table, identity orientation
  s[29] = wall ? 1 : 0;
  return s;
}

TEST(Tabletop, ActionDeltaIsRealizedAndPoseHeld) {
  auto env = tabletop_make(TabletopTask::reach);
  env->set_state(hand_state(0.5, -0.1, 0.2, false));
  const auto p0 = env->proprio();
  EXPECT_NEAR(p0[0], 0.5, 1e-12);
  EXPECT_NEAR(p0[2], 0.2, 1e-12);
  EXPECT_NEAR(p0[6], 0.0, 1e-12);
  const std::vector<double> a = {0.03, -0.02, 0.01, 0.0, 0.0, 0.1, 0.5};
  env->step(a);
  const auto p1 = env->proprio();
  const auto d = pose_delta(p0, p1);
  for (int k = 0; k < 3; ++k) EXPECT_NEAR(d[k], a[k], 0.004) << k;
  EXPECT_NEAR(d[5], 0.1, 0.02);
  EXPECT_NEAR(d[6], 0.5, 0.1);
  // Zero actions hold the pose (gravity-compensated arm).
  for (int t = 0; t < 4; ++t) env->step(std::vector<double>(7, 0.0));
  const auto p2 = env->proprio();
  for (int k = 0; k < 3; ++k) EXPECT_NEAR(p2[k], p1[k], 0.003) << k;
}

TEST(Tabletop, WallBlocksTheHandAndIsAbsentOtherwise) {
  for (bool wall : {true, false}) {
    auto env = tabletop_make(wall ? TabletopTask::reach_wall : TabletopTask::reach);
    env->set_state(hand_state(0.5, -0.15, 0.05, wall));
    for (int t = 0; t < 10; ++t) env->step(std::vector<double>{0, 0.06, 0, 0, 0, 0, 0});
    const double y = env->proprio()[1];
    if (wall)
      EXPECT_LT(y, -0.015) << "the hand passed through the wall";
    else
      EXPECT_GT(y, 0.2);
  }
}

TEST(Tabletop, NoNanOverLongRandomRollout) {
  auto env = env_make("tabletop");
  env->reset(3);
  std::mt19937_64 g(9);
  std::normal_distribution<double> n(0, 0.04);
  std::uniform_real_distribution<double> ug(-1, 1);
  for (int t = 0; t < 400; ++t) {
    std::vector<double> a = {n(g), n(g), n(g), n(g), n(g), n(g) * 2, ug(g)};
    env->step(a);
    for (double v : env->state()) ASSERT_TRUE(std::isfinite(v)) << "t=" << t;
    for (double v : env->proprio()) ASSERT_TRUE(std::isfinite(v));
  }
  EXPECT_THROW(env->step(std::vector<double>{NAN, 0, 0, 0, 0, 0, 0}), std::exception);
  EXPECT_THROW(env->set_state(std::vector<double>(5, 0.0)), std::exception);
}

TEST(Tabletop, DeterministicBySeedAndRoundTrip) {
  auto a = env_make("tabletop"), b = env_make("tabletop");
  const auto ea = a->sample_init_goal(5), eb = b->sample_init_goal(5);
  EXPECT_EQ(ea.init_state, eb.init_state);
  EXPECT_EQ(ea.goal_state, eb.goal_state);
  EXPECT_NE(ea.init_state, a->sample_init_goal(6).init_state);
  a->reset(5);
  EXPECT_EQ(a->state(), ea.init_state);
  std::vector<double> s = ea.init_state;
  s[kTabletopStateDim - 2] = 0.01;  // a nonzero velocity survives the round trip too
  a->set_state(s);
  EXPECT_EQ(a->state(), s);
  b->set_state(s);
  std::mt19937_64 g(2);
  std::normal_distribution<double> n(0, 0.03);
  for (int t = 0; t < 20; ++t) {
    std::vector<double> act = {n(g), n(g), n(g), 0, 0, n(g), n(g) * 10};
    a->step(act);
    b->step(act);
  }
  EXPECT_EQ(a->state(), b->state());
}

TEST(Tabletop, SuccessRuleOnConstructedStates) {
  auto env = tabletop_make(TabletopTask::reach);
  const auto goal = hand_state(0.5, 0.0, 0.1, false);
  env->set_state(hand_state(0.5, 0.049, 0.1, false));
  EXPECT_TRUE(env->success(goal));
  env->set_state(hand_state(0.5, 0.051, 0.1, false));
  EXPECT_FALSE(env->success(goal));
  env->set_state(hand_state(0.53, 0.0, 0.14, false));  // hypot(0.03, 0.04) = 0.05 → not strictly inside
  EXPECT_FALSE(env->success(goal));
  env->set_state(hand_state(0.53, 0.0, 0.139, false));
  EXPECT_TRUE(env->success(goal));
}

TEST(Tabletop, RenderShowsSceneAndReactsToState) {
  auto env = tabletop_make(TabletopTask::reach);
  const int h = 64, w = 64;
  std::vector<uint8_t> a(h * w * 3), b(h * w * 3), c(h * w * 3);
  env->set_state(hand_state(0.45, -0.1, 0.15, false));
  env->render(a.data(), h, w);
  int red = 0;
  double mean = 0, sq = 0;
  for (int i = 0; i < h * w; ++i) {
    red += a[3 * i] > 150 && a[3 * i + 1] < 100 && a[3 * i + 2] < 100;
    mean += a[3 * i + 1];
    sq += double(a[3 * i + 1]) * a[3 * i + 1];
  }
  mean /= h * w;
  EXPECT_GT(red, 2) << "the red cube should be visible from ext1";
  EXPECT_GT(std::sqrt(sq / (h * w) - mean * mean), 10) << "image looks uniform";
  env->set_state(hand_state(0.6, 0.15, 0.1, false));
  env->render(b.data(), h, w);
  EXPECT_NE(a, b);
  env->render_camera(c.data(), "wrist", h, w);
  EXPECT_NE(b, c);
  EXPECT_THROW(env->render_camera(c.data(), "nope", h, w), std::exception);
  // The wall shows up when present.
  auto ew = tabletop_make(TabletopTask::reach_wall);
  ew->set_state(hand_state(0.6, 0.15, 0.1, true));
  ew->render(c.data(), h, w);
  EXPECT_NE(b, c);
}

TEST(Tabletop, ReachExpertReachesItsGoals) {
  int ok = 0, n = 0, crossed = 0, wall_eps = 0;
  for (auto task : {TabletopTask::reach, TabletopTask::reach_wall}) {
    auto env = tabletop_make(task);
    for (uint64_t seed = 0; seed < 6; ++seed) {
      const auto e = env->sample_init_goal(seed);
      env->set_state(e.init_state);
      EXPECT_FALSE(env->success(e.goal_state) && task == TabletopTask::reach_wall);
      TabletopReachExpert ex({e.goal_state[0], e.goal_state[1], e.goal_state[2]});
      for (int t = 0; t < 100; ++t) env->step(ex.act(*env));
      ok += env->success(e.goal_state);
      ++n;
      if (task == TabletopTask::reach_wall) {
        ++wall_eps;
        crossed += e.init_state[1] * e.goal_state[1] < 0;
      }
    }
  }
  std::printf("tabletop reach expert: %d/%d episodes within %.2f m; wall goals across the wall %d/%d\n", ok, n,
              kTabletopReachTol, crossed, wall_eps);
  EXPECT_GE(ok, n - 1);
  EXPECT_EQ(crossed, wall_eps);
}

TEST(Tabletop, GraspScriptLiftsTheCube) {
  auto env = tabletop_make(TabletopTask::reach);
  int lifted = 0;
  for (uint64_t seed = 0; seed < 4; ++seed) {
    env->reset(100 + seed);
    TabletopGraspScript script(*env, seed, 0.0);
    for (int t = 0; t < 48; ++t) env->step(script.act(*env));
    lifted += env->cube_pos()[2] > 0.08;
  }
  std::printf("tabletop grasp script: cube lifted above 8 cm in %d/4 episodes\n", lifted);
  EXPECT_GE(lifted, 3);
}

// gen-data's policy: wall scenes cross the wall (both sides visited), free scenes grasp; deterministic.
TEST(Tabletop, DataPolicyCoversWallCrossingsAndGrasps) {
  DataPolicyOptions o;
  auto env = env_make("tabletop");
  int wall_eps = 0, crossing_eps = 0, free_eps = 0;
  std::vector<double> first;
  for (uint64_t ep = 0; ep < 6; ++ep) {
    auto pol = data_policy_tabletop(o);
    env->reset(ep);
    pol->begin_episode(*env, ep);
    EXPECT_EQ(pol->episode_steps(), 48);
    const bool wall = env->state()[29] > 0.5;
    const double y0 = env->proprio()[1];
    bool crossed = false;
    for (int t = 0; t < 48; ++t) {
      env->step(pol->act(*env));
      crossed |= env->proprio()[1] * y0 < 0;
    }
    if (ep == 0) first = env->state();
    wall_eps += wall;
    free_eps += !wall;
    crossing_eps += wall && crossed;
  }
  auto pol = data_policy_tabletop(o);
  env->reset(0);
  pol->begin_episode(*env, 0);
  for (int t = 0; t < 48; ++t) env->step(pol->act(*env));
  EXPECT_EQ(env->state(), first);
  std::printf("tabletop data policy: %d wall episodes (%d crossed), %d grasp episodes\n", wall_eps, crossing_eps,
              free_eps);
  EXPECT_GT(wall_eps, 0);
  EXPECT_GT(free_eps, 0);
  EXPECT_EQ(crossing_eps, wall_eps);
}

}  // namespace
}  // namespace jwm
