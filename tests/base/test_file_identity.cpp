// test_file_identity.cpp — file identity through "./", "..", symlinks and hard links; temporaries that alias
// an input; regular-file checks and the one checked open, which refuse FIFOs and directories without blocking;
// output directories that are, lie inside or contain an input directory.
#include <gtest/gtest.h>
#include <fcntl.h>
#include <sys/stat.h>
#include <sys/wait.h>
#include <unistd.h>

#include <filesystem>
#include <functional>
#include <fstream>

#include "base/check.h"
#include "base/file_identity.h"
#include "tests/test_util.h"

namespace jwm {
namespace {
namespace fs = std::filesystem;

struct TmpDir {
  fs::path p;
  TmpDir() {
    char t[] = "/tmp/jwm_test_fid.XXXXXX";
    p = mkdtemp(t);
    fs::create_directory(p / "sub");
    std::ofstream(p / "in.h5") << "data";
  }
  ~TmpDir() { fs::remove_all(p); }
};

TEST(FileIdentity, AliasesOfOneFileAreRefused) {
  TmpDir d;
  const std::string in = (d.p / "in.h5").string();
  fs::create_symlink(d.p / "in.h5", d.p / "link.h5");
  fs::create_hard_link(d.p / "in.h5", d.p / "hard.h5");
  const std::string aliases[] = {
      in,
      (d.p / "." / "in.h5").string(),
      (d.p / "sub" / ".." / "in.h5").string(),
      (d.p / "link.h5").string(),
      (d.p / "hard.h5").string(),
  };
  for (const auto& a : aliases) {
    EXPECT_EQ(file_id(a), file_id(in)) << a;
    EXPECT_THROW(file_check_not_input("--out", a, {{"--data", in}}), Error) << a;
  }
  // Relative "./in.h5" from inside the directory.
  const fs::path cwd = fs::current_path();
  fs::current_path(d.p);
  EXPECT_THROW(file_check_not_input("--out", "./in.h5", {{"--data", in}}), Error);
  EXPECT_THROW(file_check_not_input("--out", "sub/../in.h5", {{"--data", "in.h5"}}), Error);
  fs::current_path(cwd);
  try {
    file_check_not_input("--out", (d.p / "link.h5").string(), {{"--data", in}});
  } catch (const Error& e) {
    EXPECT_NE(std::string(e.what()).find("same file as --data"), std::string::npos) << e.what();
  }
}

TEST(FileIdentity, TemporaryNameAliasingAnInputIsRefused) {
  TmpDir d;
  // Writing "<out>.partial" would destroy the input before the rename.
  const std::string in = (d.p / "x.partial").string();
  std::ofstream(in) << "data";
  EXPECT_THROW(file_check_not_input("--out", (d.p / "x").string(), {{"--data", in}}), Error);
  EXPECT_NO_THROW(file_check_not_input("--out", (d.p / "x").string(), {{"--data", in}}, {}));
}

TEST(FileIdentity, DistinctOrMissingOutputsPass) {
  TmpDir d;
  std::ofstream(d.p / "other.h5") << "data";  // same content, different inode
  const std::string in = (d.p / "in.h5").string();
  EXPECT_NE(file_id((d.p / "other.h5").string()), file_id(in));
  EXPECT_NO_THROW(file_check_not_input("--out", (d.p / "other.h5").string(), {{"--data", in}}));
  EXPECT_NO_THROW(file_check_not_input("--out", (d.p / "new.h5").string(), {{"--data", in}}));
  EXPECT_NO_THROW(file_check_not_input("--out", in, {{"--weights", ""}}));  // no weights given
  EXPECT_FALSE(file_id((d.p / "missing").string()).has_value());
}

TEST(FileIdentity, InputsMustBeRegularFiles) {
  TmpDir d;
  const std::string fifo = (d.p / "fifo").string();
  ASSERT_EQ(mkfifo(fifo.c_str(), 0600), 0);
  try {
    file_check_regular("--data", fifo);  // must not block: no open()
    ADD_FAILURE() << "a FIFO was accepted";
  } catch (const Error& e) {
    EXPECT_NE(std::string(e.what()).find("FIFO"), std::string::npos) << e.what();
  }
  EXPECT_THROW(file_check_regular("--data", (d.p / "sub").string()), Error);
  EXPECT_THROW(file_check_regular("--data", (d.p / "missing").string()), Error);
  EXPECT_THROW(file_check_regular("--data", ""), Error);
  fs::create_symlink(d.p / "in.h5", d.p / "link.h5");
  EXPECT_NO_THROW(file_check_regular("--data", (d.p / "link.h5").string()));
}

TEST(FileIdentity, CheckedOpenRefusesAFifoWithoutBlocking) {
  TmpDir d;
  const std::string fifo = (d.p / "fifo").string();
  ASSERT_EQ(mkfifo(fifo.c_str(), 0600), 0);
  fs::create_symlink(d.p / "fifo", d.p / "fifo-link");
  // in a child with an alarm: an open() that blocks on the FIFO ends as SIGALRM, a failure rather than a hung suite
  const int status = test::run_in_child([&] {
    alarm(10);
    for (const std::string& p : {fifo, (d.p / "fifo-link").string()}) {
      for (const auto& f : {std::function<void()>([&] { ::close(file_open_read("checksums", p)); }),
                            std::function<void()>([&] { file_read_all("checksums", p); })}) {
        const std::string e = test::error_of(f);
        if (e.find("checksums " + p + ": is a FIFO: expected a regular file") == std::string::npos) return 1;
      }
    }
    return 0;
  });
  ASSERT_TRUE(WIFEXITED(status)) << "the checked open blocked on a FIFO (signal " << WTERMSIG(status) << ")";
  EXPECT_EQ(WEXITSTATUS(status), 0);
  EXPECT_NE(test::error_of([&] { file_read_all("config", (d.p / "sub").string()); }).find("is a directory"),
            std::string::npos);
  EXPECT_NE(test::error_of([&] { file_read_all("config", (d.p / "missing").string()); }).find("cannot open"),
            std::string::npos);
  EXPECT_EQ(file_read_all("config", (d.p / "in.h5").string()), "data");
  // the descriptor is in blocking mode again, as any reader expects
  const int fd = file_open_read("config", (d.p / "in.h5").string());
  EXPECT_EQ(fcntl(fd, F_GETFL) & O_NONBLOCK, 0);
  ::close(fd);
}

TEST(FileIdentity, OutputDirectoryMustLieOutsideTheInputDirectory) {
  TmpDir d;
  const std::string ck = (d.p / "run" / "checkpoints" / "epoch-0001").string();
  fs::create_directories(ck);
  fs::create_directories(d.p / "run" / "eval");
  fs::create_directory_symlink("epoch-0001", d.p / "run" / "checkpoints" / "latest");
  const std::string latest = (d.p / "run" / "checkpoints" / "latest").string();
  auto refused = [&](const std::string& out, const std::string& in, const std::string& want) {
    const std::string e = test::error_of([&] { file_check_dir_disjoint("--out", out, "--checkpoint", in); });
    EXPECT_NE(e.find(want), std::string::npos) << "--out " << out << " --checkpoint " << in << ": " << e;
  };
  for (const std::string& in : {ck, latest}) {
    refused(ck, in, "is the same directory as --checkpoint");
    refused(ck + "/sub/..", in, "is the same directory as");   // sub does not exist: mkdir -p would land in ck
    refused(ck + "/./", in, "is the same directory as");
    refused(latest + "/.", in, "is the same directory as");
    refused(ck + "/results", in, "lies inside --checkpoint");  // would be created inside the checkpoint
    refused(ck + "/a/b/../c", in, "lies inside --checkpoint");
    refused(latest + "/results", in, "lies inside --checkpoint");
    refused((d.p / "run" / "checkpoints").string(), in, "contains --checkpoint");  // sweep cells land in ck
    refused((d.p / "run").string(), in, "contains --checkpoint");
  }
  fs::create_directory_symlink(ck, d.p / "alias");
  refused((d.p / "alias" / "x").string(), ck, "lies inside --checkpoint");
  // siblings, new directories beside it and a missing or absent input pass
  EXPECT_NO_THROW(file_check_dir_disjoint("--out", (d.p / "run" / "eval").string(), "--checkpoint", latest));
  EXPECT_NO_THROW(file_check_dir_disjoint("--out", (d.p / "run" / "new" / "x").string(), "--checkpoint", ck));
  EXPECT_NO_THROW(file_check_dir_disjoint("--out", ck + "/../epoch-0002", "--checkpoint", ck));
  EXPECT_NO_THROW(file_check_dir_disjoint("--out", ck, "--checkpoint", ""));
  EXPECT_NO_THROW(file_check_dir_disjoint("--out", ck, "--checkpoint", (d.p / "missing").string()));
}

}  // namespace
}  // namespace jwm
