// rng.cpp — the non-inline RNG helpers (see rng.h).
#include "base/rng.h"

#include <utility>

#include "base/check.h"

namespace jwm {

uint64_t rng_uniform_below(uint64_t& state, uint64_t n) {
  JWM_CHECK(n >= 1, "rng_uniform_below: n must be >= 1, got {}", n);
  // Reject the top partial block so every residue is equally likely.
  const uint64_t limit = UINT64_MAX - (UINT64_MAX % n);
  for (;;) {
    const uint64_t r = rng_splitmix64(state);
    if (r < limit) return r % n;
  }
}

uint64_t rng_key(uint64_t a, uint64_t b, uint64_t c, uint64_t d) {
  uint64_t s = 0x6a09e667f3bcc909ull;
  uint64_t k = 0;
  for (uint64_t v : {a, b, c, d}) {
    s ^= v;
    k = rng_splitmix64(s);
    s = k;
  }
  return k;
}

void rng_permutation(std::vector<int64_t>& out, int64_t n, uint64_t key) {
  out.resize(static_cast<size_t>(n));
  for (int64_t i = 0; i < n; ++i) out[i] = i;
  uint64_t st = key;
  for (int64_t i = n - 1; i >= 1; --i) {
    const int64_t j = static_cast<int64_t>(rng_uniform_below(st, static_cast<uint64_t>(i + 1)));
    std::swap(out[i], out[j]);
  }
}

}  // namespace jwm
