// train_checkpoint.h — the run directory's checkpoints: model part (data/checkpoint.h) + optimizer and loop state.
// defines: TrainerState, TrainCheckpoint, train_checkpoint_write, train_checkpoint_read, train_checkpoint_latest
//
// Layout (docs/training.md "Run directory"):
//   <run>/checkpoints/epoch-NNNN/   after epoch NNNN (1-based: epochs completed), one per epoch, kept
//   <run>/checkpoints/step-NNNNNNNN/ a preemption checkpoint (SIGTERM/SIGUSR1) after NNNNNNNN optimizer steps
//   <run>/checkpoints/latest        symlink to the newest complete one (what --resume and the planner read)
//   each holding model.safetensors, norm_stats.json, model.json (model_checkpoint_write), optim.safetensors
//   (AdamW m, v as F32 in the parameter table's layout) and trainer_state.json.
// Atomic: everything is written into checkpoints/.partial-<name>/, every file and the directory fsynced,
// the directory renamed to <name>, then `latest` replaced by rename of a fresh symlink and checkpoints/
// fsynced. A crash at any point leaves `latest` on the previous complete checkpoint; a stray .partial-*
// directory is never read (and is removed by the next write of the same name).
#pragma once
#include <cstdint>
#include <nlohmann/json.hpp>
#include <string>

#include "data/checkpoint.h"
#include "trainer/adamw.h"

namespace jwm {

struct TrainerState {
  int64_t global_step = 0;   // optimizer steps completed
  int64_t epoch = 0;         // data position of the next batch: epoch (0-based) ...
  int64_t step_in_epoch = 0; // ... and step within it
  std::string config_hash;   // run_config_hash of the run that wrote it
  std::string table_hash;    // parameter table (names, shapes, offsets)
  double last_loss = 0;
};

struct TrainCheckpoint {
  ModelCheckpoint model;
  AdamWState opt;
  TrainerState state;
  std::string dir;  // the directory read (latest resolved)
};

// Writes <run>/checkpoints/<name> atomically and points `latest` at it; returns the final directory.
// Test hook: JWM_TRAIN_CRASH_IN_CHECKPOINT=<name> kills the process (SIGKILL) while writing checkpoint <name>,
// after its files are written and before the rename: exactly the window a kill -9 must not corrupt.
std::string train_checkpoint_write(const std::string& run_dir, const std::string& name,
                                   const PredictorWeights<float>& w, const ModelCheckpointMeta& meta,
                                   const AdamWState& opt, const TrainerState& st);

// Reads a checkpoint directory (or `latest` through its symlink); checks every file's integrity (checksums.json
// must list optim.safetensors and trainer_state.json as well as the model files; without checksums.json it is
// refused unless Unverified::trust), that the optimizer state matches the model's parameter table and that the
// AdamW moments are finite. Errors name the file and what is wrong.
TrainCheckpoint train_checkpoint_read(const std::string& dir, Unverified unverified = Unverified::refuse);

// <run>/checkpoints/latest if it exists, else "".
std::string train_checkpoint_latest(const std::string& run_dir);

// Hex SHA-256 over the table's names, shapes, offsets and decay flags.
std::string param_table_hash(const ParamTable& t);

}  // namespace jwm
