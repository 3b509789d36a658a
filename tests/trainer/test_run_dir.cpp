// test_run_dir.cpp — the run directory's claim and lock (trainer/run_dir.h, Note [Run directory ownership]) on
// planted directories, without training: each rule refuses with its one line and leaves the directory as it was;
// the lock excludes a second holder (another open file description, as another process would have) and is gone
// with its holder; the cache identity is the seal's digest, or the head-tail digest of an unsealed file.
// End to end (two processes, kill -9, MPMD): tests/cli/test_run_dir.sh.
#include <gtest/gtest.h>

#include <fmt/format.h>
#include <unistd.h>

#include <filesystem>
#include <fstream>

#include "data/hdf5_util.h"
#include "tests/test_util.h"
#include "trainer/run_dir.h"

using namespace jwm;
using jwm::test::error_of;
namespace fs = std::filesystem;

namespace {

struct RunDirTest : ::testing::Test {
  fs::path root;
  void SetUp() override {
    root = fs::temp_directory_path() / fs::path("jwm_run_dir_" + std::to_string(::getpid()) + "_" +
                                                ::testing::UnitTest::GetInstance()->current_test_info()->name());
    fs::remove_all(root);
    fs::create_directories(root);
  }
  void TearDown() override { fs::remove_all(root); }
  std::string dir(const char* n) const { return (root / n).string(); }
};

const RunIdentity kId{"cfg-hash-1", "c.h5", "seal:0123456789abcdef"};

void touch(const fs::path& p, const std::string& s = "x") {
  fs::create_directories(p.parent_path());
  std::ofstream(p) << s;
}

TEST_F(RunDirTest, FreshRunMarksANewOrEmptyDirectory) {
  { const auto l = run_dir_claim(dir("new/run"), kId, false); }
  std::ifstream f(root / "new/run/run.json");
  const std::string s((std::istreambuf_iterator<char>(f)), std::istreambuf_iterator<char>());
  EXPECT_NE(s.find("\"config_hash\": \"cfg-hash-1\""), std::string::npos) << s;
  EXPECT_NE(s.find("\"identity\": \"seal:0123456789abcdef\""), std::string::npos) << s;
  fs::create_directories(root / "empty");
  EXPECT_NO_THROW(run_dir_claim(dir("empty"), kId, false));
  EXPECT_TRUE(fs::exists(root / "empty/run.json"));
}

TEST_F(RunDirTest, RefusesADirectoryJwmDidNotCreate) {
  touch(root / "user/notes.txt");
  EXPECT_NE(error_of([&] { run_dir_claim(dir("user"), kId, false); })
                .find("an existing directory jwm did not create (no run.json; it holds 'notes.txt')"),
            std::string::npos);
  EXPECT_NE(error_of([&] { run_dir_claim(dir("user"), kId, true); }).find("an existing directory jwm did not create"),
            std::string::npos);
  EXPECT_FALSE(fs::exists(root / "user/run.lock"));  // nothing written into it
  fs::create_directories(root / "bare");
  EXPECT_NE(error_of([&] { run_dir_claim(dir("bare"), kId, true); }).find("--resume: "), std::string::npos);
  touch(root / "file");
  EXPECT_NE(error_of([&] { run_dir_claim(dir("file"), kId, false); }).find("exists and is not a directory"),
            std::string::npos);
}

TEST_F(RunDirTest, AFreshRunNeverStartsOverOnCheckpoints) {
  { const auto l = run_dir_claim(dir("r"), kId, false); }
  fs::create_directories(root / "r/checkpoints/epoch-0001");
  fs::create_directory_symlink("epoch-0001", root / "r/checkpoints/latest");
  EXPECT_NE(error_of([&] { run_dir_claim(dir("r"), kId, false); }).find("already holds a checkpoint (checkpoints/latest)"),
            std::string::npos);
  fs::remove_all(root / "r/checkpoints/epoch-0001");  // latest dangles
  EXPECT_NE(error_of([&] { run_dir_claim(dir("r"), kId, false); })
                .find("checkpoints/latest -> epoch-0001 (a checkpoint that no longer exists)"),
            std::string::npos);
  EXPECT_NE(error_of([&] { run_dir_claim(dir("r"), kId, true); })
                .find("--resume: " + dir("r") + "/checkpoints/latest -> epoch-0001: the checkpoint it points at does not exist"),
            std::string::npos);
  fs::remove(root / "r/checkpoints/latest");
  fs::create_directories(root / "r/checkpoints/step-00000004");  // checkpoints without latest
  EXPECT_NE(error_of([&] { run_dir_claim(dir("r"), kId, false); }).find("already holds a checkpoint (checkpoints/step-00000004)"),
            std::string::npos);
}

TEST_F(RunDirTest, OneRunPerDirectory) {
  { const auto l = run_dir_claim(dir("r"), kId, false); }
  touch(root / "r/norm_stats.json");  // what a run that failed before its first checkpoint leaves
  RunIdentity other_cache = kId, other_cfg = kId;
  other_cache.cache_id = "seal:fedcba9876543210";
  other_cfg.config_hash = "cfg-hash-2";
  EXPECT_NE(error_of([&] { run_dir_claim(dir("r"), other_cache, false); }).find("belongs to a run on another cache"),
            std::string::npos);
  EXPECT_NE(error_of([&] { run_dir_claim(dir("r"), other_cfg, false); }).find("belongs to a run with another resolved config"),
            std::string::npos);
  EXPECT_NO_THROW(run_dir_claim(dir("r"), kId, false));  // the same run may start again
  EXPECT_NE(error_of([&] { run_dir_claim(dir("r"), other_cache, true); })
                .find("is not the cache this run was trained on, c.h5 (identity seal:0123456789abcdef) recorded in"),
            std::string::npos);
}

TEST_F(RunDirTest, TheLockExcludesASecondHolderAndEndsWithTheFirst) {
  auto held = run_dir_claim(dir("r"), kId, false);
  EXPECT_NE(error_of([&] { run_dir_claim(dir("r"), kId, true); }).find("in use by another training (starting up;"),
            std::string::npos);
  held->record_holder();  // the run has started
  const std::string e = error_of([&] { run_dir_claim(dir("r"), kId, true); });
  EXPECT_NE(e.find("in use by another training (pid " + std::to_string(::getpid()) + " on "), std::string::npos) << e;
  EXPECT_NE(error_of([&] { RunDirLock l(dir("r")); }).find("in use by another training"), std::string::npos);
  held.reset();
  EXPECT_NO_THROW(RunDirLock l(dir("r")));  // the file is left behind; it is no lock by itself
}

TEST_F(RunDirTest, CacheIdentityIsTheSealOrTheContent) {
  const std::string sealed = dir("s.h5");
  { h5::Loc f = h5::file_create(sealed); }
  h5::file_seal(sealed);
  const auto d = h5::file_seal_digest(sealed);
  ASSERT_TRUE(d.has_value());
  EXPECT_EQ(run_cache_identity(sealed), fmt::format("seal:{:016x}", *d));
  touch(root / "u.h5", std::string(100000, 'a'));
  const std::string a = run_cache_identity(dir("u.h5"));
  EXPECT_EQ(a.rfind("head-tail:", 0), 0u) << a;
  touch(root / "u.h5", std::string(99999, 'a') + "b");  // the last byte differs
  EXPECT_NE(run_cache_identity(dir("u.h5")), a);
}

}  // namespace
