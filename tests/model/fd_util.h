// fd_util.h — central-difference gradient checks in double precision (tests only).
#pragma once
#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <functional>
#include <random>
#include <string>
#include <vector>

namespace jwm::test {

inline std::vector<double> randn(std::size_t n, double std, uint64_t seed) {
  std::mt19937_64 g(seed);
  std::normal_distribution<double> d(0.0, std);
  std::vector<double> v(n);
  for (auto& x : v) x = d(g);
  return v;
}

// Checks analytic[i] against (f(x+h) − f(x−h)) / 2h for up to max_checks indices of x (all if fewer).
// Tolerance |a − n| ≤ atol + rtol·max(|a|, |n|); h = 1e-5 gives truncation error ~1e-10 in double.
inline void fd_check(const std::string& what, double* x, std::size_t n, const double* analytic,
                     const std::function<double()>& f, std::size_t max_checks = 40, double atol = 1e-8,
                     double rtol = 1e-6, double h = 1e-5) {
  std::vector<std::size_t> idx(n);
  for (std::size_t i = 0; i < n; ++i) idx[i] = i;
  if (n > max_checks) {
    std::mt19937_64 g(n * 7919u);
    std::shuffle(idx.begin(), idx.end(), g);
    idx.resize(max_checks);
  }
  int bad = 0;
  double maxdiff = 0;
  for (std::size_t i : idx) {
    const double x0 = x[i];
    x[i] = x0 + h;
    const double fp = f();
    x[i] = x0 - h;
    const double fm = f();
    x[i] = x0;
    const double num = (fp - fm) / (2 * h);
    const double diff = std::fabs(num - analytic[i]);
    maxdiff = std::max(maxdiff, diff);
    if (diff > atol + rtol * std::max(std::fabs(num), std::fabs(analytic[i]))) {
      if (bad < 5)
        ADD_FAILURE() << what << "[" << i << "]: analytic " << analytic[i] << " vs numeric " << num << " (diff " << diff
                      << ")";
      ++bad;
    }
  }
  EXPECT_EQ(bad, 0) << what << ": " << bad << " of " << idx.size() << " entries off, maxdiff " << maxdiff;
}

inline double dot(const double* a, const double* b, std::size_t n) {
  double s = 0;
  for (std::size_t i = 0; i < n; ++i) s += a[i] * b[i];
  return s;
}

}  // namespace jwm::test
