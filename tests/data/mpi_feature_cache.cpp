// mpi_feature_cache.cpp — run under `mpirun -n 2`: the feature cache built by 2 ranks is byte-identical to the
// one built by 1 rank (a size-1 sub-communicator), also after an interrupted 2-rank run is resumed.
#include <gtest/gtest.h>
#include <unistd.h>

#include <filesystem>
#include <fstream>
#include <iterator>

#include "base/check.h"
#include "comm/comm.h"
#include "data/feature_cache.h"
#include "data/feature_cache_build.h"
#include "data/hdf5_util.h"
#include "data/trajectory.h"
#include "model/encoder.h"

namespace fs = std::filesystem;
using namespace jwm;

namespace {

constexpr int kH = 20, kW = 24;
const int64_t kLengths[] = {6, 3, 8, 5, 4};  // 5 episodes: rank 0 gets 3, rank 1 gets 2

std::string g_dir;

std::string slurp(const std::string& p) {
  std::ifstream f(p, std::ios::binary);
  return {std::istreambuf_iterator<char>(f), {}};
}

// A moving bright square on a dark background: non-trivial features for the pyramid encoder.
void make_dataset(const std::string& path) {
  TrajectoryInfo in;
  in.env = "test";
  in.control_hz = 10;
  in.provenance = "mpi_feature_cache";
  in.n_episodes = 5;
  in.action_dim = 2, in.proprio_dim = 2, in.state_dim = 2;
  in.height = kH, in.width = kW;
  TrajectoryWriter w(path, in);
  for (int64_t i = 0; i < 5; ++i) {
    Episode ep;
    ep.T = kLengths[i];
    ep.frames.assign(ep.T * kH * kW * 3, 10);
    for (int64_t t = 0; t < ep.T; ++t)
      for (int y = 0; y < 5; ++y)
        for (int x = 0; x < 5; ++x)
          for (int c = 0; c < 3; ++c)
            ep.frames[((t * kH + (2 * t + i + y) % kH) * kW + (3 * t + x) % kW) * 3 + c] = uint8_t(200 + 20 * c);
    ep.actions.assign(ep.T * 2, float(i));
    ep.proprio.assign(ep.T * 2, float(-i));
    ep.state.assign(ep.T * 2, 0.5f);
    w.write_episode(i, ep);
  }
  w.finalize();
}

FeatureCacheOptions opts(const std::string& data, const std::string& out) {
  FeatureCacheOptions o;
  o.data = data;
  o.out = out;
  o.batch = 3;
  o.dtype = FeatureDtype::f16;
  o.compress = 1;
  o.progress = false;
  o.command = "mpi_feature_cache";
  return o;
}

std::unique_ptr<FrameEncoder> pyramid() {
  EncoderOptions eo;
  eo.name = "pyramid";
  return encoder_make(eo);
}

}  // namespace

TEST(MpiFeatureCache, SameBytesForOneAndTwoRanks) {
  Comm world;
  ASSERT_EQ(world.size(), 2) << "run under mpirun -n 2";
  const std::string data = g_dir + "/traj.h5", one = g_dir + "/np1.h5", two = g_dir + "/np2.h5";
  const std::string resumed = g_dir + "/np2_resumed.h5";
  if (world.is_root()) make_dataset(data);
  world.barrier();

  // 1 rank: rank 0 alone in a sub-communicator.
  Comm solo = world.split(world.rank(), 0);
  if (world.is_root()) {
    Comm& c1 = solo;
    auto enc = pyramid();
    feature_cache_build(c1, *enc, opts(data, one));
  }
  world.barrier();

  auto enc = pyramid();
  feature_cache_build(world, *enc, opts(data, two));

  // Interrupted after one episode per rank, then resumed with the same command.
  FeatureCacheOptions stop = opts(data, resumed);
  stop.stop_after = 1;
  std::string err;
  try {
    feature_cache_build(world, *enc, stop);
  } catch (const Error& e) {
    err = e.what();
  }
  EXPECT_NE(err.find("stopped after 1"), std::string::npos) << err;
  EXPECT_FALSE(fs::exists(resumed));
  feature_cache_build(world, *enc, opts(data, resumed));

  if (world.is_root()) {
    FeatureCacheReader r1(one), r2(two), r3(resumed);
    ASSERT_EQ(r2.n_episodes(), 5);
    EXPECT_EQ(r1.info().encoder.name, "pyramid");
    h5::Loc f1 = h5::file_open(one, false), f2 = h5::file_open(two, false), f3 = h5::file_open(resumed, false);
    for (int64_t i = 0; i < 5; ++i) {
      const std::string ep = fmt::format("{:06d}", i);
      auto a = h5::dset_read_bytes(h5::group_open(h5::group_open(f1, "episodes"), ep), "features");
      auto b = h5::dset_read_bytes(h5::group_open(h5::group_open(f2, "episodes"), ep), "features");
      auto c = h5::dset_read_bytes(h5::group_open(h5::group_open(f3, "episodes"), ep), "features");
      EXPECT_EQ(a.size(), size_t(kLengths[i]) * r1.info().n_tokens * r1.info().width * 2);
      EXPECT_TRUE(a == b) << "episode " << i << ": np 1 and np 2 features differ";
      EXPECT_TRUE(a == c) << "episode " << i << ": resumed features differ";
      // Features are not all alike (the encoder saw the moving square).
      EXPECT_NE(std::vector<uint8_t>(a.begin(), a.begin() + a.size() / kLengths[i]),
                std::vector<uint8_t>(a.end() - a.size() / kLengths[i], a.end()));
    }
    EXPECT_TRUE(slurp(one) == slurp(two)) << "whole files differ between np 1 and np 2";
    EXPECT_TRUE(slurp(one) == slurp(resumed)) << "whole files differ after resume";
  }
  world.barrier();
}

int main(int argc, char** argv) {
  MpiSession session(&argc, &argv);
  ::testing::InitGoogleTest(&argc, argv);
  Comm world;
  g_dir = (fs::temp_directory_path() / fmt::format("jwm_mpi_fcache_{}", ::getpid())).string();
  world.bcast(g_dir);
  if (world.is_root()) fs::create_directories(g_dir);
  world.barrier();
  if (world.rank() != 0) ::testing::GTEST_FLAG(output) = "";
  int rc = RUN_ALL_TESTS();
  int64_t worst = world.allreduce_max(int64_t(rc));
  if (world.is_root()) fs::remove_all(g_dir);
  return static_cast<int>(worst);
}
