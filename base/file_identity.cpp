// file_identity.cpp — device + inode comparisons for input/output guards and the regular-file check.
// defines: file_id, file_check_regular, file_open_read, file_read_all, file_check_not_input, file_check_dir_not_input,
//          file_check_dir_disjoint, file_fsync
#include "base/file_identity.h"

#include <fcntl.h>
#include <sys/stat.h>
#include <unistd.h>

#include <cerrno>
#include <cstring>
#include <filesystem>

#include "base/check.h"

namespace jwm {

namespace {
const char* file_kind(mode_t m) {
  return S_ISFIFO(m) ? "a FIFO" : S_ISDIR(m) ? "a directory" : S_ISCHR(m) ? "a character device" : S_ISBLK(m) ? "a block device"
         : S_ISSOCK(m) ? "a socket" : "not a regular file";
}
}  // namespace

std::optional<FileId> file_id(const std::string& path) {
  struct stat st {};
  if (path.empty() || ::stat(path.c_str(), &st) != 0) return std::nullopt;
  return FileId{static_cast<uint64_t>(st.st_dev), static_cast<uint64_t>(st.st_ino)};
}

void file_check_regular(const std::string& what, const std::string& path) {
  struct stat st {};
  JWM_CHECK(!path.empty(), "{}: expected a file path, got an empty one", what);
  JWM_CHECK(::stat(path.c_str(), &st) == 0, "{} {}: cannot open: {}", what, path, std::strerror(errno));
  JWM_CHECK(S_ISREG(st.st_mode), "{} {}: is {}: expected a regular file", what, path, file_kind(st.st_mode));
}

// Note [Checked open]:
// A reader that calls open() (or std::ifstream, fopen) on a FIFO blocks until some process opens it for writing:
// forever, with no message. A stat() before the open closes the common case but leaves a window in which the
// path can be replaced. So the one open every reader uses asks for O_NONBLOCK — open() of a FIFO for reading then
// returns at once — and checks the type with fstat() on the descriptor it got, which is the file it will read.
// Regular files ignore O_NONBLOCK; it is cleared anyway so that the descriptor behaves as an ordinary one.
int file_open_read(const std::string& what, const std::string& path) {
  JWM_CHECK(!path.empty(), "{}: expected a file path, got an empty one", what);
  const int fd = ::open(path.c_str(), O_RDONLY | O_NONBLOCK | O_CLOEXEC);
  JWM_CHECK(fd >= 0, "{} {}: cannot open: {}", what, path, std::strerror(errno));
  struct stat st {};
  if (::fstat(fd, &st) != 0 || !S_ISREG(st.st_mode)) {
    const int err = errno;
    const bool stat_failed = st.st_mode == 0;
    ::close(fd);
    JWM_CHECK(!stat_failed, "{} {}: cannot stat: {}", what, path, std::strerror(err));
    JWM_FAIL("{} {}: is {}: expected a regular file", what, path, file_kind(st.st_mode));
  }
  const int fl = ::fcntl(fd, F_GETFL);
  if (fl < 0 || ::fcntl(fd, F_SETFL, fl & ~O_NONBLOCK) != 0) {
    const int err = errno;
    ::close(fd);
    JWM_FAIL("{} {}: cannot clear O_NONBLOCK: {}", what, path, std::strerror(err));
  }
  return fd;
}

std::string file_read_all(const std::string& what, const std::string& path) {
  const int fd = file_open_read(what, path);
  std::string s;
  char buf[1 << 16];
  for (;;) {
    const ssize_t n = ::read(fd, buf, sizeof buf);
    if (n == 0) break;
    if (n < 0) {
      if (errno == EINTR) continue;
      const int err = errno;
      ::close(fd);
      JWM_FAIL("{} {}: read failed: {}", what, path, std::strerror(err));
    }
    s.append(buf, std::size_t(n));
  }
  ::close(fd);
  return s;
}

void file_check_not_input(const std::string& out_what, const std::string& out,
                          std::initializer_list<std::pair<const char*, std::string>> inputs,
                          std::initializer_list<const char*> temp_suffixes) {
  for (const auto& [in_what, in] : inputs) {
    if (in.empty()) continue;
    const auto in_id = file_id(in);
    if (!in_id) continue;  // a missing input is reported by its reader
    JWM_CHECK(file_id(out) != in_id, "{} {}: is the same file as {} {}: expected a different output path", out_what,
              out, in_what, in);
    for (const char* suf : temp_suffixes)
      JWM_CHECK(file_id(out + suf) != in_id,
                "{} {}: its temporary {}{} is the same file as {} {}: expected a different output path", out_what, out,
                out, suf, in_what, in);
  }
}

void file_check_dir_not_input(const std::string& out_what, const std::string& out_dir,
                              const std::vector<std::string>& names,
                              const std::vector<std::pair<std::string, std::string>>& inputs) {
  const auto dir_id = file_id(out_dir);
  for (const auto& [in_what, in] : inputs) {
    if (in.empty()) continue;
    const auto in_id = file_id(in);
    if (!in_id) continue;  // a missing input is reported by its reader
    JWM_CHECK(!dir_id || *dir_id != *in_id, "{} {}: is the same directory as {} {}: expected a different output directory",
              out_what, out_dir, in_what, in);
    if (!dir_id) continue;  // files in a directory that does not exist yet cannot alias anything
    for (const auto& n : names)
      for (const std::string& p : {out_dir + "/" + n, out_dir + "/" + n + ".partial"})
        JWM_CHECK(file_id(p) != in_id, "{} {}: would write {}, which is the same file as {} {}: expected a different output directory",
                  out_what, out_dir, p, in_what, in);
  }
}

void file_check_dir_disjoint(const std::string& out_what, const std::string& out_dir, const std::string& in_what,
                             const std::string& in_dir) {
  namespace fs = std::filesystem;
  if (in_dir.empty() || out_dir.empty()) return;
  const auto in_id = file_id(in_dir);
  if (!in_id) return;  // a missing input is reported by its reader
  std::error_code ec;
  // The existing prefix resolved (links followed), the rest normalized lexically: the directory mkdir -p would make.
  const fs::path out = fs::weakly_canonical(fs::absolute(out_dir), ec);
  JWM_CHECK(!ec, "{} {}: cannot resolve: {}", out_what, out_dir, ec.message());
  for (fs::path p = out;; p = p.parent_path()) {
    if (file_id(p.string()) == in_id)
      JWM_FAIL("{} {}: {} {} {}: expected an output outside it", out_what, out_dir,
               p == out ? "is the same directory as" : "lies inside", in_what, in_dir);
    if (p == p.parent_path()) break;
  }
  const auto out_id = file_id(out.string());
  if (!out_id) return;  // a directory that does not exist yet cannot contain anything
  const fs::path in = fs::canonical(in_dir, ec);
  if (ec) return;
  for (fs::path p = in.parent_path();; p = p.parent_path()) {
    JWM_CHECK(file_id(p.string()) != out_id, "{} {}: contains {} {}: expected an output outside it",
              out_what, out_dir, in_what, in_dir);
    if (p == p.parent_path()) break;
  }
}

void file_fsync(const std::string& path, bool dir) {
  const int fd = ::open(path.c_str(), dir ? (O_RDONLY | O_DIRECTORY) : O_RDONLY);
  JWM_CHECK(fd >= 0, "{}: cannot open for fsync: {}", path, std::strerror(errno));
  const int rc = ::fsync(fd);
  const int err = errno;
  ::close(fd);
  JWM_CHECK(rc == 0, "{}: fsync failed: {}", path, std::strerror(err));
}

}  // namespace jwm
