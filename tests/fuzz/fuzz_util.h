// fuzz_util.h — what every libFuzzer harness of tests/fuzz shares: the input written to a per-process temp
// file (the readers under test take paths), and the one accepted outcome besides success, jwm::Error.
// defines: fuzz_write_input, fuzz_expect_clean_failure
//
// A harness lets every other exception escape on purpose: std::bad_alloc, a YAML::Exception or a
// nlohmann::json error reaching the user is a finding (the error must be one line naming the file and
// what was expected), and libFuzzer reports it as a crash with the input that caused it.
#pragma once
#include <unistd.h>

#include <cstdint>
#include <cstdio>
#include <cstdlib>
#include <string>

#include "base/check.h"

namespace jwm {

// Writes data to $TMPDIR/jwm_fuzz_<pid><suffix> (overwritten on each call) and returns its path.
inline const std::string& fuzz_write_input(const uint8_t* data, size_t size, const char* suffix) {
  static const std::string path = [&] {
    const char* dir = std::getenv("TMPDIR");
    return std::string(dir && *dir ? dir : "/tmp") + "/jwm_fuzz_" + std::to_string(::getpid()) + suffix;
  }();
  std::FILE* f = std::fopen(path.c_str(), "wb");
  if (!f || std::fwrite(data, 1, size, f) != size || std::fclose(f) != 0) {
    std::perror(path.c_str());
    std::abort();  // the harness itself is broken (disk full?): not a finding
  }
  return path;
}

// Runs f; a jwm::Error is a clean refusal (its message must be one line), anything else propagates.
template <class F>
void fuzz_expect_clean_failure(F&& f) {
  try {
    f();
  } catch (const Error& e) {
    const std::string m = e.what();
    if (m.empty() || m.find('\n') != std::string::npos) {
      std::fprintf(stderr, "jwm::Error message is not one line: '%s'\n", m.c_str());
      std::abort();
    }
  }
}

}  // namespace jwm
