// clock.h — the one wall clock of jwm's timings (step split, bench cases, attention timing).
// defines: now_s
#pragma once
#include <chrono>

namespace jwm {

// Seconds on the steady clock (monotonic; the epoch is arbitrary, so only differences mean something — and,
// on one node, comparisons across ranks: `jwm bench train` compares the ranks' backward end times).
inline double now_s() {
  return std::chrono::duration<double>(std::chrono::steady_clock::now().time_since_epoch()).count();
}

}  // namespace jwm
