// train.h — the training run: startup checks, the epoch loop over the loader, validation, checkpoints,
// preemption, logs. `jwm train` calls train_run.
// defines: EpochEndHook, TrainOptions, TrainSummary, train_check_cache, train_run
//
// Run directory (docs/training.md "Run directory"): config.json (resolved config, written once by rank 0),
// norm_stats.json, train.jsonl (one record per iteration), val.jsonl (one per validation), epochs.csv (one
// row per epoch), checkpoints/ (trainer/train_checkpoint.h).
#pragma once

#include <cstdint>
#include <functional>
#include <memory>
#include <string>

#include "comm/comm.h"
#include "data/feature_cache.h"
#include "trainer/run_config.h"

namespace jwm {

class RunDirLock;  // trainer/run_dir.h

// Called on every rank after the end-of-epoch checkpoint is complete (and `latest` points at it), with that
// checkpoint's directory and the number of epochs completed. The hook for evaluation ranks / planner sweeps.
using EpochEndHook = std::function<void(const std::string& checkpoint_dir, int64_t epochs_done)>;

struct TrainOptions {
  std::string run_dir;
  bool resume = false;          // continue from <run_dir>/checkpoints/latest
  bool trust_unverified = false;  // --trust-unverified: resume from a checkpoint without checksums.json (warned)
  bool progress = true;         // rank 0 progress line on stdout
  int64_t stop_after_steps = -1;  // testing: behave as if preempted after this many optimizer steps (this process)
  EpochEndHook on_epoch_end;
  // Called on every rank after each optimizer step; a non-empty reason on any rank stops the run as a
  // preemption signal does (checkpoint, summary.preempted). Rank 0 prints its reason. Evaluation ranks use it
  // to stop training when the evaluation side has failed.
  std::function<std::string()> poll_stop;
  // Called on every rank once rank 0 holds the run directory (trainer/run_dir.h) and config.json is in place:
  // before it nothing else may write into the run directory (the evaluation ranks wait for it).
  std::function<void()> on_run_dir_ready;
};

struct TrainSummary {
  int64_t global_step = 0;  // optimizer steps completed
  bool preempted = false;   // stopped by SIGTERM/SIGUSR1 (or stop_after_steps) with a checkpoint written
  double last_loss = 0;
  std::string last_checkpoint;
  // rank 0: the run directory's lock (trainer/run_dir.h), held as long as the summary is kept, so work that
  // follows train_run in the same job (the evaluation ranks' last epoch) stays covered
  std::shared_ptr<RunDirLock> run_dir_lock;
};


// The cache's token grid, width, action and proprio dims agree with the config (predictor.action_dim =
// data.frameskip × cache action dim) and, if data.encoder is set, its encoder. One-line error naming the field.
void train_check_cache(const FeatureCacheInfo& info, const RunConfig& rc);

TrainSummary train_run(const Comm& comm, const RunConfig& rc, const TrainOptions& opt);

}  // namespace jwm
