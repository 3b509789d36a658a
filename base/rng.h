// rng.h — the one deterministic, platform-independent RNG of jwm: SplitMix64 and what is built on it.
// defines: rng_splitmix64, rng_mix, rng_seed_mix, rng_uniform, rng_normal, rng_uniform_below, rng_key,
//          rng_permutation
//
// std:: distributions are implementation-defined, so every seeded draw in jwm (dataset episodes, env
// samplers, train/val split, epoch order, synthetic weights) goes through these functions and gives the
// same numbers on every platform and rank count.
#pragma once
#include <cmath>
#include <cstdint>
#include <numbers>
#include <vector>

namespace jwm {

// One SplitMix64 step (Steele, Lea & Flood 2014, the java.util.SplittableRandom finalizer): advances
// state by the golden-ratio increment and returns the mixed value.
inline uint64_t rng_splitmix64(uint64_t& state) {
  uint64_t z = (state += 0x9e3779b97f4a7c15ull);
  z = (z ^ (z >> 30)) * 0xbf58476d1ce4e5b9ull;
  z = (z ^ (z >> 27)) * 0x94d049bb133111ebull;
  return z ^ (z >> 31);
}

// The same as a stateless hash: rng_mix(x) is the first output of a generator seeded with x.
inline uint64_t rng_mix(uint64_t x) { return rng_splitmix64(x); }

// Seed of item i of a seeded collection (episode i of a dataset): rng_mix(rng_mix(seed) ^ i).
inline uint64_t rng_seed_mix(uint64_t seed, uint64_t i) { return rng_mix(rng_mix(seed) ^ i); }

// Uniform in [0, 1) with 53 random bits.
inline double rng_uniform(uint64_t& state) { return static_cast<double>(rng_splitmix64(state) >> 11) * 0x1.0p-53; }

// Standard normal by Box–Muller (1 − u keeps the log argument in (0, 1]).
inline double rng_normal(uint64_t& state) {
  const double u1 = 1.0 - rng_uniform(state), u2 = rng_uniform(state);
  return std::sqrt(-2.0 * std::log(u1)) * std::cos(2.0 * std::numbers::pi * u2);
}

// Uniform in [0, n) by rejection (no modulo bias). n ≥ 1.
uint64_t rng_uniform_below(uint64_t& state, uint64_t n);
// A well-mixed seed from a list of integers.
uint64_t rng_key(uint64_t a, uint64_t b, uint64_t c = 0, uint64_t d = 0);
// out = a uniformly random permutation of 0..n−1 (Fisher–Yates driven by a generator seeded with key).
void rng_permutation(std::vector<int64_t>& out, int64_t n, uint64_t key);

}  // namespace jwm
