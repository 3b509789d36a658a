// fuzz_feature_cache.cpp — libFuzzer harness: a feature cache (data/feature_cache.h) edited by the fuzz bytes — keys,
// attributes, shapes, element types and values of a valid sealed jwm cache changed with libhdf5
// (tests/fuzz/fuzz_hdf5_edit.h) — read in-process, no fork, the way training reads it: FeatureCacheReader, the
// first episodes' features (whole and scattered frames), actions, proprio and state. Arbitrary bytes as the
// file: fuzz_feature_cache_file.cpp.
#include <algorithm>
#include <cstdint>
#include <vector>

#include "data/feature_cache.h"
#include "tests/fuzz/fuzz_hdf5_edit.h"

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) {
  const std::string& path = jwm::fuzz_hdf5_edited_input(data, size, "feature_cache_file");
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
