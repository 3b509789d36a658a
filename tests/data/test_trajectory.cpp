// test_trajectory.cpp — trajectory HDF5 format: round trip, h5py readability, refusal of bad files.
#include "data/trajectory.h"
#include "tests/test_util.h"

#include <gtest/gtest.h>

#include <cstdio>
#include <filesystem>
#include <fstream>

#include "base/check.h"
#include "data/hdf5_util.h"
using jwm::test::error_of;

namespace fs = std::filesystem;
using namespace jwm;

namespace {

std::string tmp_path(const std::string& name) {
  fs::path d = fs::temp_directory_path() / fmt::format("jwm_test_traj_{}", ::getpid());
  fs::create_directories(d);
  return (d / name).string();
}

TrajectoryInfo small_info(int64_t n) {
  TrajectoryInfo in;
  in.env = "wall";
  in.control_hz = 10;
  in.provenance = "test_trajectory seed=1";
  in.n_episodes = n;
  in.action_dim = 2;
  in.proprio_dim = 3;
  in.state_dim = 4;
  in.height = 5;
  in.width = 6;
  return in;
}

// Values depend on (episode, element) so a swapped episode or transposed array is detected.
Episode make_episode(const TrajectoryInfo& in, int64_t idx, int64_t T) {
  Episode ep;
  ep.T = T;
  ep.frames.resize(T * in.height * in.width * 3);
  for (std::size_t k = 0; k < ep.frames.size(); ++k) ep.frames[k] = static_cast<uint8_t>((k * 7 + idx * 31) % 251);
  auto fill = [&](std::vector<float>& v, int cols, float base) {
    v.resize(T * cols);
    for (std::size_t k = 0; k < v.size(); ++k) v[k] = base + idx * 1000.f + 0.25f * k;
  };
  fill(ep.actions, in.action_dim, 1);
  fill(ep.proprio, in.proprio_dim, 2);
  fill(ep.state, in.state_dim, 3);
  return ep;
}

void write_dataset(const std::string& path, int64_t n) {
  TrajectoryInfo in = small_info(n);
  TrajectoryWriter w(path, in);
  // Out of order on purpose: MPI writers hand episodes over in arbitrary order.
  for (int64_t i = n - 1; i >= 0; --i) w.write_episode(i, make_episode(in, i, 3 + i));
  w.finalize();
}


}  // namespace

TEST(Trajectory, RoundTrip) {
  std::string p = tmp_path("rt.h5");
  write_dataset(p, 3);
  EXPECT_TRUE(fs::exists(p));
  EXPECT_FALSE(fs::exists(p + ".partial"));
  TrajectoryReader r(p);
  TrajectoryInfo in = small_info(3);
  EXPECT_EQ(r.info().env, "wall");
  EXPECT_EQ(r.info().provenance, in.provenance);
  EXPECT_DOUBLE_EQ(r.info().control_hz, 10);
  EXPECT_EQ(r.n_episodes(), 3);
  EXPECT_EQ(r.info().action_dim, 2);
  EXPECT_EQ(r.info().proprio_dim, 3);
  EXPECT_EQ(r.info().state_dim, 4);
  EXPECT_EQ(r.info().height, 5);
  EXPECT_EQ(r.info().width, 6);
  for (int64_t i = 0; i < 3; ++i) {
    EXPECT_EQ(r.episode_length(i), 3 + i);
    Episode want = make_episode(in, i, 3 + i);
    Episode got = r.read_episode(i);
    EXPECT_EQ(got.T, want.T);
    EXPECT_EQ(got.frames, want.frames);
    EXPECT_EQ(got.actions, want.actions);
    EXPECT_EQ(got.proprio, want.proprio);
    EXPECT_EQ(got.state, want.state);
    Episode nof = r.read_episode(i, false);
    EXPECT_TRUE(nof.frames.empty());
    EXPECT_EQ(nof.actions, want.actions);
  }
  EXPECT_THROW(r.episode_length(3), Error);
}

