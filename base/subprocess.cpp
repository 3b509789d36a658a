// subprocess.cpp — posix_spawn of `shell -c cmd` with an empty signal mask, its stdout read through a pipe.
#include "base/subprocess.h"

#include <fcntl.h>
#include <signal.h>
#include <spawn.h>
#include <sys/wait.h>
#include <unistd.h>

#include <cerrno>

extern char** environ;

namespace jwm {

int subprocess_capture(const std::string& cmd, std::string& out, const char* shell) {
  int fds[2];
  if (::pipe2(fds, O_CLOEXEC) != 0) return -1;  // CLOEXEC: no other child started meanwhile keeps the pipe open
  posix_spawn_file_actions_t fa;
  posix_spawn_file_actions_init(&fa);
  posix_spawn_file_actions_adddup2(&fa, fds[1], STDOUT_FILENO);  // the duplicate is not close-on-exec
  posix_spawnattr_t at;
  posix_spawnattr_init(&at);
  sigset_t none;
  sigemptyset(&none);
  posix_spawnattr_setsigmask(&at, &none);
  posix_spawnattr_setflags(&at, POSIX_SPAWN_SETSIGMASK);  // dispositions: exec resets caught ones, SIG_IGN stays
  const char* argv[] = {shell, "-c", cmd.c_str(), nullptr};
  pid_t pid = -1;
  const int err = posix_spawn(&pid, shell, &fa, &at, const_cast<char* const*>(argv), environ);
  posix_spawnattr_destroy(&at);
  posix_spawn_file_actions_destroy(&fa);
  ::close(fds[1]);
  if (err != 0) {
    ::close(fds[0]);
    return -1;
  }
  char buf[4096];
  for (;;) {
    const ssize_t n = ::read(fds[0], buf, sizeof buf);
    if (n > 0) out.append(buf, std::size_t(n));
    else if (n == 0 || errno != EINTR) break;
  }
  ::close(fds[0]);
  int status = 0;
  while (::waitpid(pid, &status, 0) < 0)
    if (errno != EINTR) return -1;
  return status;
}

}  // namespace jwm
