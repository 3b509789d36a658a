// file_atomic.cpp — write to a temporary, fsync, rename, fsync the directory (see file_atomic.h).
// defines: file_partial_path, file_publish, file_write_atomic, file_append
#include "base/file_atomic.h"

#include <fcntl.h>
#include <sys/stat.h>
#include <unistd.h>

#include <cerrno>
#include <cstdio>
#include <cstring>
#include <filesystem>

#include "base/check.h"
#include "base/file_identity.h"

namespace jwm {

std::string file_partial_path(const std::string& path) { return path + ".partial"; }

namespace {
// Writes all of bytes to fd; false (errno set) on failure. A zero-byte write counts as ENOSPC.
bool write_all(int fd, std::string_view bytes) {
  const char* p = bytes.data();
  std::size_t left = bytes.size();
  while (left > 0) {
    const ssize_t n = ::write(fd, p, left);
    if (n < 0 && errno == EINTR) continue;
    if (n <= 0) {
      if (n == 0) errno = ENOSPC;
      return false;
    }
    p += n, left -= std::size_t(n);
  }
  return true;
}

// rename(tmp, path), then fsync the directory of path: the rename is durable once this returns.
void rename_durable(const std::string& tmp, const std::string& path, bool dir) {
  namespace fs = std::filesystem;
  if (std::rename(tmp.c_str(), path.c_str()) != 0) {
    const int err = errno;
    if (!dir) std::remove(tmp.c_str());
    JWM_FAIL("{}: cannot rename {} into place: {}", path, tmp, std::strerror(err));
  }
  const fs::path parent = fs::path(path).parent_path();
  file_fsync(parent.empty() ? std::string(".") : parent.string(), true);
}
}  // namespace

void file_publish(const std::string& tmp, const std::string& path, bool dir) {
  file_fsync(tmp, dir);
  rename_durable(tmp, path, dir);
}

void file_write_atomic(const std::string& path, std::string_view bytes) {
  const std::string tmp = file_partial_path(path);
  // O_NONBLOCK: a FIFO left at the temporary's name fails with ENXIO instead of blocking the open
  const int fd = ::open(tmp.c_str(), O_WRONLY | O_CREAT | O_TRUNC | O_CLOEXEC | O_NONBLOCK, 0644);
  JWM_CHECK(fd >= 0, "{}: cannot create: {}", tmp, std::strerror(errno));
  if (!write_all(fd, bytes)) {
    const int err = errno;
    ::close(fd);
    std::remove(tmp.c_str());
    JWM_FAIL("{}: write failed: {} (disk full?)", tmp, std::strerror(err));
  }
  const int sync_rc = ::fsync(fd), sync_err = errno;
  const int close_rc = ::close(fd), close_err = errno;
  if (sync_rc != 0 || close_rc != 0) {
    std::remove(tmp.c_str());
    JWM_FAIL("{}: write failed: {} (disk full?)", tmp, std::strerror(sync_rc != 0 ? sync_err : close_err));
  }
  rename_durable(tmp, path, false);
}

void file_append(const std::string& path, std::string_view bytes) {
  const int fd = ::open(path.c_str(), O_WRONLY | O_CREAT | O_APPEND | O_CLOEXEC | O_NONBLOCK, 0644);
  // ENXIO: a FIFO (or a device) without a reader, which a blocking open would have waited on
  JWM_CHECK(fd >= 0 || errno != ENXIO, "{}: cannot append: is a FIFO or a device: expected a regular file", path);
  JWM_CHECK(fd >= 0, "{}: cannot open for appending: {}", path, std::strerror(errno));
  struct stat st {};
  if (::fstat(fd, &st) != 0 || !S_ISREG(st.st_mode)) {
    ::close(fd);
    JWM_FAIL("{}: cannot append: expected a regular file", path);
  }
  const bool ok = write_all(fd, bytes);
  const int err = errno;
  const int close_rc = ::close(fd), close_err = errno;
  JWM_CHECK(ok, "{}: write failed: {} (disk full?)", path, std::strerror(err));
  JWM_CHECK(close_rc == 0, "{}: write failed: {} (disk full?)", path, std::strerror(close_err));
}

}  // namespace jwm
