// test_datagen.cpp — `gen-data` in one process: dataset layout, transition consistency with the env's
// own step rule, determinism, per-episode seeding (prefix property), bad options leave no file.
#include <gtest/gtest.h>

#include <cmath>
#include <filesystem>

#include "comm/comm.h"
#include "data/trajectory.h"
#include "eval/datagen/datagen.h"
#include "eval/envs/policy.h"
#include "eval/envs/wall_sim.h"

namespace jwm {
namespace {

Comm& world() {
  static MpiSession mpi(nullptr, nullptr);
  static Comm c;
  return c;
}

std::string tmp(const std::string& name) {
  const auto dir = std::filesystem::temp_directory_path() / "jwm_test_datagen";
  std::filesystem::create_directories(dir);
  return (dir / name).string();
}

DatagenOptions wall_opts(const std::string& out, int64_t n, uint64_t seed) {
  DatagenOptions o;
  o.env = "wall";
  o.out = out;
  o.episodes = n;
  o.steps = 8;
  o.seed = seed;
  o.render_size = 24;
  o.progress = false;
  return o;
}

void expect_same_episode(const Episode& a, const Episode& b) {
  EXPECT_EQ(a.T, b.T);
  EXPECT_EQ(a.frames, b.frames);
  EXPECT_EQ(a.actions, b.actions);
  EXPECT_EQ(a.state, b.state);
  EXPECT_EQ(a.proprio, b.proprio);
}

TEST(Datagen, WallDatasetLayoutAndTransitions) {
  const std::string path = tmp("wall_a.h5");
  datagen_run(world(), wall_opts(path, 5, 3));
  EXPECT_FALSE(std::filesystem::exists(path + ".partial"));
  TrajectoryReader r(path);
  EXPECT_EQ(r.info().env, "wall");
  EXPECT_EQ(r.n_episodes(), 5);
  EXPECT_EQ(r.info().height, 24);
  EXPECT_EQ(r.info().action_dim, 2);
  EXPECT_EQ(r.info().state_dim, 2);
  for (int64_t i = 0; i < 5; ++i) {
    const Episode ep = r.read_episode(i);
    ASSERT_EQ(ep.T, 8);
    // Last action row is padding.
    EXPECT_EQ(ep.actions[14], 0.f);
    EXPECT_EQ(ep.actions[15], 0.f);
    for (int t = 0; t + 1 < 8; ++t) {
      const double len = std::hypot(ep.actions[2 * t], ep.actions[2 * t + 1]);
      EXPECT_GE(len, 0.2 - 1e-6);
      EXPECT_LE(len, 1.8 + 1e-6);
      // state[t+1] = DotWall step of (state[t], action[t]) (stored as float32).
      const WallPos q = wall_step({ep.state[2 * t], ep.state[2 * t + 1]}, ep.actions[2 * t], ep.actions[2 * t + 1]);
      EXPECT_NEAR(q.x, ep.state[2 * t + 2], 1e-3) << i << " " << t;
      EXPECT_NEAR(q.y, ep.state[2 * t + 3], 1e-3) << i << " " << t;
      EXPECT_EQ(ep.proprio[2 * t], ep.state[2 * t]);
    }
    // Frame 0 is the render of state 0 at the requested size.
    std::vector<uint8_t> img(24 * 24 * 3);
    wall_render(img.data(), {ep.state[0], ep.state[1]}, 24, 24);
    int diff = 0;
    for (size_t k = 0; k < img.size(); ++k) diff = std::max(diff, std::abs(int(img[k]) - int(ep.frames[k])));
    EXPECT_LE(diff, 1);  // float32 rounding of the stored state
  }
}

TEST(Datagen, DeterministicAndPerEpisodeSeeded) {
  const std::string a = tmp("wall_det_a.h5"), b = tmp("wall_det_b.h5"), c = tmp("wall_det_c.h5"),
                    d = tmp("wall_det_d.h5");
  datagen_run(world(), wall_opts(a, 4, 11));
  datagen_run(world(), wall_opts(b, 4, 11));
  datagen_run(world(), wall_opts(c, 6, 11));  // more episodes: the first 4 must not change
  datagen_run(world(), wall_opts(d, 4, 12));
  TrajectoryReader ra(a), rb(b), rc(c), rd(d);
  for (int64_t i = 0; i < 4; ++i) {
    expect_same_episode(ra.read_episode(i), rb.read_episode(i));
    expect_same_episode(ra.read_episode(i), rc.read_episode(i));
    EXPECT_NE(ra.read_episode(i).state, rd.read_episode(i).state);
  }
  EXPECT_NE(ra.read_episode(0).state, ra.read_episode(1).state);
}

TEST(Datagen, PointMazeSmallDataset) {
  const std::string path = tmp("pm.h5");
  DatagenOptions o;
  o.env = "pointmaze";
  o.out = path;
  o.episodes = 2;
  o.steps = 6;
  o.seed = 5;
  o.render_size = 32;
  o.progress = false;
  datagen_run(world(), o);
  TrajectoryReader r(path);
  EXPECT_EQ(r.info().state_dim, 4);
  EXPECT_DOUBLE_EQ(r.info().control_hz, 20.0);
  const Episode ep = r.read_episode(1);
  ASSERT_EQ(ep.T, 6);
  EXPECT_EQ(ep.state[2], 0.f);  // episodes start at rest
  for (int t = 0; t + 1 < 6; ++t) EXPECT_LE(std::abs(ep.actions[2 * t]), 1.f);
  EXPECT_NE(ep.state[0], ep.state[4 * 5]);  // the ball moved
  const size_t frame = 32 * 32 * 3;
  EXPECT_NE(std::vector<uint8_t>(ep.frames.begin(), ep.frames.begin() + frame),
            std::vector<uint8_t>(ep.frames.end() - frame, ep.frames.end()));
}

TEST(Datagen, BadOptionsLeaveNoFile) {
  const std::string path = tmp("bad.h5");
  std::filesystem::remove(path);
  auto o = wall_opts(path, 2, 0);
  o.env = "walll";
  EXPECT_THROW(datagen_run(world(), o), std::exception);
  o = wall_opts(path, 0, 0);
  EXPECT_THROW(datagen_run(world(), o), std::exception);
  o = wall_opts(path, 2, 0);
  o.format = "mp4";
  EXPECT_THROW(datagen_run(world(), o), std::exception);
  EXPECT_FALSE(std::filesystem::exists(path));
  EXPECT_FALSE(std::filesystem::exists(path + ".partial"));
  EXPECT_EQ(data_policy_reference_episodes("wall"), 1920);
  EXPECT_EQ(data_policy_reference_episodes("pointmaze"), 2000);
  EXPECT_THROW(data_policy_reference_episodes("nope"), std::exception);
}

}  // namespace
}  // namespace jwm
