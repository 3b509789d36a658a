// subprocess.cpp — posix_spawn of `shell -c cmd` with an empty signal mask, its stdout read through a pipe.
#include "base/subprocess.h"

#include <fcntl.h>
#include <signal.h>
#include <spawn.h>
#include <sys/wait.h>
#include <unistd.h>

#include <time.h>

#include <cerrno>
#include <cstring>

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

int subprocess_run(const std::vector<std::string>& argv, const std::string& log_path,
                   const std::function<bool()>& stop_requested, std::string* error) {
  const int log = ::open(log_path.c_str(), O_WRONLY | O_CREAT | O_APPEND | O_CLOEXEC, 0644);
  if (log < 0) {
    if (error) *error = log_path + ": " + std::strerror(errno);
    return -1;
  }
  posix_spawn_file_actions_t fa;
  posix_spawn_file_actions_init(&fa);
  posix_spawn_file_actions_addopen(&fa, STDIN_FILENO, "/dev/null", O_RDONLY, 0);
  posix_spawn_file_actions_adddup2(&fa, log, STDOUT_FILENO);
  posix_spawn_file_actions_adddup2(&fa, log, STDERR_FILENO);
  posix_spawnattr_t at;
  posix_spawnattr_init(&at);
  sigset_t none;
  sigemptyset(&none);
  posix_spawnattr_setsigmask(&at, &none);  // Note [Stop signals]: the child must die of, or handle, SIGTERM
  posix_spawnattr_setflags(&at, POSIX_SPAWN_SETSIGMASK);
  std::vector<char*> args;
  for (const auto& a : argv) args.push_back(const_cast<char*>(a.c_str()));
  args.push_back(nullptr);
  pid_t pid = -1;
  const int err = argv.empty() ? EINVAL : posix_spawnp(&pid, args[0], &fa, &at, args.data(), environ);
  posix_spawnattr_destroy(&at);
  posix_spawn_file_actions_destroy(&fa);
  ::close(log);
  if (err != 0) {
    if (error) *error = (argv.empty() ? std::string("(no command)") : argv[0]) + ": " + std::strerror(err);
    return -1;
  }
  bool stopped = false;
  for (;;) {
    int status = 0;
    const pid_t r = ::waitpid(pid, &status, WNOHANG);
    if (r == pid) return status;
    if (r < 0 && errno != EINTR) return -1;
    if (!stopped && stop_requested && stop_requested()) {
      ::kill(pid, SIGTERM);
      stopped = true;
    }
    const timespec ts{0, 100 * 1000 * 1000};
    ::nanosleep(&ts, nullptr);
  }
}

}  // namespace jwm
