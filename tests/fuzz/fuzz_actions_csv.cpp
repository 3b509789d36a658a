// fuzz_actions_csv.cpp — libFuzzer harness: arbitrary bytes as `jwm env-replay --actions` CSV (eval/actions_csv.h),
// read for 2-d (Wall, PointMaze, Push-T) and 4-d actions; the same bytes as a --init-state list.
#include <cstdint>
#include <string>

#include "eval/actions_csv.h"
#include "tests/fuzz/fuzz_util.h"

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) {
  const std::string& path = jwm::fuzz_write_input(data, size, ".csv");
  for (int width : {2, 4})
    jwm::fuzz_expect_clean_failure([&] {
      int64_t rows = 0;
      const auto a = jwm::replay_read_actions(path, width, rows);
      if (static_cast<int64_t>(a.size()) != rows * width) std::abort();  // the documented (T, width) layout
    });
  jwm::fuzz_expect_clean_failure(
      [&] { (void)jwm::replay_parse_list(std::string(reinterpret_cast<const char*>(data), size), "--init-state"); });
  return 0;
}
