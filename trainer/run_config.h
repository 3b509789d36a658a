// run_config.h — the typed training run configuration: predictor + data + optimization + training sections.
// defines: OptimConfig, TrainingConfig, RunConfig, run_config_load, run_config_from_yaml, run_config_to_json,
//          run_config_from_json, optim_resolve_lr, run_config_apply_debug, run_config_hash, run_config_yaml,
//          RolloutPrefixes, rollout_prefixes_name, run_config_memory_check
//
// Loud validation: an unknown key is an error naming the file, section and key and the closest valid key; a
// value of the wrong type or out of range is an error naming the key, the value and what was expected.
// `--set section.key=value` overrides are applied to the YAML tree before it is parsed, so they go through
// exactly the same checks (and the same unknown-key error). Defaults are the paper's Wall JEPA-WM run
// (jepa-wms-code.md §6.1); see docs/training.md for every key.
#pragma once
#include <yaml-cpp/yaml.h>

#include <cmath>
#include <cstdint>
#include <nlohmann/json.hpp>
#include <string>
#include <vector>

#include "comm/grad_reduce.h"
#include "data/loader.h"
#include "model/config.h"
#include "model/matmul.h"

namespace jwm {

struct OptimConfig {
  double lr = 5e-4;                        // WarmupCosineSchedule ref_lr
  double start_lr = NAN;                   // its start_lr (NaN: = lr); every paper sim config: start = ref = final,
  double final_lr = NAN;                   // its final_lr (NaN: = lr)   warmup 0, i.e. a constant LR
  double warmup = 0;                       // epochs of linear warmup from start_lr to lr
  double weight_decay = 1e-7;              // CosineWDSchedule ref_wd
  double final_weight_decay = 1e-6;        // CosineWDSchedule final_wd
  double beta1 = 0.9, beta2 = 0.999, eps = 1e-8;
  double clip_grad = 1.0;                  // global L2 norm after the all-reduce; 0 disables
  int64_t epochs = 50;
  int64_t iterations_per_epoch = 0;        // 0: what the data gives (⌊#slices / global_batch⌋)
  int64_t global_batch = 128;              // G; per-rank batch = G / ranks (must divide)
};

// training.rollout_prefixes: where the rollout's context starts in a slice (step.cpp rollout_prefix).
enum class RolloutPrefixes {
  random,  // t ~ U{0..T−R−1}
  first,   // t = 0
  all      // every t in 0..T−R−1 in one step, each prefix's rollout terms weighted 1/(T−R)
};
const char* rollout_prefixes_name(RolloutPrefixes p);

struct TrainingConfig {
  int rollout_steps = 2;            // R (1: teacher forcing only)
  int rollout_window = 3;           // W^t: frames the predictor sees in a rollout call
  RolloutPrefixes rollout_prefixes = RolloutPrefixes::random;
  uint64_t seed = 234;              // meta.seed: parameter init and rollout prefixes
  Precision precision = Precision::fp32;  // matmul precision (parameters, grads, AdamW stay fp32)
  int64_t val_every = 200;          // light_eval_freq (validation when step % val_every == val_every − 1); 0: off
  int64_t val_batch = 4;            // validation slices per rank and validation
  int val_steps = 6;                // open-loop unroll steps (≤ data.val_frames − 1)
  double val_action_noise = 0.05;   // noisy variant: actions replaced by N(0, σ²) (quirk Q7)
  int64_t log_every = 1;            // progress line period (JSONL is written every iteration)
  int64_t reduce_chunk = 262144;    // floats per MPI_Iallreduce (comm/grad_reduce.h)
  ReduceProgress reduce_progress = ReduceProgress::calls;  // who drives the all-reduce: calls (after every GEMM) or thread
};

struct RunConfig {
  PredictorConfig predictor;
  std::string cache;                // data.cache: the feature cache (.h5)
  std::string encoder;              // data.encoder: if set, the cache's encoder name must equal it
  DataConfig data;                  // data.frames (W+1) defaults to predictor.frames
  bool shuffle = true;              // data.shuffle (false: the reference's PushT/PointMaze fixed order)
  int prefetch = 4;                 // data.prefetch
  OptimConfig optim;
  TrainingConfig training;
};

// Reads `path`, applies `sets` ("section.key=value", the value parsed as YAML), parses and validates.
// An `eval` section (the planning config of `jwm eval` and `jwm train --eval-ranks`) is allowed and not part of
// the RunConfig (nor of its hash): take it from run_config_yaml.
RunConfig run_config_load(const std::string& path, const std::vector<std::string>& sets = {});
// The YAML tree of `path` with `sets` applied, unparsed (for its `eval` section).
YAML::Node run_config_yaml(const std::string& path, const std::vector<std::string>& sets = {});
RunConfig run_config_from_yaml(const YAML::Node& root, const std::string& where);
// The resolved config (every key, defaults filled in); run_config_from_json inverts it exactly.
nlohmann::json run_config_to_json(const RunConfig& c);
// start_lr and final_lr left NaN (unset) take lr's value: one rule for a loaded config and one built in code.
void optim_resolve_lr(OptimConfig& o);
RunConfig run_config_from_json(const nlohmann::json& j, const std::string& where);
// The `--debug` preset, a run of seconds: predictor depth ≤ 2 (the widths must stay those of the cache),
// 2 epochs of 4 iterations, global batch ≤ 4, validation every 2 iterations on ≤ 2 slices per rank.
void run_config_apply_debug(RunConfig& c);
// Before anything is allocated: the memory the run needs on one of `ranks` ranks (parameters with gradients and
// AdamW moments, the step's activations for the per-rank batch, the loader's prefetched batches, validation),
// each part and the sum checked against the memory budget (base/size_check.h), naming the key that sizes it.
void run_config_memory_check(const RunConfig& c, int ranks);
// Hex SHA-256 of the resolved config's canonical JSON.
std::string run_config_hash(const RunConfig& c);

}  // namespace jwm
