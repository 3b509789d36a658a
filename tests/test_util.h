// test_util.h — helpers shared by the test executables (tests only).
// defines: jwm::test::error_of, JWM_TEST_MPI_ENVIRONMENT
#pragma once
#include <gtest/gtest.h>

#include <functional>
#include <memory>
#include <string>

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
