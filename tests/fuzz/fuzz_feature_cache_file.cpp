// fuzz_feature_cache_file.cpp — libFuzzer harness: arbitrary bytes as a feature cache file (data/feature_cache.h,
// HDF5), through the seal check and the forked probe (CI replays its corpus and regressions once; the in-process
// harness fuzz_feature_cache.cpp does the fuzzing).
// Opens it with FeatureCacheReader and reads the first episodes' features (whole and scattered frames),
// actions, proprio and state — what training reads.
#include <algorithm>
#include <cstdint>
#include <vector>

#include "data/feature_cache.h"
#include "tests/fuzz/fuzz_util.h"

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) {
  const std::string& path = jwm::fuzz_write_input(data, size, ".h5");
  jwm::fuzz_expect_clean_failure([&] {
    jwm::FeatureCacheReader r(path);
    const auto& in = r.info();
    for (int64_t i = 0; i < std::min<int64_t>(r.n_episodes(), 4); ++i) {
      const int64_t T = r.episode_length(i);
      std::vector<float> feat(static_cast<std::size_t>(T * in.n_tokens * in.width));  // (T, N, E)
      r.read_episode_features(feat.data(), i);
      r.read_features(feat.data(), i, {T - 1, 0});
      (void)r.read_actions(i), (void)r.read_proprio(i), (void)r.read_state(i);
    }
  });
  return 0;
}
