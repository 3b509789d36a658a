// test_file_atomic.cpp — write to .partial, fsync, rename: the result is whole or the old file stays; every write
// is checked (a file-size limit makes write(2) fail with EFBIG exactly as a full disk fails with ENOSPC); appends
// are checked the same way and never wait on a FIFO.
#include <gtest/gtest.h>
#include <signal.h>
#include <sys/resource.h>
#include <sys/stat.h>
#include <sys/wait.h>
#include <unistd.h>

#include <filesystem>
#include <fstream>
#include <sstream>

#include "base/check.h"
#include "base/file_atomic.h"
#include "tests/test_util.h"

namespace jwm {
namespace {
namespace fs = std::filesystem;

struct TmpDir {
  fs::path p;
  TmpDir() {
    char t[] = "/tmp/jwm_test_fatomic.XXXXXX";
    p = mkdtemp(t);
  }
  ~TmpDir() { fs::remove_all(p); }
};

std::string slurp(const fs::path& p) {
  std::ifstream f(p, std::ios::binary);
  std::stringstream ss;
  ss << f.rdbuf();
  return ss.str();
}

// Runs body in a child whose files may not grow past `limit` bytes (SIGXFSZ ignored: the write returns EFBIG).
// The child exits 0 if body threw a jwm::Error containing `want`, 1 if it threw another one, 2 if none.
int with_file_size_limit(rlim_t limit, const std::string& want, const std::function<void()>& body) {
  const int status = test::run_in_child([&] {
    signal(SIGXFSZ, SIG_IGN);
    const rlimit r{limit, limit};
    if (setrlimit(RLIMIT_FSIZE, &r) != 0) return 3;
    const std::string e = test::error_of(body);
    return e.empty() ? 2 : e.find(want) != std::string::npos ? 0 : 1;
  });
  return WIFEXITED(status) ? WEXITSTATUS(status) : 100 + WTERMSIG(status);
}

TEST(FileAtomic, ReplacesWholeAndLeavesNoTemporary) {
  TmpDir d;
  const std::string p = (d.p / "train.jsonl").string();
  file_write_atomic(p, "first\n");
  file_write_atomic(p, "second\n");
  EXPECT_EQ(slurp(p), "second\n");
  EXPECT_FALSE(fs::exists(file_partial_path(p)));
  EXPECT_EQ(file_partial_path(p), p + ".partial");
}

TEST(FileAtomic, AFailedWriteIsAnErrorAndKeepsTheOldFile) {
  // the case of issue 21: a resumed run rewrote train.jsonl on a nearly full disk without checking the write,
  // and the records before the checkpoint were lost
  TmpDir d;
  const std::string p = (d.p / "train.jsonl").string();
  const std::string old(40000, 'a'), big(200000, 'b');
  file_write_atomic(p, old);
  EXPECT_EQ(with_file_size_limit(100000, p + ".partial: write failed", [&] { file_write_atomic(p, big); }), 0);
  EXPECT_EQ(slurp(p), old);
  EXPECT_FALSE(fs::exists(p + ".partial"));  // removed: a full disk gets its space back
  // the temporary cannot be created (a directory stands at its name): an error, the file untouched
  fs::create_directory(p + ".partial");
  EXPECT_NE(test::error_of([&] { file_write_atomic(p, "x"); }).find("cannot create"), std::string::npos);
  EXPECT_EQ(slurp(p), old);
}

TEST(FileAtomic, PublishRenamesFilesAndDirectories) {
  TmpDir d;
  std::ofstream(d.p / "a.partial") << "A";
  file_publish((d.p / "a.partial").string(), (d.p / "a").string());
  EXPECT_EQ(slurp(d.p / "a"), "A");
  fs::create_directory(d.p / "dir.partial");
  std::ofstream(d.p / "dir.partial" / "f") << "F";
  file_publish((d.p / "dir.partial").string(), (d.p / "dir").string(), true);
  EXPECT_EQ(slurp(d.p / "dir" / "f"), "F");
  EXPECT_FALSE(fs::exists(d.p / "dir.partial"));
  // a rename onto a non-empty directory fails: one line naming the target, the temporary file removed
  std::ofstream(d.p / "b.partial") << "B";
  const std::string e = test::error_of([&] { file_publish((d.p / "b.partial").string(), (d.p / "dir").string()); });
  EXPECT_NE(e.find((d.p / "dir").string() + ": cannot rename"), std::string::npos) << e;
  EXPECT_FALSE(fs::exists(d.p / "b.partial"));
}

TEST(FileAtomic, AppendIsCheckedAndNeverWaitsOnAFifo) {
  TmpDir d;
  const std::string p = (d.p / "epochs.csv").string();
  file_append(p, "header\n");
  file_append(p, "row 1\n");
  EXPECT_EQ(slurp(p), "header\nrow 1\n");
  EXPECT_EQ(with_file_size_limit(16, p + ": write failed", [&] { file_append(p, std::string(100, 'x')); }), 0);
  const std::string fifo = (d.p / "fifo").string();
  ASSERT_EQ(mkfifo(fifo.c_str(), 0600), 0);
  const int status = test::run_in_child([&] {
    alarm(10);  // a blocking open ends as SIGALRM: a failure, not a hung suite
    return test::error_of([&] { file_append(fifo, "x\n"); }).find(fifo) != std::string::npos ? 0 : 1;
  });
  ASSERT_TRUE(WIFEXITED(status)) << "file_append blocked on a FIFO";
  EXPECT_EQ(WEXITSTATUS(status), 0);
}

}  // namespace
}  // namespace jwm
