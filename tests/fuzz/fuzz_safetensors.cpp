// fuzz_safetensors.cpp — libFuzzer harness: arbitrary bytes as a safetensors file (model weights, checkpoints).
// Opens it with SafetensorsFile (which validates the header at open) and converts every tensor to float.
#include <cstdint>
#include <vector>

#include "model/safetensors.h"
#include "tests/fuzz/fuzz_util.h"

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) {
  const std::string& path = jwm::fuzz_write_input(data, size, ".safetensors");
  jwm::fuzz_expect_clean_failure([&] {
    jwm::SafetensorsFile f(path);
    for (const auto& t : f.tensors()) {
      int64_t n = 1;
      for (int64_t d : t.shape) n *= d;  // open() has checked n * dtype size == nbytes <= the file size
      std::vector<float> out(static_cast<std::size_t>(n));
      f.read_f32(t.name, out.data(), t.shape);
    }
    for (const auto& [k, v] : f.metadata()) (void)k, (void)v;
  });
  return 0;
}
