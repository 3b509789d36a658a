// test_hdf5_util.cpp — the seal and the isolated probe of h5::file_open: a sealed file is checked by its digest
// (any changed byte refused, naming the damaged dataset when the probe finds it), unsealed files are probed in
// a child process, a crash there is a one-line error in the parent, and writing unseals.
#include <gtest/gtest.h>

#include <algorithm>
#include <cstdio>
#include <cstring>
#include <filesystem>
#include <fstream>
#include <string>
#include <vector>

#include "data/feature_cache.h"
#include "data/hdf5_util.h"
#include "data/trajectory.h"
#include "tests/test_util.h"

using namespace jwm;
namespace fs = std::filesystem;

namespace {

std::string tmp(const std::string& name) { return ::testing::TempDir() + "/hdf5_util_" + name; }

// A small file with one chunked (checksummed) dataset and one attribute; sealed unless told otherwise.
std::string make(const std::string& name, bool seal) {
  const std::string p = tmp(name);
  {
    h5::Loc f = h5::file_create(p);
    h5::attr_write_i64(f, "complete", 1);
    h5::Loc g = h5::group_create(f, "grp");
    std::vector<float> v(64 * 16);
    for (std::size_t i = 0; i < v.size(); ++i) v[i] = float(i);
    h5::dset_write(g, "data", {h5::Dtype::f32, {64, 16}, {8, 16}, 0}, v.data());
  }
  if (seal) h5::file_seal(p);
  return p;
}

std::vector<char> read_all(const std::string& p) {
  std::ifstream in(p, std::ios::binary);
  return std::vector<char>(std::istreambuf_iterator<char>(in), {});
}
void write_all(const std::string& p, const std::vector<char>& b) {
  std::ofstream out(p, std::ios::binary | std::ios::trunc);
  out.write(b.data(), std::streamsize(b.size()));
}
// Offset of the raw bytes of /grp/data's first element (float 1.0f follows 0.0f): inside the chunk data.
std::size_t data_offset(const std::vector<char>& b) {
  const float one = 1.0f;
  for (std::size_t i = 512; i + 8 <= b.size(); ++i)
    if (std::memcmp(&b[i], &one, 4) == 0 && b[i - 1] == 0 && b[i - 4] == 0) return i;
  return 0;
}

}  // namespace

TEST(Hdf5Seal, SealedFileOpensAndReads) {
  const std::string p = make("ok.h5", true);
  EXPECT_TRUE(h5::file_is_sealed(p));
  h5::Loc f = h5::file_open(p, false);
  EXPECT_EQ(h5::attr_read_i64(f, "complete"), 1);
  std::vector<float> v(64 * 16);
  h5::dset_read(h5::group_open(f, "grp"), "data", h5::Dtype::f32, v.data());
  EXPECT_EQ(v[100], 100.0f);
}

TEST(Hdf5Seal, ChangedByteRefusedNamingTheDataset) {
  const std::string p = make("flip.h5", true);
  auto b = read_all(p);
  const std::size_t off = data_offset(b);
  ASSERT_GT(off, 512u);
  b[off + 40] ^= 0x5A;
  write_all(p, b);
  const std::string e = test::error_of([&] { h5::file_open(p, false); });
  EXPECT_NE(e.find("flip.h5: damaged: its content does not match the digest jwm sealed it with"), std::string::npos) << e;
  EXPECT_NE(e.find("key /grp/data"), std::string::npos) << "the probe names the dataset: " << e;
}

TEST(Hdf5Seal, ChangeOutsideAnyDatasetIsStillRefused) {
  // a byte flipped in unused space (past HDF5's structures, inside the file) or the file extended: the digest
  // catches what no HDF5 checksum covers
  const std::string p = make("tail.h5", true);
  auto b = read_all(p);
  b.push_back('x');
  write_all(p, b);
  const std::string e = test::error_of([&] { h5::file_open(p, false); });
  EXPECT_NE(e.find("but jwm sealed it at"), std::string::npos) << e;
}

TEST(Hdf5Seal, DamagedSealRecordMeansUnsealedNotDamaged) {
  const std::string p = make("record.h5", true);
  auto b = read_all(p);
  b[12] ^= 1;  // inside the record's size field: its own check fails, so the file counts as unsealed
  write_all(p, b);
  EXPECT_FALSE(h5::file_is_sealed(p));
  EXPECT_NO_THROW(h5::file_open(p, false));  // probed, then opened: the HDF5 content is intact
}

TEST(Hdf5Seal, WritableOpenUnseals) {
  const std::string p = make("rw.h5", true);
  {
    h5::Loc f = h5::file_open(p, true);
    h5::attr_write_i64(f, "complete", 0);
  }
  EXPECT_FALSE(h5::file_is_sealed(p));
  h5::Loc f = h5::file_open(p, false);  // not "damaged": the change was made through jwm's writer
  EXPECT_EQ(h5::attr_read_i64(f, "complete"), 0);
}

TEST(Hdf5Seal, SealNeedsJwmsUserBlock) {
  const std::string p = tmp("plain.bin");
  write_all(p, std::vector<char>(2000, 'a'));
  EXPECT_NE(test::error_of([&] { h5::file_seal(p); }).find("expected an HDF5 file with jwm's 512-byte user block"),
            std::string::npos);
}

TEST(Hdf5Probe, UnsealedDamagedChunkNamesTheDataset) {
  const std::string p = make("unsealed.h5", false);
  EXPECT_FALSE(h5::file_is_sealed(p));
  EXPECT_NO_THROW(h5::file_open(p, false));
  auto b = read_all(p);
  b[data_offset(b) + 40] ^= 0x5A;
  write_all(p, b);
  const std::string e = test::error_of([&] { h5::file_open(p, false); });
  EXPECT_NE(e.find("unsealed.h5: key /grp/data: rows"), std::string::npos) << e;
  EXPECT_NE(e.find("checksum mismatch"), std::string::npos) << e;
}

TEST(Hdf5Probe, KnownLibraryCrashesAreOneLineErrors) {
  // inputs on which libhdf5 1.10.8 itself crashes (found by tests/fuzz: SEGV in H5Dread under the trajectory
  // reader, heap overflow under H5Aexists in the cache reader): read as the fuzz harnesses read them, they
  // must be an error in this process, never a crash of it
  const fs::path dir = fs::path(JWM_SOURCE_DIR) / "tests/fuzz/known-hdf5";
  int n = 0;
  for (const char* kind : {"trajectory", "feature_cache"})
    for (const auto& e : fs::directory_iterator(dir / kind)) {
      const std::string p = tmp("known_" + std::to_string(++n) + ".h5");
      fs::copy_file(e.path(), p, fs::copy_options::overwrite_existing);
      const std::string msg = test::error_of([&] {
        if (std::string(kind) == "trajectory") {
          TrajectoryReader r(p);
          for (int64_t i = 0; i < std::min<int64_t>(r.n_episodes(), 4); ++i) (void)r.read_episode(i);
        } else {
          FeatureCacheReader r(p);
          for (int64_t i = 0; i < std::min<int64_t>(r.n_episodes(), 4); ++i) (void)r.read_actions(i);
        }
      });
      EXPECT_NE(msg, "") << e.path() << " was read without complaint";
      EXPECT_EQ(msg.find('\n'), std::string::npos);
      RecordProperty("known_" + std::to_string(n), msg);
      std::printf("%s: %s\n", e.path().filename().c_str(), msg.c_str());
    }
  EXPECT_GE(n, 2) << "the known crash inputs are missing from " << dir;
}
