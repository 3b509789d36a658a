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
sigset_t g_handled;                  // the stop signals not ignored at that point: the ones handled and routed
static_assert(std::atomic<int>::is_always_lock_free, "the handler reads these: they must be lock-free");

// Armed: records sig (true). Disarmed: restores the default action and raises sig (false), so the process dies
// of it as if nobody had caught it — at once from the handler, once unblocked on the routing thread.
// Async-signal-safe: atomics, signal() and raise() only.
bool stop_signal_take(int sig) {
  if (g_armed.load() > 0) {
    g_received.store(sig);
    return true;
  }
  std::signal(sig, SIG_DFL);
  std::raise(sig);
  return false;
}

extern "C" void stop_signal_handler(int sig) { stop_signal_take(sig); }

void stop_signals_install_handler() {
  if (g_handler.exchange(true)) return;
  struct sigaction sa {};
  sa.sa_handler = stop_signal_handler;
  sa.sa_flags = SA_RESTART;  // an interrupted read (HDF5, the loader) resumes instead of failing with EINTR
  sigemptyset(&sa.sa_mask);
  sigemptyset(&g_handled);
  for (int sig : kStopSignals) {
    struct sigaction old {};
    sigaction(sig, nullptr, &old);
    if (old.sa_handler == SIG_IGN) continue;  // ignored at startup stays ignored
    sigaction(sig, &sa, nullptr);
    sigaddset(&g_handled, sig);
  }
}

}  // namespace

void stop_signals_route() {
  JWM_CHECK(!g_routed.exchange(true), "stop_signals_route: called twice");
  stop_signals_install_handler();
  const sigset_t set = g_handled;
  JWM_CHECK(pthread_sigmask(SIG_BLOCK, &set, nullptr) == 0, "stop_signals_route: pthread_sigmask failed");
  std::thread([set] {
    for (;;) {
      int sig = 0;
      if (sigwait(&set, &sig) != 0 || stop_signal_take(sig)) continue;
      sigset_t one;  // disarmed: the raised signal is pending here, where it is blocked; unblocked, it ends the process
      sigemptyset(&one);
      sigaddset(&one, sig);
      pthread_sigmask(SIG_UNBLOCK, &one, nullptr);
    }
  }).detach();
}

void stop_signals_arm() {
  stop_signals_install_handler();
  g_received.store(0);
  g_armed.fetch_add(1);
}

void stop_signals_disarm() { g_armed.fetch_sub(1); }

int stop_signals_received() { return g_received.load(); }

}  // namespace jwm
