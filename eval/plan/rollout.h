// rollout.h — `jwm rollout`: the open-loop planning unroll of given context embeddings and actions, for inspection
// and tests.
// defines: RolloutOptions, rollout_run
#pragma once
#include <cstdint>
#include <string>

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

}  // namespace jwm
