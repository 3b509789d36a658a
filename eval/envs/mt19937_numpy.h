// mt19937_numpy.h — numpy's legacy np.random.RandomState(seed), reproduced draw for draw, so the
// environments' init/goal samplers give the same episodes as the Python reference for the same seed.
// defines: NumpyRandomState
//
// Seeding: an integer seed in [0, 2^32) goes through MT19937 init_genrand (numpy `_legacy_seeding`).
// random_sample() = ((a >> 5) * 2^26 + (b >> 6)) / 2^53 from two consecutive 32-bit outputs a, b;
// uniform(lo, hi) = lo + (hi - lo) * random_sample(); standard_normal() is numpy's legacy polar
// Box–Muller with its cached second value (`legacy_gauss`).
// The .cpp is compiled without FMA contraction (-march=native would otherwise fuse lo + range*u and
// change the last bit relative to numpy).
#pragma once
#include <array>
#include <cstdint>

namespace jwm {

class NumpyRandomState {
 public:
  explicit NumpyRandomState(uint32_t seed) { seed_init(seed); }
  void seed_init(uint32_t seed);
  uint32_t next_u32();
  double random_sample();
  double uniform(double lo, double hi);
  double standard_normal();
  // vonmises(mu=0, kappa) by numpy's Best–Fisher rejection sampler (kappa ≥ 1e-5), result in [-π, π].
  double vonmises(double kappa);

 private:
  std::array<uint32_t, 624> mt_{};
  int pos_ = 624;
  bool has_gauss_ = false;
  double gauss_ = 0;
};

}  // namespace jwm
