// fuzz_run_config.cpp — libFuzzer harness: arbitrary bytes as a `jwm train` run config YAML (sections
// predictor, data, optimization, training), loaded as jwm train loads it, then its JSON round trip (what
// --resume reads back from config.json).
#include <cstdint>

#include "tests/fuzz/fuzz_util.h"
#include "trainer/run_config.h"

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) {
  const std::string& path = jwm::fuzz_write_input(data, size, ".yaml");
  jwm::fuzz_expect_clean_failure([&] {
    const jwm::RunConfig c = jwm::run_config_load(path, {});
    (void)jwm::run_config_from_json(jwm::run_config_to_json(c), "round trip");
  });
  return 0;
}