// The documented schema is what h5py sees (docs/data-formats.md).
TEST(Trajectory, ReadableByH5py) {
  // A missing python3 or h5py fails the test (the project's rule: a missing dependency is a failure).
  ASSERT_TRUE(fs::exists("/usr/bin/python3")) << "/usr/bin/python3 missing (bash scripts/install-deps.sh)";
  std::string p = tmp_path("py.h5");
  write_dataset(p, 2);
  std::string script = tmp_path("check.py");
  std::ofstream(script) << R"(import sys, h5py, numpy as np
f = h5py.File(sys.argv[1], 'r')
a = f.attrs
assert a['complete'] == 1 and a['format_version'] == 1 and a['n_episodes'] == 2, dict(a)
env = a['env']; env = env.decode() if isinstance(env, bytes) else env
assert env == 'wall', env
e = f['episodes/000001']
assert e.attrs['length'] == 4
fr = e['frames']
assert fr.dtype == np.uint8 and fr.shape == (4, 5, 6, 3), (fr.dtype, fr.shape)
k = np.arange(4*5*6*3)
assert (fr[()].reshape(-1) == ((k*7 + 31) % 251)).all()
ac = e['actions'][()]
assert ac.dtype == np.float32 and ac.shape == (4, 2)
assert np.allclose(ac.reshape(-1), 1 + 1000 + 0.25*np.arange(8))
assert e['proprio'].shape == (4, 3) and e['state'].shape == (4, 4)
print('ok')
)";
  std::string cmd = fmt::format("/usr/bin/python3 {} {} 2>&1", script, p);
  FILE* pipe = popen(cmd.c_str(), "r");
  ASSERT_NE(pipe, nullptr);
  char buf[4096];
  std::string out;
  while (fgets(buf, sizeof buf, pipe)) out += buf;
  int rc = pclose(pipe);
  EXPECT_EQ(out.find("No module named"), std::string::npos) << "h5py or numpy missing (bash scripts/install-deps.sh): " << out;
  EXPECT_EQ(rc, 0) << out;
  EXPECT_NE(out.find("ok"), std::string::npos) << out;
}

TEST(Trajectory, InterruptedWriterLeavesOnlyPartial) {
  std::string p = tmp_path("intr.h5");
  fs::remove(p);
  {
    TrajectoryInfo in = small_info(2);
    TrajectoryWriter w(p, in);
    w.write_episode(0, make_episode(in, 0, 3));
  }  // destroyed without finalize
  EXPECT_FALSE(fs::exists(p));
  ASSERT_TRUE(fs::exists(p + ".partial"));
  std::string e = error_of([&] { TrajectoryReader r(p + ".partial"); });
  EXPECT_NE(e.find("complete"), std::string::npos) << e;
}

TEST(Trajectory, FinalizeRequiresEveryEpisode) {
  std::string p = tmp_path("missing_ep.h5");
  TrajectoryInfo in = small_info(3);
  TrajectoryWriter w(p, in);
  w.write_episode(0, make_episode(in, 0, 3));
  w.write_episode(2, make_episode(in, 2, 3));
  std::string e = error_of([&] { w.finalize(); });
  EXPECT_NE(e.find("episode 1"), std::string::npos) << e;
  EXPECT_FALSE(fs::exists(p));
}

TEST(Trajectory, WriterRejectsWrongSizes) {
  std::string p = tmp_path("badsize.h5");
  TrajectoryInfo in = small_info(1);
  TrajectoryWriter w(p, in);
  Episode ep = make_episode(in, 0, 3);
  ep.actions.pop_back();
  std::string e = error_of([&] { w.write_episode(0, ep); });
  EXPECT_NE(e.find("actions"), std::string::npos) << e;
  Episode ep2 = make_episode(in, 0, 3);
  EXPECT_THROW(w.write_episode(1, ep2), Error);  // index beyond n_episodes
}

namespace {
// Writes a valid file, then lets `mutate` break it in place (through raw HDF5).
std::string broken_file(const std::string& name, const std::function<void(h5::Loc&)>& mutate) {
  std::string p = tmp_path(name);
  write_dataset(p, 2);
  h5::Loc f = h5::file_open(p, true);
  mutate(f);
  return p;
}
}  // namespace

