// stop_signals.cpp — routing SIGTERM/SIGUSR1 to one waiting thread (Note [Stop signals]).
#include "base/stop_signals.h"

#include <pthread.h>
#include <signal.h>

#include <atomic>
#include <csignal>
#include <thread>

#include "base/check.h"

namespace jwm {

namespace {

constexpr int kStopSignals[] = {SIGTERM, SIGUSR1};

std::atomic<int> g_armed{0};        // arms minus disarms
std::atomic<int> g_received{0};     // the last stop signal recorded while armed
std::atomic<bool> g_routed{false};
std::atomic<bool> g_handler{false};  // the handler is installed (once; it stays)
static_assert(std::atomic<int>::is_always_lock_free, "the handler reads these: they must be lock-free");

// Async-signal-safe: atomics, signal() and raise() only.
void stop_signal_take(int sig) {
  if (g_armed.load() > 0) {
    g_received.store(sig);
    return;
  }
  std::signal(sig, SIG_DFL);  // disarmed: die of it, as if nobody had caught it
  std::raise(sig);
}

extern "C" void stop_signal_handler(int sig) { stop_signal_take(sig); }

bool stop_signal_ignored(int sig) {
  struct sigaction old {};
  sigaction(sig, nullptr, &old);
  return old.sa_handler == SIG_IGN;
}

void stop_signals_install_handler() {
  if (g_handler.exchange(true)) return;
  struct sigaction sa {};
  sa.sa_handler = stop_signal_handler;
  sa.sa_flags = SA_RESTART;  // an interrupted read (HDF5, the loader) resumes instead of failing with EINTR
  sigemptyset(&sa.sa_mask);
  for (int sig : kStopSignals)
    if (!stop_signal_ignored(sig)) sigaction(sig, &sa, nullptr);
}

}  // namespace

void stop_signals_route() {
  JWM_CHECK(!g_routed.exchange(true), "stop_signals_route: called twice");
  sigset_t set;
  sigemptyset(&set);
  for (int sig : kStopSignals)
    if (!stop_signal_ignored(sig)) sigaddset(&set, sig);
  stop_signals_install_handler();
  JWM_CHECK(pthread_sigmask(SIG_BLOCK, &set, nullptr) == 0, "stop_signals_route: pthread_sigmask failed");
  std::thread([set] {
    for (;;) {
      int sig = 0;
      if (sigwait(&set, &sig) != 0) continue;
      if (g_armed.load() > 0) {
        g_received.store(sig);
        continue;
      }
      std::signal(sig, SIG_DFL);
      sigset_t one;
      sigemptyset(&one);
      sigaddset(&one, sig);
      std::raise(sig);                                 // pending on this thread, where it is blocked …
      pthread_sigmask(SIG_UNBLOCK, &one, nullptr);     // … and delivered here: the default action ends the process
    }
  }).detach();
}

bool stop_signals_routed() { return g_routed.load(); }

void stop_signals_arm() {
  stop_signals_install_handler();
  g_received.store(0);
  g_armed.fetch_add(1);
}

void stop_signals_disarm() { g_armed.fetch_sub(1); }

int stop_signals_received() { return g_received.load(); }

}  // namespace jwm
