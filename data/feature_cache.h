// feature_cache.h — the HDF5 feature cache: every frame of a trajectory dataset encoded once by a frozen
// encoder, plus the episode's actions/proprio/state, so training reads only the cache.
// defines: FeatureDtype, FeatureCacheInfo, FeatureCacheReader, feature_cache_check_matches
// (building it: data/feature_cache_build.h)
//
// File layout (docs/data-formats.md): root attributes format="jwm-feature-cache", format_version,
// complete (1 only once every episode is in), n_episodes, n_frames, grid_h, grid_w, n_tokens, width,
// dtype ("float32" | "float16" | "bfloat16"), compress, action_dim, proprio_dim, state_dim, encoder_* (identity),
// source_path, source_hash, env, control_hz, provenance; per episode /episodes/<i:06d>:
//   features (T, N, E)  float32 | IEEE float16 | bfloat16 stored as uint16 bits; chunk = one frame
//   actions (T, A), proprio (T, Q), state (T, S) float32, copied from the source dataset
//   attribute length = T
// A reader refuses a file whose complete != 1, so an interrupted `jwm cache` never looks finished.
//
// The reader is what training and tools read through: no MPI, no encoder (EncoderIdentity is plain data).
// Threading: the reader's const methods may be called from a prefetch thread (the HDF5 build is
// thread-safe and serializes calls); one reader per thread is not required.
#pragma once
#include <cstdint>
#include <memory>
#include <string>
#include <vector>

#include "model/encoder.h"  // EncoderIdentity

namespace jwm {

enum class FeatureDtype { f32, f16, bf16 };
FeatureDtype feature_dtype_parse(const std::string& s);  // "fp32" | "fp16" | "bf16" (also "float32", ...)
const char* feature_dtype_name(FeatureDtype d);          // "float32" | "float16" | "bfloat16"

struct FeatureCacheInfo {
  std::string path;
  int64_t n_episodes = 0;
  int64_t n_frames = 0;  // Σ_episodes T
  int grid_h = 0, grid_w = 0, n_tokens = 0, width = 0;  // N = grid_h · grid_w, E = width
  FeatureDtype dtype = FeatureDtype::f32;                // storage type; reads always return float32
  int compress = 0;                                      // deflate level of the feature datasets
  int action_dim = 0, proprio_dim = 0, state_dim = 0;
  EncoderIdentity encoder;   // as recorded at build time
  std::string source_path;   // the trajectory dataset it was built from (as given on the command line)
  std::string source_hash;   // trajectory_content_hash() of that dataset (data/trajectory.h)
  std::string env;           // copied from the source dataset
  double control_hz = 0;
  std::string provenance;    // source provenance + the cache command
};

class FeatureCacheReader {
 public:
  // Opens and validates every episode's layout; fails (one line, file + key) on incomplete/malformed files.
  explicit FeatureCacheReader(const std::string& path);
  ~FeatureCacheReader();
  const FeatureCacheInfo& info() const;
  int64_t n_episodes() const;
  int64_t episode_length(int64_t ep) const;
  // out (frames.size(), N, E) float32; frames are indices into the episode, any order, repeats allowed.
  void read_features(float* out, int64_t ep, const std::vector<int64_t>& frames) const;
  // out (T, N, E) float32
  void read_episode_features(float* out, int64_t ep) const;
  std::vector<float> read_actions(int64_t ep) const;  // (T, A)
  std::vector<float> read_proprio(int64_t ep) const;  // (T, Q)
  std::vector<float> read_state(int64_t ep) const;    // (T, S)

 private:
  struct Impl;
  std::unique_ptr<Impl> impl_;
};

// Throws jwm::Error naming the cache file and every identity field that differs, e.g.
// "cache.h5: built with a different encoder: name 'pyramid' (expected 'dinov2_vits14'), resolution 64 (expected 224)".
void feature_cache_check_matches(const FeatureCacheReader& cache, const EncoderIdentity& expected);

}  // namespace jwm
