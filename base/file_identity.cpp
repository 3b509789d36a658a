// file_identity.cpp — device + inode comparisons for input/output guards and the regular-file check.
// defines: file_id, file_check_regular, file_check_not_input, file_check_dir_not_input, file_fsync
#include "base/file_identity.h"

#include <fcntl.h>
#include <sys/stat.h>
#include <unistd.h>

#include <cerrno>
#include <cstring>

#include "base/check.h"

namespace jwm {

std::optional<FileId> file_id(const std::string& path) {
  struct stat st {};
  if (path.empty() || ::stat(path.c_str(), &st) != 0) return std::nullopt;
  return FileId{static_cast<uint64_t>(st.st_dev), static_cast<uint64_t>(st.st_ino)};
}

void file_check_regular(const std::string& what, const std::string& path) {
  struct stat st {};
  JWM_CHECK(!path.empty(), "{}: expected a file path, got an empty one", what);
  JWM_CHECK(::stat(path.c_str(), &st) == 0, "{} {}: cannot open: {}", what, path, std::strerror(errno));
  const char* kind = S_ISFIFO(st.st_mode) ? "a FIFO" : S_ISDIR(st.st_mode) ? "a directory" : S_ISCHR(st.st_mode) ? "a character device"
                     : S_ISBLK(st.st_mode) ? "a block device" : S_ISSOCK(st.st_mode) ? "a socket" : "not a regular file";
  JWM_CHECK(S_ISREG(st.st_mode), "{} {}: is {}: expected a regular file", what, path, kind);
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

void file_fsync(const std::string& path, bool dir) {
  const int fd = ::open(path.c_str(), dir ? (O_RDONLY | O_DIRECTORY) : O_RDONLY);
  JWM_CHECK(fd >= 0, "{}: cannot open for fsync: {}", path, std::strerror(errno));
  const int rc = ::fsync(fd);
  const int err = errno;
  ::close(fd);
  JWM_CHECK(rc == 0, "{}: fsync failed: {}", path, std::strerror(err));
}

}  // namespace jwm
