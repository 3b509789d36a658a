// checkpoint_eval.h — a checkpoint (or weights in memory) → a planning world model; and the one call the trainer's
// evaluation ranks make at each epoch end.
// defines: PlanModel, plan_model_from_weights, plan_model_load, eval_checkpoint, eval_weights, eval_table_append,
//          eval_table_has
#pragma once
#include <memory>
#include <string>

#include "comm/comm.h"
#include "data/checkpoint.h"
#include "eval/plan/evaluate.h"
#include "eval/plan/world_model.h"

namespace jwm {

struct PlanModel {
  std::unique_ptr<WorldModel> wm;
  NormStats stats;  // the checkpoint's
  EvalConfig cfg;   // the requested config with the checkpoint's frameskip
  ModelCheckpointMeta meta;
  std::string checkpoint_id;  // plan_model_load: checkpoint_content_id of the directory (what results are keyed by)
};

// Builds the encoder named by meta.encoder (DINO weights from encoder_weights; built-in encoders take none) and
// refuses one whose identity differs from the checkpoint's; W^p = c.window is checked against meta.train_frames.
// Gradient planners (gd, adam) get weights with gradient buffers. c.frameskip is replaced by meta.frameskip.
PlanModel plan_model_from_weights(const PredictorWeights<float>& w, const ModelCheckpointMeta& meta, const EvalConfig& c,
                                  const std::string& encoder_weights = "");
// unverified: whether a checkpoint without checksums.json is read (--trust-unverified) or refused (data/checkpoint.h).
PlanModel plan_model_load(const std::string& checkpoint_dir, const EvalConfig& c, const std::string& encoder_weights = "",
                          Unverified unverified = Unverified::refuse);

// The trainer's hook (evaluation ranks, their own communicator): evaluates checkpoint_dir with config c into
// out_dir (resumable, as eval_run) and appends one row "epoch,step,checkpoint,<eval.csv columns>,seconds" to
// table_csv (rank 0; a row for the same epoch is not repeated; seconds: wall time of this call, model build
// included). Returns the summary on every rank of comm; an error on any rank is thrown on all of them.
EvalSummary eval_checkpoint(Comm& comm, const std::string& checkpoint_dir, const EvalConfig& c, const std::string& out_dir,
                            const std::string& table_csv, const std::string& encoder_weights = "");
// The same with the weights already in memory (handed over by the training ranks); checkpoint_id: the content
// identity the results in out_dir are keyed by (EvalRunOptions::checkpoint).
EvalSummary eval_weights(Comm& comm, const PredictorWeights<float>& w, const ModelCheckpointMeta& meta,
                         const std::string& checkpoint_id, const EvalConfig& c, const std::string& out_dir,
                         const std::string& table_csv, const std::string& encoder_weights = "");

// Appends (creating with a header) "epoch,step,checkpoint,<summary>,seconds" unless a row for epoch exists.
// Rank-agnostic. Whether epoch has a row: eval_table_has.
void eval_table_append(const std::string& table_csv, int64_t epoch, int64_t step, const std::string& checkpoint,
                       const EvalSummary& s, double seconds);
bool eval_table_has(const std::string& table_csv, int64_t epoch);

}  // namespace jwm
