// test_env_pointmaze.cpp — PointMaze: model constants, closed-form free motion, action and velocity
// clipping, walls that hold over long random rollouts, sampler vs numpy, top-down render geometry.
#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <random>
#include <vector>

#include "base/check.h"
#include "eval/envs/env.h"
#include "eval/envs/mujoco_render.h"
#include "eval/envs/pointmaze_model.h"
#include "eval/envs/policy.h"

namespace jwm {
namespace {

constexpr double kMass = 4.18879020478639;  // (4/3)π·0.1³·1000
constexpr double kH = 0.01;

// Free-space Euler step with implicit joint damping 1: v' = v + h(100u − v)/(m + h), x' = x + h v'.
void free_step(double& x, double& v, double u) {
  for (int k = 0; k < 5; ++k) {
    v = v + kH * (100 * u - v) / (kMass + kH);
    x = x + kH * v;
  }
}

TEST(PointMazeModel, CompiledConstants) {
  MujocoModelPtr m(mujoco_model_from_xml(pointmaze_mjcf()));
  EXPECT_EQ(m->nq, 2);
  EXPECT_EQ(m->nv, 2);
  EXPECT_EQ(m->ngeom, 20);  // ground + 18 walls + particle
  EXPECT_EQ(m->nu, 2);
  const int body = mj_name2id(m.get(), mjOBJ_BODY, "particle");
  EXPECT_NEAR(m->body_mass[body], kMass, 1e-9);
  EXPECT_NEAR(m->stat.extent, 9.734847, 1e-5);  // camera distance of the reference
  EXPECT_EQ(m->opt.integrator, mjINT_EULER);
  EXPECT_EQ(mj_name2id(m.get(), mjOBJ_SITE, "target_site"), 0);
  EXPECT_EQ(mj_name2id(m.get(), mjOBJ_SITE, "particle_site"), 1);
  EXPECT_THROW(mujoco_model_from_xml("<mujoco><worldbody><geom type='nonsense'/></worldbody></mujoco>"),
               std::exception);
}

TEST(PointMazeEnv, FreeMotionMatchesClosedFormAndClipsActions) {
  auto env = env_make("pointmaze");
  EXPECT_DOUBLE_EQ(env->spec().control_hz, 20.0);
  const double s0[4] = {2.8, 0.6, 0, 0};  // right arm, far from walls along +y for a few steps
  env->set_state(s0);
  double y = 0.6, vy = 0;
  for (int t = 0; t < 3; ++t) {
    const double a[2] = {0, 1};
    env->step(a);
    free_step(y, vy, 1);
    const auto s = env->state();
    EXPECT_NEAR(s[1], y, 1e-9) << t;
    EXPECT_NEAR(s[3], vy, 1e-9) << t;
    EXPECT_NEAR(s[0], 2.8, 1e-12);
  }
  // The reference's sanity value, on the environment itself: from rest, u = (1, 0) gives v = 1.185
  // after one env step (environments.md §2.3, measured with mujoco-py).
  auto e0 = env_make("pointmaze");
  const double rest[4] = {0.6, 1.0, 0, 0};  // left arm, free along +x for one step
  e0->set_state(rest);
  const double right[2] = {1, 0};
  e0->step(right);
  EXPECT_NEAR(e0->state()[2], 1.18516, 1e-5);
  EXPECT_NEAR(e0->state()[3], 0, 1e-12);

  // Actions beyond ±1 are clipped: (7, -3) behaves exactly like (1, -1).
  auto e1 = env_make("pointmaze"), e2 = env_make("pointmaze");
  const double mid[4] = {2.8, 1.8, 0, 0};
  e1->set_state(mid);
  e2->set_state(mid);
  const double big[2] = {7, -3}, unit[2] = {1, -1};
  e1->step(big);
  e2->step(unit);
  EXPECT_EQ(e1->state(), e2->state());
}

TEST(PointMazeEnv, VelocityClippedBeforeEachStep) {
  auto env = env_make("pointmaze");
  const double s0[4] = {2.8, 0.6, 0, 10};  // |vy| = 10 > 5
  env->set_state(s0);
  const double zero[2] = {0, 0};
  env->step(zero);
  double y = 0.6, vy = 5;  // clipped to 5, then coasting with damping
  free_step(y, vy, 0);
  EXPECT_NEAR(env->state()[3], vy, 1e-9);
  EXPECT_NEAR(env->state()[1], y, 1e-9);
}

TEST(PointMazeEnv, InnerWallStopsTheBall) {
  auto env = env_make("pointmaze");
  const double s0[4] = {0.8, 1.0, 0, 0};  // left arm, inner block starts at qpos x = 1.2 (ball radius 0.1)
  env->set_state(s0);
  const double push[2] = {1, 0};
  double xmax = 0;
  for (int t = 0; t < 40; ++t) {
    env->step(push);
    xmax = std::max(xmax, env->state()[0]);
  }
  // Rests in the soft contact at the value environments.md §7 measured with MuJoCo 2.2.2 (0.0015 penetration).
  EXPECT_NEAR(env->state()[0], 1.1985, 1e-4);
  EXPECT_NEAR(env->state()[2], 0.0, 1e-6);
  EXPECT_LT(xmax, 1.21);  // never beyond a few mm even on impact
}

// Free region in qpos coordinates, widened by a soft-contact tolerance.
bool outside_walls(double x, double y, double tol) {
  if (x < 0.4 - tol || x > 3.2 + tol || y < 0.4 - tol || y > 3.2 + tol) return false;
  return !(x > 1.2 + tol && x < 2.4 - tol && y < 2.4 - tol);
}

TEST(PointMazeEnv, NeverPassesThroughWallsNoNaN) {
  auto env = env_make("pointmaze");
  std::mt19937_64 gen(11);
  std::uniform_real_distribution<double> u(-1.5, 1.5);
  int64_t steps = 0;
  double max_pen = 0;
  for (uint32_t ep = 0; ep < 60; ++ep) {
    env->reset(ep);  // random start velocity up to ±5.2 exercises hard impacts
    double a[2] = {0, 0};
    for (int t = 0; t < 500; ++t) {
      if (t % 7 == 0) {  // hold actions a few steps to build up speed against walls
        a[0] = u(gen);
        a[1] = u(gen);
      }
      env->step(a);
      const auto s = env->state();
      for (double v : s) ASSERT_TRUE(std::isfinite(v)) << ep << " " << t;
      // Soft contacts let a fast ball (|v| up to 5) sink a few cm into a wall, but its centre must never
      // enter a wall box (tolerance = the ball radius 0.1), and it must never come out on the far side.
      ASSERT_TRUE(outside_walls(s[0], s[1], 0.1)) << "ep " << ep << " t " << t << ": (" << s[0] << ", " << s[1] << ")";
      if (!outside_walls(s[0], s[1], 0.0)) {
        const double pen = std::max({0.4 - s[0], s[0] - 3.2, 0.4 - s[1], s[1] - 3.2,
                                     std::min({s[0] - 1.2, 2.4 - s[0], 2.4 - s[1]})});
        max_pen = std::max(max_pen, pen);
      }
      ++steps;
    }
  }
  EXPECT_EQ(steps, 30000);
  EXPECT_LT(max_pen, 0.08);
  EXPECT_GT(max_pen, 0.0);  // the rollouts did hit walls
  std::printf("max wall penetration over %lld steps: %.4f\n", static_cast<long long>(steps), max_pen);
}

TEST(PointMazeSampler, ReproducesReferenceDraws) {
  // Fixture: DINO-WM PointMazeWrapper.sample_random_init_goal_states(seed) re-typed in Python and run with
  // numpy 1.24.2 (/usr/bin/python3): (x, y, vx, vy) of init, then goal.
  struct Row {
    uint32_t seed;
    double v[8];
  };
  const Row rows[] = {
      {1u, {0.50029737452509671, 1.2860646888427834, -3.6922878662705054, -4.2610852409223181, 0.98427654958194433,
            1.3984578903119242, -1.0790390905152005, 0.40573233139081566}},
      {2u, {1.0320864484983905, 2.1101045125117257, -2.0941116871465715, -2.4372404252527153, 0.84990785789682732,
            1.8353031152909407, -3.2983957123750693, 2.9824687141733763}},
      {100u, {1.6037457359477461, 2.6964179440317495, -5.1769315047002129, -3.9555528520679948, 2.2439476202896245,
              2.6472171632731238, -3.797328294886861, 0.78491383684628868}},
      {6001u, {0.5743262167892399, 1.450296763893578, -0.36701311738062259, 3.9604397555377231, 3.0882282150382134,
               2.8621124934008479, 5.1926105768740447, -3.1367446371558589}},
      {4294967294u, {1.9579226385505129, 2.5478792252669686, 3.1978293324057718, -1.7210257781985425,
                     0.67005207171540371, 2.5169987523456339, -4.6107438165516674, 2.2468939889094548}},
  };
  auto env = env_make("pointmaze");
  for (const Row& r : rows) {
    const EpisodeInit e = env->sample_init_goal(r.seed);
    ASSERT_EQ(e.init_state.size(), 4u);
    for (int i = 0; i < 4; ++i) {
      EXPECT_EQ(e.init_state[i], r.v[i]) << r.seed << " init " << i;
      EXPECT_EQ(e.goal_state[i], r.v[4 + i]) << r.seed << " goal " << i;
    }
  }
  env->reset(100);
  EXPECT_EQ(env->state()[0], rows[2].v[0]);
  EXPECT_EQ(env->state()[3], rows[2].v[3]);
  for (uint32_t seed = 0; seed < 300; ++seed) {
    const auto ig = pointmaze_sample_init_goal(seed);
    EXPECT_TRUE(pointmaze_in_sampler_region(ig.init[0], ig.init[1]));
    EXPECT_TRUE(pointmaze_in_sampler_region(ig.goal[0], ig.goal[1]));
    EXPECT_LE(std::abs(ig.init[2]), kPointMazeVelRange);
  }
}

TEST(PointMazeEnv, SuccessRuleRoundTripAndDeterminism) {
  auto env = env_make("pointmaze");
  const double s[4] = {0.75, 2.5, 0.125, -0.25};
  env->set_state(s);
  EXPECT_EQ(env->state(), (std::vector<double>{0.75, 2.5, 0.125, -0.25}));
  const double near_goal[4] = {0.75 + 0.3, 2.5 + 0.39, 3, 3};  // 0.492 away; velocity ignored
  const double far_goal[4] = {0.75 + 0.3, 2.5 + 0.41, 0.125, -0.25};  // 0.508 away
  EXPECT_TRUE(env->success(near_goal));
  EXPECT_FALSE(env->success(far_goal));
  const double bad[3] = {1, 2, 3};
  EXPECT_THROW(env->set_state(bad), std::exception);
  EXPECT_THROW(env->step(bad), std::exception);

  DataPolicyOptions o;
  auto roll = [&](uint64_t seed) {
    auto e = env_make("pointmaze");
    auto p = data_policy_pointmaze(o);
    p->begin_episode(*e, seed);
    std::vector<double> out;
    for (int t = 0; t < p->episode_steps(); ++t) {
      const auto a = p->act(*e);
      EXPECT_LE(std::abs(a[0]), 1.0);
      e->step(a);
      const auto st = e->state();
      out.insert(out.end(), st.begin(), st.end());
    }
    return out;
  };
  const auto r1 = roll(99), r2 = roll(99);
  EXPECT_EQ(r1, r2);
  EXPECT_EQ(r1.size(), 400u);
  EXPECT_NE(roll(98), r1);
}

// Green-dominant pixels = the particle site; returns the centroid (col, row) in mjr_readPixels order.
bool ball_centroid(const std::vector<uint8_t>& img, int h, int w, double& cx, double& cy) {
  double n = 0, sx = 0, sy = 0;
  for (int r = 0; r < h; ++r)
    for (int c = 0; c < w; ++c) {
      const uint8_t* p = &img[(r * w + c) * 3];
      if (p[1] > p[0] + 50 && p[1] > p[2] + 50) {
        n += 1;
        sx += c;
        sy += r;
      }
    }
  if (n == 0) return false;
  cx = sx / n;
  cy = sy / n;
  return true;
}

TEST(PointMazeRender, TopDownBallPositionAndTwoContexts) {
  auto env = env_make("pointmaze");
  auto other = env_make("pointmaze");  // a second OSMesa context in the same process
  const double s[4] = {1.0856, 1.9746, 0, 0};
  env->set_state(s);
  other->set_state(s);
  for (int size : {224, 64}) {
    std::vector<uint8_t> img(size * size * 3), img2(size * size * 3);
    env->render(img.data(), size, size);
    other->render(img2.data(), size, size);
    EXPECT_EQ(img, img2) << size;
    double cx, cy;
    ASSERT_TRUE(ball_centroid(img, size, size, cx, cy)) << size;
    // Pixel mapping at z = 0 (environments.md §2.4): scale = size / (2·extent·tan 22.5°), centre at world
    // (3, 3); pixel c covers [c, c+1), so the centroid index is the continuous coordinate − 0.5.
    const double scale = size / (2 * 9.734847 * std::tan(22.5 * M_PI / 180));
    const double u = size / 2.0 + scale * (s[0] + 1.2 - 3) - 0.5;
    const double v = size / 2.0 + scale * (s[1] + 1.2 - 3) - 0.5;
    EXPECT_NEAR(cx, u, size == 224 ? 0.5 : 0.4) << size;
    EXPECT_NEAR(cy, v, size == 224 ? 0.5 : 0.4) << size;
  }
  // Moving the ball +x in the world moves it right in the image; +y moves it to higher row indices
  // (row 0 is the bottom of the GL framebuffer, not flipped).
  std::vector<uint8_t> a(224 * 224 * 3), b(224 * 224 * 3);
  env->render(a.data(), 224, 224);
  const double s2[4] = {1.0856, 2.9746, 0, 0};
  env->set_state(s2);
  env->render(b.data(), 224, 224);
  double ax, ay, bx, by;
  ASSERT_TRUE(ball_centroid(a, 224, 224, ax, ay));
  ASSERT_TRUE(ball_centroid(b, 224, 224, bx, by));
  EXPECT_NEAR(by - ay, 27.776, 0.7);
  EXPECT_NEAR(bx - ax, 0, 0.3);
  // Wall tops are the wall material colour (≈ (222,161,99)): a pixel over the inner block (world (3, 2)).
  const int col = static_cast<int>(112 + 27.776 * 0), row = static_cast<int>(112 + 27.776 * (2 - 3));
  const uint8_t* px = &a[(row * 224 + col) * 3];
  EXPECT_GT(px[0], px[2] + 60);
}

TEST(MujocoRenderer, FixedCameraByNameAndIdAndFlip) {
  // A minimal scene with one fixed camera looking down at a red box on the +y side of the image.
  MujocoModelPtr m(mujoco_model_from_xml(R"(<mujoco><worldbody>
      <camera name="top" pos="0 0 5" xyaxes="1 0 0 0 1 0"/>
      <geom type="box" pos="0 1 0" size="0.4 0.4 0.1" rgba="1 0 0 1"/>
    </worldbody></mujoco>)"));
  MujocoDataPtr d(mj_makeData(m.get()));
  mj_forward(m.get(), d.get());
  MujocoRenderer r(m.get(), 48, 64);
  std::vector<uint8_t> a(48 * 64 * 3), b(48 * 64 * 3), f(48 * 64 * 3);
  r.render_camera(a.data(), d.get(), "top", 48, 64, false);
  r.render_camera(b.data(), d.get(), 0, 48, 64, false);
  r.render_camera(f.data(), d.get(), 0, 48, 64, true);
  EXPECT_EQ(a, b);
  for (int row = 0; row < 48; ++row)
    for (int k = 0; k < 64 * 3; ++k) ASSERT_EQ(f[row * 64 * 3 + k], a[(47 - row) * 64 * 3 + k]);
  // Red pixels sit in the framebuffer's upper half (world +y = image up = higher GL rows).
  double n = 0, rows = 0;
  for (int row = 0; row < 48; ++row)
    for (int c = 0; c < 64; ++c) {
      const uint8_t* p = &a[(row * 64 + c) * 3];
      if (p[0] > 100 && p[1] < 60 && p[2] < 60) n += 1, rows += row;
    }
  ASSERT_GT(n, 20);
  EXPECT_GT(rows / n, 24);
  EXPECT_THROW(r.render_camera(a.data(), d.get(), "nope", 48, 64, false), std::exception);
  EXPECT_THROW(r.render_camera(a.data(), d.get(), 0, 96, 64, false), std::exception);  // larger than created for
}

// The offscreen buffer is sized to the renderer's largest frame (eval/envs/mujoco_render.cpp): the pixels of a frame
// must not depend on how large the buffer is — the PointMaze scene (shadows, reflections, MSAA) drawn through a
// buffer of exactly 224x224 and through one of 480x640 (MuJoCo's default 640x480 and more) is bit-identical.
TEST(MujocoRenderer, PixelsDoNotDependOnTheBufferSize) {
  MujocoModelPtr m(mujoco_model_from_xml(pointmaze_mjcf()));
  MujocoDataPtr d(mj_makeData(m.get()));
  d->qpos[0] = 1.7, d->qpos[1] = 2.8;
  mj_forward(m.get(), d.get());
  mjvCamera cam;
  mjv_defaultFreeCamera(m.get(), &cam);
  MujocoRenderer exact(m.get(), 224, 224), large(m.get(), 480, 640);
  std::vector<uint8_t> a(224 * 224 * 3), b(224 * 224 * 3), c(64 * 64 * 3), e(64 * 64 * 3);
  exact.render(a.data(), d.get(), cam, 224, 224, false);
  large.render(b.data(), d.get(), cam, 224, 224, false);
  EXPECT_EQ(a, b);
  exact.render(c.data(), d.get(), cam, 64, 64, false);  // a smaller frame through the same buffers
  large.render(e.data(), d.get(), cam, 64, 64, false);
  EXPECT_EQ(c, e);
  long lit = 0;  // the frame is a scene, not a cleared buffer
  for (uint8_t v : a) lit += v > 20;
  EXPECT_GT(lit, 224 * 224);
}

// Finite actions are clipped to [-1, 1] as the reference; ±inf (silently clipped before) is refused, and
// start states inside the inner block or outside the maze are refused.
TEST(PointMazeEnv, RefusesNonFiniteActionsAndStatesInsideWalls) {
  auto env = env_make("pointmaze");
  const double s[4] = {0.75, 2.5, 0, 0};
  env->set_state(s);
  EXPECT_THROW(env->step(std::vector<double>{INFINITY, 0}), Error);
  EXPECT_THROW(env->step(std::vector<double>{0, -INFINITY}), Error);
  EXPECT_EQ(env->state(), (std::vector<double>{0.75, 2.5, 0, 0}));
  for (auto [x, y] : {std::pair{1.8, 1.0}, std::pair{1e300, 1.0}, std::pair{0.2, 1.0}, std::pair{1.0, 3.4}}) {
    const double b[4] = {x, y, 0, 0};
    EXPECT_THROW(env->set_state(b), Error) << x << "," << y;
  }
  const double fast[4] = {0.75, 2.5, 1e6, 0};
  EXPECT_THROW(env->set_state(fast), Error);
  const double top_row[4] = {1.8, 2.8, 0, 0};  // above the inner block: free
  EXPECT_NO_THROW(env->set_state(top_row));
}

}  // namespace
}  // namespace jwm
