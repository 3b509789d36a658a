// feature_cache_build.h — `jwm cache`: builds the feature cache of data/feature_cache.h from a trajectory
// dataset with a frozen encoder, MPI-parallel over episodes and resumable.
// defines: FeatureCacheOptions, feature_cache_build
#pragma once
#include <cstdint>
#include <string>

#include "comm/comm.h"
#include "data/feature_cache.h"
#include "model/encoder.h"

namespace jwm {

struct FeatureCacheOptions {
  std::string data;  // source trajectory dataset (data/trajectory.h)
  std::string out;   // cache path; work files live in <out>.parts/ until the final merge
  FeatureDtype dtype = FeatureDtype::f32;
  int compress = 0;   // deflate level 0..9 of the feature datasets
  int batch = 32;     // frames per encoder call
  bool progress = true;
  int64_t stop_after = -1;  // testing: each rank stops (throws) after encoding this many episodes
  std::string command;      // content-shaping options (never --out), recorded in the provenance
};

// MPI-parallel over episodes (episode i on rank i % size). Each finished episode is an atomically renamed
// part file, so a rerun of the same command skips it; rank 0 then merges the parts in episode order into
// <out>.partial, sets complete=1 and renames it to <out>. The result is byte-identical for any rank count
// and for interrupted-then-resumed runs, given an encoder whose output for a frame does not depend on the
// rank (true of "pyramid"; for oneDNN encoders keep the thread count fixed).
// Fails if <out>.parts/ holds parts of a different command (other encoder, dtype, compression or source).
void feature_cache_build(Comm& comm, FrameEncoder& enc, const FeatureCacheOptions& o);

}  // namespace jwm
