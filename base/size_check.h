// size_check.h — sizes computed from user input (config keys, checkpoint dims, options): products that cannot
// wrap, and allocations checked against a stated memory budget before they are made.
// defines: size_mul, size_add, memory_budget_bytes, memory_check
//
// A size product of user values is formed only through size_mul / size_add: beyond 2^62 it is a one-line error
// naming what was being sized, never a wrapped int64 (predictor.embed_dim = 2^62 wrapped the parameter count and
// `jwm train` segfaulted). An allocation whose size follows from user input is preceded by memory_check, so a
// size that cannot be allocated is "<what>: needs N bytes, more than the memory budget M bytes" naming the key,
// not a bare std::bad_alloc after minutes of setup.
#pragma once
#include <cstdint>
#include <string>

namespace jwm {

constexpr int64_t kSizeLimit = int64_t(1) << 62;

// a · b for 0 ≤ a, b, or throws "<what>: a x b exceeds 2^62".
int64_t size_mul(int64_t a, int64_t b, const std::string& what);
// a + b for 0 ≤ a, b, or throws "<what>: a + b exceeds 2^62".
int64_t size_add(int64_t a, int64_t b, const std::string& what);

// The budget every memory_check compares against: this machine's physical memory (sysconf), or
// JWM_MEMORY_BUDGET_MB if set (a positive number; anything else is an error naming it).
double memory_budget_bytes();
// Throws "<what>: needs <bytes> bytes (<GiB>), more than the memory budget of <budget> bytes (<source>)" when
// bytes exceeds the budget. bytes is a double so that callers can pass an estimate formed before any int64 product.
void memory_check(double bytes, const std::string& what);

}  // namespace jwm
