// test_file_identity.cpp — file identity through "./", "..", symlinks and hard links; temporaries that alias
// an input; regular-file checks that refuse FIFOs and directories without blocking.
#include <gtest/gtest.h>
#include <sys/stat.h>
#include <unistd.h>

#include <filesystem>
#include <fstream>

#include "base/check.h"
#include "base/file_identity.h"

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

}  // namespace
}  // namespace jwm
