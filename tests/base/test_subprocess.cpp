// test_subprocess.cpp — subprocess_capture and subprocess_run: output and exit status, and a child that SIGTERM/SIGUSR1 reach even
// though jwm's routing blocks them in every thread of the parent (Note [Stop signals]). The mask cases run the
// command under bash, which keeps an inherited mask (Debian's dash clears it, so under dash both would pass).
#include <gtest/gtest.h>
#include <pthread.h>
#include <signal.h>
#include <sys/wait.h>
#include <unistd.h>

#include <cstdio>
#include <cstdlib>
#include <string>

#include "base/stop_signals.h"
#include "base/subprocess.h"
#include "tests/test_util.h"

using namespace jwm;
using jwm::test::run_in_child;

namespace {

// The blocked-signal mask a child process reports ("SigBlk:" of its /proc/self/status), as a number.
unsigned long long mask_of(const std::string& status_line) {
  const auto p = status_line.find("SigBlk:");
  EXPECT_NE(p, std::string::npos) << status_line;
  return p == std::string::npos ? ~0ull : std::strtoull(status_line.c_str() + p + 7, nullptr, 16);
}

constexpr unsigned long long kStopBits = (1ull << (SIGTERM - 1)) | (1ull << (SIGUSR1 - 1));
const char* kMaskCmd = "grep SigBlk: /proc/self/status";

TEST(Subprocess, CapturesOutputAndExitStatus) {
  std::string out = "kept:";
  const int rc = subprocess_capture("printf 'a\\nb'; exit 3", out);
  ASSERT_TRUE(WIFEXITED(rc));
  EXPECT_EQ(WEXITSTATUS(rc), 3);
  EXPECT_EQ(out, "kept:a\nb");
  std::string none;
  const int missing = subprocess_capture("/nonexistent/jwm-no-such-command 2>/dev/null", none);
  ASSERT_TRUE(WIFEXITED(missing));
  EXPECT_EQ(WEXITSTATUS(missing), 127);
  EXPECT_EQ(none, "");
}

TEST(Subprocess, ChildOfARoutedProcessGetsTheStopSignals) {
  const int st = run_in_child([] {
    stop_signals_route();
    std::string out;
    if (subprocess_capture(kMaskCmd, out, "/bin/bash") != 0) return 1;
    if ((mask_of(out) & kStopBits) != 0) return 2;  // blocked in the child: scancel could not stop it
    sigset_t cur;                                    // and the caller's mask is unchanged
    pthread_sigmask(SIG_BLOCK, nullptr, &cur);
    if (!sigismember(&cur, SIGTERM) || !sigismember(&cur, SIGUSR1)) return 3;
    return 0;
  });
  ASSERT_TRUE(WIFEXITED(st));
  EXPECT_EQ(WEXITSTATUS(st), 0);
}

TEST(Subprocess, PlainForkExecOfARoutedProcessInheritsTheBlock) {
  // the control: what subprocess_capture exists to avoid (popen through a bash /bin/sh does the same)
  const int st = run_in_child([] {
    stop_signals_route();
    int fds[2];
    if (pipe(fds) != 0) return 1;
    const pid_t pid = fork();
    if (pid == 0) {
      dup2(fds[1], STDOUT_FILENO);
      execl("/bin/bash", "bash", "-c", kMaskCmd, static_cast<char*>(nullptr));
      _exit(127);
    }
    close(fds[1]);
    char buf[256] = {};
    const ssize_t n = read(fds[0], buf, sizeof buf - 1);
    waitpid(pid, nullptr, 0);
    if (n <= 0) return 3;
    return (mask_of(buf) & kStopBits) == kStopBits ? 0 : 2;
  });
  ASSERT_TRUE(WIFEXITED(st));
  EXPECT_EQ(WEXITSTATUS(st), 0);
}

TEST(Subprocess, AShellThatCannotStartIsMinusOne) {
  std::string out;
  EXPECT_EQ(subprocess_capture("true", out, "/nonexistent/jwm-no-such-shell"), -1);
}

}  // namespace

// subprocess_run: argv without a shell, stdout and stderr appended to the log, the exit status; a command that
// cannot start is −1 with the reason.
TEST(Subprocess, RunAppendsBothStreamsToTheLog) {
  const std::string log = ::testing::TempDir() + "jwm_subprocess_run.log";
  std::remove(log.c_str());
  { FILE* f = std::fopen(log.c_str(), "w"); std::fputs("kept\n", f); std::fclose(f); }
  const int st = subprocess_run({"/bin/sh", "-c", "echo out; echo err >&2; exit 4"}, log, [] { return false; });
  ASSERT_TRUE(WIFEXITED(st));
  EXPECT_EQ(WEXITSTATUS(st), 4);
  std::string text;
  ASSERT_EQ(subprocess_capture("cat " + log, text), 0);
  EXPECT_EQ(text, "kept\nout\nerr\n");
  std::string err;
  EXPECT_EQ(subprocess_run({"/nonexistent/jwm-no-such-command"}, log, [] { return false; }, &err), -1);
  EXPECT_NE(err.find("jwm-no-such-command"), std::string::npos) << err;
  std::remove(log.c_str());
}

// A routed parent (stop signals blocked) asks to stop: the child gets SIGTERM once and its status is returned —
// a child that handles it (as jwm train does: checkpoint, exit 0) exits 0; one that does not dies of it.
TEST(Subprocess, RunPassesAStopRequestAsSigterm) {
  const int st = run_in_child([] {
    stop_signals_route();
    const std::string log = ::testing::TempDir() + "jwm_subprocess_stop.log";
    int polls = 0;
    auto stop_after_3 = [&] { return ++polls >= 3; };
    const int handled = subprocess_run({"/bin/bash", "-c", "trap 'exit 0' TERM; sleep 30 & wait"}, log, stop_after_3);
    if (!WIFEXITED(handled) || WEXITSTATUS(handled) != 0) return 1;
    polls = 0;
    const int died = subprocess_run({"/bin/bash", "-c", "exec sleep 30"}, log, stop_after_3);
    if (!WIFSIGNALED(died) || WTERMSIG(died) != SIGTERM) return 2;
    std::remove(log.c_str());
    return 0;
  });
  ASSERT_TRUE(WIFEXITED(st));
  EXPECT_EQ(WEXITSTATUS(st), 0);
}
