// check.h — error checks that report file:line.
// defines: jwm::Error, error_one_line, JWM_CHECK, JWM_FAIL
//
// Every boundary (file I/O, config, shapes, MPI) validates with JWM_CHECK. It throws jwm::Error whose
// what() is one line "file:line: message", so gtest can EXPECT_THROW and `jwm` main() prints it and
// exits non-zero (see tools/jwm.cpp). Messages name the file/key/value and say what was expected.
#pragma once
#include <fmt/format.h>
#include <functional>
#include <stdexcept>
#include <string>

namespace jwm {

struct Error : std::runtime_error {
  using std::runtime_error::runtime_error;
};
// An error every rank of a group raises together (comm's error_agree). `jwm` prints it on every rank, then calls
// settle(): a barrier of the group (set by comm; bounded, in case a rank went on), so no rank exits — which makes
// mpirun kill the rest — before every rank has printed its line.
struct AgreedError : Error {
  using Error::Error;
  std::function<void()> settle;
};

// Control characters escaped (newline as \n, others as \xNN): messages quote values read from files and
// options, and an error must stay one line whatever bytes it quotes (found by tests/fuzz: a YAML parse error
// quoting a line break, a CSV cell with a CR, a section name with a NUL).
inline std::string error_one_line(const std::string& msg) {
  std::string out;
  out.reserve(msg.size());
  for (const char c : msg) {
    const auto u = static_cast<unsigned char>(c);
    if (u >= 0x20 && u != 0x7f) {
      out += c;
    } else if (c == '\n') {
      out += "\\n";
    } else if (c == '\r') {
      out += "\\r";
    } else if (c == '\t') {
      out += "\\t";
    } else {
      out += fmt::format("\\x{:02x}", u);
    }
  }
  return out;
}

[[noreturn]] inline void fail_at(const char* file, int line, const std::string& msg) {
  const char* base = file;
  for (const char* p = file; *p; ++p)
    if (*p == '/') base = p + 1;
  throw Error(fmt::format("{}:{}: {}", base, line, error_one_line(msg)));
}

}  // namespace jwm

#define JWM_FAIL(...) ::jwm::fail_at(__FILE__, __LINE__, ::fmt::format(__VA_ARGS__))
#define JWM_CHECK(cond, ...)                 \
  do {                                       \
    if (!(cond)) [[unlikely]] JWM_FAIL(__VA_ARGS__); \
  } while (0)
