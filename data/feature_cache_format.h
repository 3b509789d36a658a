// feature_cache_format.h — the feature cache's file-layout constants, shared by its reader (feature_cache.cpp)
// and its builder (feature_cache_build.cpp). Internal to data/.
// defines: kFeatureCacheFormat, kFeatureCacheVersion, feature_cache_storage_dtype, feature_cache_episode_name
#pragma once
#include <fmt/format.h>

#include <cstdint>
#include <string>

#include "data/feature_cache.h"
#include "data/hdf5_util.h"

namespace jwm {

inline constexpr int64_t kFeatureCacheVersion = 1;
inline constexpr const char* kFeatureCacheFormat = "jwm-feature-cache";

// HDF5 type the features are stored as (bfloat16 has no HDF5 type: its bits are stored as uint16).
inline h5::Dtype feature_cache_storage_dtype(FeatureDtype d) {
  return d == FeatureDtype::f32 ? h5::Dtype::f32 : d == FeatureDtype::f16 ? h5::Dtype::f16 : h5::Dtype::u16;
}

// Group of episode i under /episodes (and the name of its part file's contents while building).
inline std::string feature_cache_episode_name(int64_t i) { return fmt::format("{:06d}", i); }

}  // namespace jwm
