// sampler.h — the distributed sampler: which items (slice-index entries) each rank reads at each step.
// defines: SamplerConfig, DistributedSampler
//
// Global order first, then the rank's part, so the data seen does not depend on the rank count:
//   * epoch e's global order is a permutation π_e of 0..n−1 (Fisher–Yates on rng_key(seed, "EPOCH", e));
//     shuffle = false keeps one fixed order for every epoch (π_0; the reference's PushT/PointMaze, Q14).
//   * global step k takes π_e[k·G, (k+1)·G) with G the global batch; rank r of w takes the contiguous part
//     [r·b, (r+1)·b) of it, b = G / w. Any w dividing G yields the same global batch per step, and the
//     ranks' shards are disjoint within an epoch.
//   * drop_last = true (training): steps = ⌊n / G⌋, the tail of π_e is unused this epoch.
//     drop_last = false: steps = ⌈n / G⌉ and the last global batch is completed by wrapping to the start of
//     π_e (like torch's DistributedSampler padding), so every rank always has b items.
// The reference shards with torch's DistributedSampler (rank r takes every w-th index), whose global batch
// does change with w; this layout is [ours] so that runs at different rank counts see the same batches.
#pragma once
#include <cstdint>
#include <vector>

namespace jwm {

struct SamplerConfig {
  int64_t global_batch = 8;  // G
  int rank = 0, world = 1;   // plain arguments (simulate ranks in one process); from Comm in the trainer
  uint64_t seed = 0;
  bool shuffle = true;
  bool drop_last = true;
  // > 0: a fixed number of steps per epoch (the reference's iterations_per_epoch, 300 for DROID) instead of
  // the one drop_last implies; positions past n wrap to the start of π_e as for drop_last = false.
  int64_t steps_per_epoch = 0;
};

class DistributedSampler {
 public:
  DistributedSampler(int64_t n_items, const SamplerConfig& cfg);
  int64_t steps_per_epoch() const { return steps_; }
  int64_t local_batch() const { return local_; }  // b = G / w
  int64_t n_items() const { return n_; }
  const SamplerConfig& config() const { return cfg_; }
  // out (n): π_e.
  void epoch_order(std::vector<int64_t>& out, int64_t epoch) const;
  // The item and its global position (index into the epoch's draws, for SliceIndex::resolve) of entry j of
  // this rank's batch at `step`, given the epoch order.
  struct Draw {
    int64_t item, position;
  };
  // out (b): this rank's part of the global batch `step`.
  void local_draws(std::vector<Draw>& out, const std::vector<int64_t>& order, int64_t step) const;
  // out (G): the whole global batch `step` (what every rank together reads).
  void global_draws(std::vector<Draw>& out, const std::vector<int64_t>& order, int64_t step) const;

 private:
  int64_t n_;
  SamplerConfig cfg_;
  int64_t local_ = 0, steps_ = 0;
};

}  // namespace jwm
