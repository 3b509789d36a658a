// fuzz_model_config.cpp — libFuzzer harness: arbitrary bytes as a model config YAML (the 'predictor' section
// read by model-info and bench predictor), through the one loader config_load_yaml.
#include <cstdint>

#include "model/config.h"
#include "tests/fuzz/fuzz_util.h"

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) {
  const std::string& path = jwm::fuzz_write_input(data, size, ".yaml");
  jwm::fuzz_expect_clean_failure([&] {
    const jwm::PredictorConfig c = jwm::predictor_config_load(path);
    (void)jwm::predictor_config_from_json(jwm::predictor_config_to_json(c), "round trip");
    (void)jwm::predictor_config_describe(c);
  });
  return 0;
}
