// mt19937_numpy.cpp — MT19937 (Matsumoto & Nishimura 1998, init_genrand seeding) and numpy's legacy
// double / gauss transforms. See mt19937_numpy.h.
// Bit-exact agreement with numpy needs unfused multiply-adds (GCC contracts by default in C++).
#pragma GCC optimize("fp-contract=off")
#include "eval/envs/mt19937_numpy.h"

#include <cmath>
#include <numbers>

namespace jwm {

void NumpyRandomState::seed_init(uint32_t seed) {
  mt_[0] = seed;
  for (uint32_t i = 1; i < 624; ++i) mt_[i] = 1812433253u * (mt_[i - 1] ^ (mt_[i - 1] >> 30)) + i;
  pos_ = 624;
  has_gauss_ = false;
  gauss_ = 0;
}

uint32_t NumpyRandomState::next_u32() {
  constexpr uint32_t kUpper = 0x80000000u, kLower = 0x7fffffffu, kMatrix = 0x9908b0dfu;
  if (pos_ >= 624) {
    for (int i = 0; i < 624; ++i) {
      const uint32_t y = (mt_[i] & kUpper) | (mt_[(i + 1) % 624] & kLower);
      mt_[i] = mt_[(i + 397) % 624] ^ (y >> 1) ^ ((y & 1u) ? kMatrix : 0u);
    }
    pos_ = 0;
  }
  uint32_t y = mt_[pos_++];
  y ^= y >> 11;
  y ^= (y << 7) & 0x9d2c5680u;
  y ^= (y << 15) & 0xefc60000u;
  y ^= y >> 18;
  return y;
}

double NumpyRandomState::random_sample() {
  const uint32_t a = next_u32() >> 5, b = next_u32() >> 6;
  return (a * 67108864.0 + b) / 9007199254740992.0;
}

double NumpyRandomState::uniform(double lo, double hi) { return lo + (hi - lo) * random_sample(); }

double NumpyRandomState::standard_normal() {
  if (has_gauss_) {
    has_gauss_ = false;
    return gauss_;
  }
  double x1, x2, r2;
  do {
    x1 = 2.0 * random_sample() - 1.0;
    x2 = 2.0 * random_sample() - 1.0;
    r2 = x1 * x1 + x2 * x2;
  } while (r2 >= 1.0 || r2 == 0.0);
  const double f = std::sqrt(-2.0 * std::log(r2) / r2);
  gauss_ = f * x1;
  has_gauss_ = true;
  return f * x2;
}

double NumpyRandomState::vonmises(double kappa) {
  const double pi = std::numbers::pi;
  const double r = 1 + std::sqrt(1 + 4 * kappa * kappa);
  const double rho = (r - std::sqrt(2 * r)) / (2 * kappa);
  const double s = (1 + rho * rho) / (2 * rho);
  double W;
  while (true) {
    const double U = random_sample();
    const double Z = std::cos(pi * U);
    W = (1 + s * Z) / (s + Z);
    const double Y = kappa * (s - W);
    const double V = random_sample();
    if (Y * (2 - Y) - V >= 0 || std::log(Y / V) + 1 - Y >= 0) break;
  }
  const double U = random_sample();
  const double result = std::acos(W);
  return U < 0.5 ? -result : result;
}

}  // namespace jwm
