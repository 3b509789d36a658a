// test_run_dir.cpp — the run directory's claim and lock (trainer/run_dir.h, Note [Run directory ownership]) on
// planted directories, without training: each rule refuses with its one line and leaves the directory as it was;
// the lock excludes a second holder (another open file description, as another process would have) and is gone
// with its holder; the cache identity is the seal's digest, or the head-tail digest of an unsealed file; the pure
// parsers of run.json and run.lock refuse bad JSON, missing keys, wrong types, bad pids and huge inputs with one
// line naming the file and the key (fuzzed: tests/fuzz/fuzz_run_dir.cpp).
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

// A valid run.json, as run_dir_claim writes it, with `edit` replacing the text `from` (must occur).
std::string run_json(const std::string& from = "", const std::string& to = "") {
  std::string s = R"({"format": "jwm-run", "format_version": 1, "config_hash": "abc",
    "cache": {"path": "c.h5", "identity": "seal:0123456789abcdef"},
    "created": {"host": "node1", "pid": 4242, "utc": "2026-12-21T22:00:00Z"}})";
  if (!from.empty()) {
    const auto at = s.find(from);
    if (at == std::string::npos) ADD_FAILURE() << "run_json: no '" << from << "' to replace";
    else s.replace(at, from.size(), to);
  }
  return s;
}

TEST(RunDirParse, JsonGivesTheTypedRecord) {
  const RunRecord r = run_dir_parse_json(run_json(), "d/run.json");
  EXPECT_EQ(r.config_hash, "abc");
  EXPECT_EQ(r.cache_path, "c.h5");
  EXPECT_EQ(r.cache_id, "seal:0123456789abcdef");
  EXPECT_EQ(r.created_pid, 4242);
  EXPECT_EQ(r.created_host, "node1");
  EXPECT_EQ(r.created_utc, "2026-12-21T22:00:00Z");
  // cache.path, format_version and created are optional
  const RunRecord m = run_dir_parse_json(R"({"format":"jwm-run","config_hash":"h","cache":{"identity":"x"}})", "r");
  EXPECT_EQ(m.cache_path, "?");
  EXPECT_EQ(m.created_pid, 0);
}

// every refusal is one line that names the file and what is wrong
void expect_refused(const std::string& bytes, const std::string& what, bool lock = false) {
  const std::string e = error_of([&] {
    if (lock) run_dir_parse_lock(bytes, "d/run.lock");
    else run_dir_parse_json(bytes, "d/run.json");
  });
  EXPECT_NE(e.find(lock ? "d/run.lock: " : "d/run.json: "), std::string::npos) << e;
  EXPECT_NE(e.find(what), std::string::npos) << "expected '" << what << "' in: " << e;
  EXPECT_EQ(e.find('\n'), std::string::npos) << e;
}

TEST(RunDirParse, JsonRefusesBadJsonMissingKeysWrongTypes) {
  expect_refused("", "malformed");
  expect_refused(run_json().substr(0, 40), "malformed");  // truncated
  expect_refused("{\"format\": \"jwm-run\",\n\"x\": ]", "malformed");
  expect_refused("[1, 2]", "is a JSON array: expected an object");
  expect_refused("\"jwm-run\"", "is a JSON string: expected an object");
  expect_refused(run_json("\"format\": \"jwm-run\", ", ""), "no \"format\"");
  expect_refused(run_json("\"jwm-run\"", "\"jwm-other\""), "format is not 'jwm-run'");
  expect_refused(run_json("\"jwm-run\"", "7"), "\"format\" is number: expected a string");
  expect_refused(run_json("\"format_version\": 1", "\"format_version\": 2"), "format_version 2: expected 1");
  expect_refused(run_json("\"format_version\": 1", "\"format_version\": \"1\""), "format_version \"1\": expected 1");
  expect_refused(run_json("\"config_hash\": \"abc\",", ""), "no \"config_hash\"");
  expect_refused(run_json("\"abc\"", "null"), "\"config_hash\" is null: expected a string");
  expect_refused(run_json("\"identity\": \"seal:0123456789abcdef\"", "\"id\": \"x\""), "cache: no \"identity\"");
  expect_refused(run_json("\"seal:0123456789abcdef\"", "[]"), "cache: \"identity\" is array: expected a string");
  expect_refused(run_json("\"c.h5\"", "5"), "cache: \"path\" is number: expected a string");
  expect_refused(run_json("{\"path\": \"c.h5\", \"identity\": \"seal:0123456789abcdef\"}", "\"c.h5\""),
                 "\"cache\" is string: expected an object");
  expect_refused(run_json("\"node1\"", "false"), "created: \"host\" is boolean: expected a string");
}

