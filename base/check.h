// check.h — error checks that report file:line.
// defines: jwm::Error, JWM_CHECK, JWM_FAIL
//
// Every boundary (file I/O, config, shapes, MPI) validates with JWM_CHECK. It throws jwm::Error whose
// what() is one line "file:line: message", so gtest can EXPECT_THROW and `jwm` main() prints it and
// exits non-zero (see tools/jwm.cpp). Messages name the file/key/value and say what was expected.
#pragma once
#include <fmt/format.h>
#include <stdexcept>
#include <string>

namespace jwm {

struct Error : std::runtime_error {
  using std::runtime_error::runtime_error;
};

[[noreturn]] inline void fail_at(const char* file, int line, const std::string& msg) {
  const char* base = file;
  for (const char* p = file; *p; ++p)
    if (*p == '/') base = p + 1;
  throw Error(fmt::format("{}:{}: {}", base, line, msg));
}

}  // namespace jwm

#define JWM_FAIL(...) ::jwm::fail_at(__FILE__, __LINE__, ::fmt::format(__VA_ARGS__))
#define JWM_CHECK(cond, ...)                 \
  do {                                       \
    if (!(cond)) [[unlikely]] JWM_FAIL(__VA_ARGS__); \
  } while (0)
