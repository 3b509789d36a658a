// probe.h — `jwm probe`: how much of the simulator state a feature cache's frames carry (ridge and MLP readouts fit on
// training episodes, scored on held-out ones), and with --checkpoint how much of it survives the predictor's k-step
// unroll (the same readouts applied to predicted features). docs/probes.md.
// defines: ProbeOptions, ProbeRow, probe_run, probe_csv, probe_table, probe_png
#pragma once
#include <cstdint>
#include <string>
#include <vector>

#include "eval/probe/readout.h"

namespace jwm {

struct ProbeOptions {
  std::string cache;       // feature cache (data/feature_cache.h): features, and the state copied from its source
  std::string data;        // optional: read the state from this trajectory file, which must be the cache's source
  std::string out;         // directory: probe.csv, probe.png
  std::string task;        // row of probe_tasks() (empty: the first row for the cache's env)
  std::string checkpoint;  // optional: also probe the predictor's k-step predictions
  bool ridge = true, mlp = true;  // the readouts to fit
  double val_fraction = -1;       // held-out episodes; -1: the checkpoint's (1 − data.split_ratio), else 0.1
  int64_t seed = -1;              // split seed; -1: the checkpoint's data.seed, else the trainer's default (234)
  int64_t stride = 1;             // every stride-th frame of an episode (and every stride-th context start)
  int k = 6;                      // predictor probes: unroll steps 1..k
  int64_t window = 2;             // W^p of the unroll
  double memory_gb = 8;           // refuse a run whose feature rows and ridge system would need more (--stride)
  MlpOptions mlp_options;
  bool trust_unverified = false;  // read a checkpoint without checksums.json
  bool quiet = false;             // no progress lines on stderr
};

struct ProbeRow {
  std::string source;   // "features" | "pred_k1" .. "pred_k6" | "copy_k1" .. "copy_k6"
  std::string readout;  // "ridge" | "mlp"
  std::string target;   // the task row's target name
  ProbeScore score;
  std::string selected; // what the inner split chose: "lambda=0.001" | "epoch=37"
};

// Checks every input before any work (one-line errors: unknown task, cache/data mismatch, checkpoint/cache encoder
// mismatch, k beyond the held-out episodes, too few episodes for the split), fits, scores, then writes
// out/probe.csv and out/probe.png atomically (base/file_atomic.h) and returns the rows.
std::vector<ProbeRow> probe_run(const ProbeOptions& o);

// "source,readout,target,r2,rmse,n,selected" and one line per row.
std::string probe_csv(const std::vector<ProbeRow>& rows);
// Markdown: one line per (source, readout), one column per target, "R² (RMSE)".
std::string probe_table(const std::vector<ProbeRow>& rows);
// PNG bytes: R² per target, one bar per (source, readout).
std::string probe_png(const std::vector<ProbeRow>& rows);

}  // namespace jwm