TEST(Trajectory, RefusesMissingKey) {
  std::string p = broken_file("nokey.h5", [](h5::Loc& f) {
    H5Ldelete(f.id(), "/episodes/000001/proprio", H5P_DEFAULT);
  });
  std::string e = error_of([&] { TrajectoryReader r(p); });
  EXPECT_NE(e.find(p), std::string::npos) << e;
  EXPECT_NE(e.find("/episodes/000001/proprio"), std::string::npos) << e;
  EXPECT_NE(e.find("missing"), std::string::npos) << e;
  EXPECT_EQ(e.find('\n'), std::string::npos) << e;
}

TEST(Trajectory, RefusesWrongDtype) {
  std::string p = broken_file("dtype.h5", [](h5::Loc& f) {
    H5Ldelete(f.id(), "/episodes/000000/actions", H5P_DEFAULT);
    h5::Loc g = h5::group_open(h5::group_open(f, "episodes"), "000000");
    std::vector<double> v(3 * 2, 0.0);
    h5::dset_write(g, "actions", {h5::Dtype::f64, {3, 2}, {}, 0}, v.data());
  });
  std::string e = error_of([&] { TrajectoryReader r(p); });
  EXPECT_NE(e.find("/episodes/000000/actions"), std::string::npos) << e;
  EXPECT_NE(e.find("expected float32, got float64"), std::string::npos) << e;
}

TEST(Trajectory, RefusesWrongShape) {
  std::string p = broken_file("shape.h5", [](h5::Loc& f) {
    H5Ldelete(f.id(), "/episodes/000001/state", H5P_DEFAULT);
    h5::Loc g = h5::group_open(h5::group_open(f, "episodes"), "000001");
    std::vector<float> v(4 * 5, 0.f);
    h5::dset_write(g, "state", {h5::Dtype::f32, {4, 5}, {}, 0}, v.data());  // S=4 expected
  });
  std::string e = error_of([&] { TrajectoryReader r(p); });
  EXPECT_NE(e.find("/episodes/000001/state"), std::string::npos) << e;
  EXPECT_NE(e.find("expected shape (4, 4), got (4, 5)"), std::string::npos) << e;
}

TEST(Trajectory, RefusesIncompleteFlag) {
  std::string p = broken_file("incomplete.h5", [](h5::Loc& f) { h5::attr_write_i64(f, "complete", 0); });
  std::string e = error_of([&] { TrajectoryReader r(p); });
  EXPECT_NE(e.find("complete"), std::string::npos) << e;
  EXPECT_NE(e.find(p), std::string::npos) << e;
}

TEST(Trajectory, RefusesTruncatedFile) {
  std::string p = tmp_path("trunc.h5");
  write_dataset(p, 3);
  auto size = fs::file_size(p);
  // Truncating at several points: header gone, mid-data, and just the tail.
  for (double frac : {0.001, 0.5, 0.9}) {
    std::string q = tmp_path(fmt::format("trunc_{}.h5", frac));
    fs::copy_file(p, q, fs::copy_options::overwrite_existing);
    fs::resize_file(q, static_cast<uintmax_t>(size * frac));
    std::string e = error_of([&] {
      TrajectoryReader r(q);
      for (int64_t i = 0; i < r.n_episodes(); ++i) r.read_episode(i);
    });
    EXPECT_NE(e, "") << "truncation at " << frac << " was not detected";
    EXPECT_NE(e.find(q), std::string::npos) << e;
    EXPECT_EQ(e.find('\n'), std::string::npos) << e;
  }
}

TEST(Trajectory, RefusesNonHdf5AndMissingFile) {
  std::string p = tmp_path("garbage.h5");
  std::ofstream(p) << "this is not an hdf5 file";
  std::string e = error_of([&] { TrajectoryReader r(p); });
  EXPECT_NE(e.find("not an HDF5 file"), std::string::npos) << e;
  e = error_of([&] { TrajectoryReader r(tmp_path("does_not_exist.h5")); });
  EXPECT_NE(e.find("not found"), std::string::npos) << e;
}

namespace {
// Removes this process's scratch directory after all tests.
struct ScratchCleanup : ::testing::Environment {
  void TearDown() override { std::error_code ec; fs::remove_all(fs::temp_directory_path() / fmt::format("jwm_test_traj_{}", ::getpid()), ec); }
};
const auto* const kScratchCleanup = ::testing::AddGlobalTestEnvironment(new ScratchCleanup);
}  // namespace
