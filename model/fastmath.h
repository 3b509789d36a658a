// fastmath.h — branch-free float exp for the elementwise loops (softmax, GELU, SiLU) so GCC vectorizes them:
// glibc's vector expf is only declared under -ffast-math, which we do not use (it would also change
// reductions). Double callers get std::exp: the finite-difference oracle stays exact.
// defines: exp_fast, exp_any
#pragma once
#include <cmath>
#include <cstdint>
#include <cstring>

namespace jwm {

// exp(x) = 2^n · e^r, n = round(x / ln 2), |r| ≤ ln2/2, e^r by a degree-6 Taylor/minimax polynomial
// (relative error < 2e-7 over the float range; inputs below −87 flush to 0, above 88 saturate).
inline float exp_fast(float x) {
  x = x < -87.3f ? -87.3f : (x > 88.7f ? 88.7f : x);
  // round to nearest by the 1.5·2^23 trick (vectorizes; nearbyint does not without -fno-trapping-math)
  const float n = (x * 1.44269504088896341f + 12582912.0f) - 12582912.0f;
  const float r = (x - n * 0.693145751953125f) - n * 1.428606765330187e-06f;  // Cody–Waite ln2 split
  float p = 1.3981999507e-3f;
  p = p * r + 8.3334519073e-3f;
  p = p * r + 4.1665795894e-2f;
  p = p * r + 1.6666665459e-1f;
  p = p * r + 5.0000001201e-1f;
  p = p * r * r + r + 1.0f;
  const int32_t bits = (int32_t(n) + 127) << 23;
  float scale;
  std::memcpy(&scale, &bits, 4);
  return p * scale;
}

inline float exp_any(float x) { return exp_fast(x); }
inline double exp_any(double x) { return std::exp(x); }

}  // namespace jwm
