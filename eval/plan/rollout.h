// rollout.h — `jwm rollout`: the open-loop planning unroll of given context embeddings and actions, for inspection
// and tests.
// defines: RolloutOptions, rollout_run, rollout_unroll
#pragma once
#include <cstdint>
#include <string>

#include "data/checkpoint.h"
#include "model/matmul.h"

namespace jwm {

struct RolloutOptions {
  std::string checkpoint;  // checkpoint directory
  std::string inputs;      // HDF5: z (B, N, E) float32 context features; q (B, Q) raw proprio (if the model has
                           // proprio); actions (B, L, A) normalized model actions
  std::string out;         // HDF5: vis (B, L, N, E), prop (B, L, Pq) predicted frames 1..L (Pq = 0: no prop)
  int64_t window = 2;      // W^p ≤ the checkpoint's W
  bool trust_unverified = false;  // --trust-unverified: read a checkpoint without checksums.json (data/checkpoint.h)
};

// Validates everything before writing (--out outside the checkpoint and not an input, by identity); writes
// out + ".partial" and publishes it (base/file_atomic.h).
void rollout_run(const RolloutOptions& o);

// The unroll itself, in memory (what rollout_run and `jwm probe` run): B context frames z_std (B, N·E), standardized as
// the predictor sees them (the checkpoint's feature statistics applied), their normalized proprio q (B, Q) (null when
// the predictor has no proprio), normalized model actions a (B, L, A) → the predicted frames 1..L: vis (B, L, N·E) in
// raw feature space, prop (B, L, Pq) (null: not wanted). W^p = window ≤ the checkpoint's W.
void rollout_unroll(MatmulCtx& mm, const ModelCheckpoint& ck, const float* z_std, const float* q, const float* a,
                    int64_t B, int64_t L, int64_t window, float* vis, float* prop);

}  // namespace jwm