TEST(RunDirParse, JsonRefusesANonIntegerOrOutOfRangePid) {
  for (const char* pid : {"-1", "0", "2147483648", "18446744073709551615", "1.5", "4242.0", "1e3", "\"4242\"", "null"})
  {
    SCOPED_TRACE(pid);
    expect_refused(run_json("4242", pid), "created: \"pid\" is ");
  }
  // NaN and Infinity are not JSON; a number beyond a double is not read as an infinity
  for (const char* pid : {"NaN", "Infinity", "-Infinity", "1e999", "-1e999"})
    expect_refused(run_json("4242", pid), "malformed");
  EXPECT_EQ(run_dir_parse_json(run_json("4242", "2147483647"), "r").created_pid, 2147483647);
}

TEST(RunDirParse, JsonRefusesAHugeInput) {
  const std::string huge = run_json("\"abc\"", "\"" + std::string(kRunJsonMaxBytes, 'h') + "\"");
  expect_refused(huge, std::to_string(huge.size()) + " bytes: expected a run.json of at most");
  // deep nesting within the bound is a clean refusal (or a record), never a stack overflow
  const std::string deep = std::string(100000, '[') + std::string(100000, ']');
  expect_refused(deep, "is a JSON array");
}

TEST(RunDirParse, LockGivesTheHolder) {
  const RunLockHolder h = run_dir_parse_lock("pid 4242 on node1.cluster since 2026-12-21T22:00:00Z\n", "l");
  EXPECT_EQ(h.pid, 4242);
  EXPECT_EQ(h.host, "node1.cluster");
  EXPECT_EQ(h.since, "2026-12-21T22:00:00Z");
  EXPECT_EQ(run_lock_holder_describe(h), "pid 4242 on node1.cluster since 2026-12-21T22:00:00Z");
  EXPECT_EQ(run_dir_parse_lock("pid 1 on ? since 2026-12-21T22:00:00Z", "l").host, "?");  // no newline, unknown host
}

TEST(RunDirParse, LockRefusesWhatRecordHolderNeverWrites) {
  const std::string ok_tail = " on node1 since 2026-12-21T22:00:00Z\n";
  for (const char* pid : {"-5", "0", "007", "nan", "inf", "1e3", "2147483648", "99999999999999999999", "4 2", ""})
    expect_refused(std::string("pid ") + pid + ok_tail, "", true);
  expect_refused("pid -5" + ok_tail, "pid '-5': expected a decimal integer in 1 .. 2^31 - 1", true);
  expect_refused("pid 2147483648" + ok_tail, "pid 2147483648: expected a decimal integer", true);
  expect_refused("", "expected one line 'pid P on HOST since", true);
  expect_refused("pid 4242 on node1", "expected one line", true);  // truncated
  expect_refused("pid 4242 on node1 since 2026-12-21T22:00", "since '2026-12-21T22:00': expected a UTC time", true);
  expect_refused("pid 4242 on node1 since 2026-12-21T22:00:00Z\n\n", "since '2026-12-21T22:00:00Z\\n': expected a UTC", true);
  expect_refused("pid 4242 on node1 since 2026-12-21T22:00:00Z extra", "expected one line", true);
  expect_refused("pid 4242 on  since 2026-12-21T22:00:00Z", "host '': expected a host name", true);
  expect_refused(std::string("pid 4242 on no\x01" "de since 2026-12-21T22:00:00Z"), "host 'no\\x01de': expected a host name",
                 true);
  expect_refused("pid 4242 on " + std::string(kRunLockMaxBytes, 'h') + " since 2026-12-21T22:00:00Z",
                 "bytes: expected one line", true);
}

TEST_F(RunDirTest, ARunJsonTheParserRefusesIsRefusedByTheClaim) {
  { const auto l = run_dir_claim(dir("r"), kId, false); }
  touch(root / "r/run.json", run_json("\"format\": \"jwm-run\", ", ""));
  EXPECT_NE(error_of([&] { run_dir_claim(dir("r"), kId, true); }).find("run.json: no \"format\""), std::string::npos);
  touch(root / "r/run.json", run_json("\"c.h5\"", "5"));  // before: a bare nlohmann type_error escaped
  EXPECT_NE(error_of([&] { run_dir_claim(dir("r"), kId, true); }).find("cache: \"path\" is number"), std::string::npos);
  touch(root / "r/run.json", std::string(kRunJsonMaxBytes + 1, ' '));
  EXPECT_NE(error_of([&] { run_dir_claim(dir("r"), kId, true); }).find("bytes: expected a run.json of at most"),
            std::string::npos);
}

TEST_F(RunDirTest, AnUnreadableHolderLineStillNamesTheLock) {
  const auto held = run_dir_claim(dir("r"), kId, false);
  touch(root / "r/run.lock", "pid -1 on x since then\n");  // the same file: the flock stays held
  const std::string e = error_of([&] { RunDirLock l(dir("r")); });
  EXPECT_NE(e.find("in use by another training (holder not recorded: "), std::string::npos) << e;
  EXPECT_NE(e.find("pid '-1': expected a decimal integer"), std::string::npos) << e;
}

}  // namespace
