// test_util.h — helpers shared by the test executables (tests only).
// defines: jwm::test::error_of, jwm::test::rnd, jwm::test::max_abs_diff, jwm::test::run_in_child,
//          JWM_TEST_MPI_ENVIRONMENT
#pragma once
#include <gtest/gtest.h>
#include <sys/wait.h>
#include <unistd.h>

#include <algorithm>
#include <cmath>
#include <cstdint>
#include <cstdio>
#include <cstdlib>
#include <functional>
#include <memory>
#include <random>
#include <string>
#include <vector>

#include "base/check.h"

namespace jwm::test {

// The message of the jwm::Error that f throws, or "" if it throws none.
inline std::string error_of(const std::function<void()>& f) {
  try {
    f();
  } catch (const Error& e) {
    return e.what();
  }
  return "";
}

// Runs body in a forked child (for what is once per process, or fatal) and returns its wait status. The child's
// exit code is what body returns: 98 if it threw.
inline int run_in_child(const std::function<int()>& body) {
  std::fflush(nullptr);
  const pid_t pid = fork();
  if (pid == 0) {
    int rc = 98;
    try {
      rc = body();
    } catch (...) {
    }
    std::_Exit(rc);
  }
  int status = 0;
  EXPECT_EQ(waitpid(pid, &status, 0), pid);
  return status;
}

// n floats ~ N(0, 1) from mt19937_64 seeded with s.
inline std::vector<float> rnd(std::size_t n, uint64_t s) {
  std::mt19937_64 g(s);
  std::normal_distribution<float> d(0, 1);
  std::vector<float> v(n);
  for (auto& x : v) x = d(g);
  return v;
}
inline double max_abs_diff(const float* a, const float* b, int64_t n) {
  double m = 0;
  for (int64_t i = 0; i < n; ++i) m = std::max(m, double(std::fabs(a[i] - b[i])));
  return m;
}

}  // namespace jwm::test

// For test files whose code needs MPI initialized (one process): registers a gtest environment that holds a
// jwm::MpiSession for the whole run. Include comm/comm.h before using it.
#define JWM_TEST_MPI_ENVIRONMENT()                                                                     \
  namespace {                                                                                          \
  class MpiEnv : public ::testing::Environment {                                                       \
   public:                                                                                             \
    void SetUp() override { session_ = std::make_unique<::jwm::MpiSession>(nullptr, nullptr); }       \
    void TearDown() override { session_.reset(); }                                                     \
                                                                                                       \
   private:                                                                                            \
    std::unique_ptr<::jwm::MpiSession> session_;                                                       \
  };                                                                                                   \
  const auto* const kMpiEnv = ::testing::AddGlobalTestEnvironment(new MpiEnv);                         \
  }
