// test_stop_signals.cpp — routed SIGTERM/SIGUSR1 (Note [Stop signals]): recorded while armed, fatal while
// disarmed, blocked in every thread started after routing, an ignored signal left ignored. Each case runs in a
// forked child (routing is once per process and blocks signals for good); the parent reads its exit status.
#include <gtest/gtest.h>
#include <pthread.h>
#include <signal.h>
#include <sys/wait.h>
#include <unistd.h>

#include <chrono>
#include <csignal>
#include <cstdlib>
#include <functional>
#include <thread>

#include "base/check.h"
#include "base/stop_signals.h"
#include "tests/test_util.h"

using namespace jwm;
using jwm::test::run_in_child;

namespace {

// Waits up to 2 s for a stop signal to be recorded.
int wait_received() {
  const auto t0 = std::chrono::steady_clock::now();
  while (stop_signals_received() == 0 && std::chrono::steady_clock::now() - t0 < std::chrono::seconds(2))
    std::this_thread::sleep_for(std::chrono::milliseconds(1));
  return stop_signals_received();
}

void expect_killed_by(int status, int sig) {
  ASSERT_TRUE(WIFSIGNALED(status)) << "child was not killed by a signal: exit status "
                                   << (WIFEXITED(status) ? WEXITSTATUS(status) : -1);
  EXPECT_EQ(WTERMSIG(status), sig);
}

TEST(StopSignals, RoutedAndArmedRecordsTheSignalAndGoesOn) {
  for (int sig : {SIGTERM, SIGUSR1}) {
    const int st = run_in_child([sig] {
      stop_signals_route();
      stop_signals_arm();
      if (stop_signals_received() != 0) return 1;
      kill(getpid(), sig);  // process-directed, like mpirun's and Slurm's
      return wait_received() == sig ? 0 : 2;
    });
    ASSERT_TRUE(WIFEXITED(st)) << "signal " << sig;
    EXPECT_EQ(WEXITSTATUS(st), 0) << "signal " << sig;
  }
}

TEST(StopSignals, RoutedAndDisarmedDiesOfTheSignal) {
  for (int sig : {SIGTERM, SIGUSR1}) {
    const int st = run_in_child([sig] {
      stop_signals_route();
      kill(getpid(), sig);
      std::this_thread::sleep_for(std::chrono::seconds(3));
      return 0;  // survived: wrong
    });
    expect_killed_by(st, sig);
  }
  // armed once, then disarmed: fatal again, and the armed phase's signal was recorded
  const int st = run_in_child([] {
    stop_signals_route();
    stop_signals_arm();
    kill(getpid(), SIGUSR1);
    if (wait_received() != SIGUSR1) return 3;
    stop_signals_disarm();
    kill(getpid(), SIGTERM);
    std::this_thread::sleep_for(std::chrono::seconds(3));
    return 0;
  });
  expect_killed_by(st, SIGTERM);
}

TEST(StopSignals, ArmsNestAndArmClearsTheLastSignal) {
  const int st = run_in_child([] {
    stop_signals_route();
    stop_signals_arm();
    stop_signals_arm();
    stop_signals_disarm();  // one arm left
    kill(getpid(), SIGUSR1);
    if (wait_received() != SIGUSR1) return 1;
    stop_signals_arm();
    if (stop_signals_received() != 0) return 2;
    return 0;
  });
  ASSERT_TRUE(WIFEXITED(st));
  EXPECT_EQ(WEXITSTATUS(st), 0);
}

TEST(StopSignals, ThreadsStartedAfterRoutingBlockThem) {
  const int st = run_in_child([] {
    stop_signals_route();
    int blocked = 0;
    std::thread([&] {
      sigset_t cur;
      pthread_sigmask(SIG_BLOCK, nullptr, &cur);
      blocked = sigismember(&cur, SIGTERM) + sigismember(&cur, SIGUSR1);
    }).join();
    return blocked == 2 ? 0 : 1;
  });
  ASSERT_TRUE(WIFEXITED(st));
  EXPECT_EQ(WEXITSTATUS(st), 0);
}

TEST(StopSignals, IgnoredAtStartupStaysIgnored) {
  const int st = run_in_child([] {
    std::signal(SIGUSR1, SIG_IGN);
    stop_signals_route();
    stop_signals_arm();
    kill(getpid(), SIGUSR1);
    std::this_thread::sleep_for(std::chrono::milliseconds(200));
    return stop_signals_received() == 0 ? 0 : 1;
  });
  ASSERT_TRUE(WIFEXITED(st)) << "an ignored SIGUSR1 killed the process";
  EXPECT_EQ(WEXITSTATUS(st), 0);
}

TEST(StopSignals, UnroutedHandlerStillRecordsAndKills) {
  // a program that never routes (a library user): arm installs the handler
  const int st = run_in_child([] {
    stop_signals_arm();
    raise(SIGUSR1);
    if (stop_signals_received() != SIGUSR1) return 1;
    stop_signals_disarm();
    raise(SIGTERM);
    return 0;
  });
  expect_killed_by(st, SIGTERM);
}

TEST(StopSignals, RoutingTwiceIsAnError) {
  const int st = run_in_child([] {
    stop_signals_route();
    try {
      stop_signals_route();
    } catch (const Error& e) {
      return std::string(e.what()).find("called twice") != std::string::npos ? 0 : 2;
    }
    return 1;
  });
  ASSERT_TRUE(WIFEXITED(st));
  EXPECT_EQ(WEXITSTATUS(st), 0);
}

}  // namespace
