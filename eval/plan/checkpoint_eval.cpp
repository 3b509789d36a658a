// checkpoint_eval.cpp — checkpoints → planning world models; the per-epoch evaluation hook.
#include "eval/plan/checkpoint_eval.h"

#include <fmt/format.h>

#include <algorithm>
#include <chrono>
#include <filesystem>
#include <sstream>

#include "eval/plan/predictor_model.h"
#include "base/check.h"
#include "base/file_atomic.h"
#include "base/file_identity.h"
#include "base/size_check.h"

namespace jwm {

PlanModel plan_model_from_weights(const PredictorWeights<float>& w, const ModelCheckpointMeta& meta, const EvalConfig& c,
                                  const std::string& encoder_weights) {
  PlanModel pm;
  pm.meta = meta, pm.stats = meta.stats, pm.cfg = c;
  pm.cfg.frameskip = meta.frameskip;
  eval_config_check(pm.cfg, "eval");
  EncoderOptions eo;
  eo.name = meta.encoder.name, eo.weights = encoder_weights, eo.resolution = meta.encoder.resolution;
  if (eo.name == "pyramid") eo.grid = meta.encoder.grid_h;
  std::unique_ptr<FrameEncoder> enc = encoder_make(eo);
  JWM_CHECK(enc->identity().describe() == meta.encoder.describe(),
            "encoder mismatch: the checkpoint was trained on features of {}, but this encoder is {}",
            meta.encoder.describe(), enc->identity().describe());
  const bool grads = c.planner.kind == PlannerKind::gd || c.planner.kind == PlannerKind::adam;
  // no gradient arena: the gradient planners differentiate the unroll w.r.t. actions only (weight_grads = false)
  PredictorWeights<float> wc = predictor_weights_make<float>(w.cfg, false, 0);
  JWM_CHECK(wc.params.size() == w.params.size(), "checkpoint weights: {} floats, the table has {}", w.params.size(),
            wc.params.size());
  std::copy(w.params.begin(), w.params.end(), wc.params.begin());  // in place: wc.p keeps pointing into wc.params
  PredictorModelOptions o;
  o.frameskip = meta.frameskip, o.window = c.window, o.train_frames = meta.train_frames, o.memory_mb = c.memory_mb;
  o.gradients = grads;
  o.max_candidates = c.planner.samples, o.horizon = c.horizon;
  // The planners' candidate buffers (CEM: samples x horizon x A floats; CMA-ES also its draws in double; the
  // costs), formed in floating point before any int64 product, against the memory budget (base/size_check.h).
  // (A memory_mb below one candidate is refused by plan_chunk_choose.)
  const double cand = double(c.planner.samples) * double(c.horizon) * double(w.cfg.action_dim);
  memory_check(cand * (4.0 + 8.0) + double(c.planner.samples) * 8.0,
               fmt::format("eval: key 'samples' = {} (horizon {}, action dim {}): planner candidate buffers",
                           c.planner.samples, c.horizon, w.cfg.action_dim));
  pm.wm = predictor_model_make(std::move(wc), std::move(enc), meta.stats, o);
  return pm;
}

PlanModel plan_model_load(const std::string& checkpoint_dir, const EvalConfig& c, const std::string& encoder_weights,
                          Unverified unverified) {
  const ModelCheckpoint ck = model_checkpoint_read(checkpoint_dir, unverified);
  PlanModel pm = plan_model_from_weights(ck.w, ck.meta, c, encoder_weights);
  pm.checkpoint_id = ck.content_id;
  return pm;
}

bool eval_table_has(const std::string& table_csv, int64_t epoch) {
  std::error_code ec;
  if (!std::filesystem::exists(std::filesystem::symlink_status(table_csv, ec))) return false;
  std::istringstream in(file_read_all("evaluation table", table_csv));
  const std::string key = fmt::format("{},", epoch);
  for (std::string line; std::getline(in, line);)
    if (line.rfind(key, 0) == 0) return true;
  return false;
}

void eval_table_append(const std::string& table_csv, int64_t epoch, int64_t step, const std::string& checkpoint,
                       const EvalSummary& s, double seconds) {
  namespace fs = std::filesystem;
  if (eval_table_has(table_csv, epoch)) return;  // this epoch is already in the table (a resumed evaluation)
  const bool fresh = !fs::exists(table_csv);
  if (fresh && fs::path(table_csv).has_parent_path()) fs::create_directories(fs::path(table_csv).parent_path());
  const std::string row = fmt::format("{},{},{},{},{:.3f}\n", epoch, step, checkpoint, eval_summary_csv_row(s), seconds);
  file_append(table_csv, (fresh ? "epoch,step,checkpoint," + eval_summary_csv_header() + ",seconds\n" : "") + row);
}

EvalSummary eval_weights(Comm& comm, const PredictorWeights<float>& w, const ModelCheckpointMeta& meta,
                         const std::string& checkpoint_id, const EvalConfig& c, const std::string& out_dir,
                         const std::string& table_csv, const std::string& encoder_weights) {
  const auto t0 = std::chrono::steady_clock::now();
  PlanModel pm;
  comm_run_agreed(comm, [&] { pm = plan_model_from_weights(w, meta, c, encoder_weights); });
  EvalRunOptions ro;
  ro.out_dir = out_dir;
  ro.model = pm.wm->describe() + fmt::format("; epoch {} step {}", meta.epoch, meta.step);
  ro.checkpoint = checkpoint_id;
  const EvalSummary s = eval_run(comm, pm.cfg, *pm.wm, pm.stats, ro);
  const double sec = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
  comm_run_agreed(comm, [&] {
    if (comm.is_root() && !table_csv.empty()) eval_table_append(table_csv, meta.epoch, meta.step, out_dir, s, sec);
  });
  return s;
}

EvalSummary eval_checkpoint(Comm& comm, const std::string& checkpoint_dir, const EvalConfig& c, const std::string& out_dir,
                            const std::string& table_csv, const std::string& encoder_weights) {
  ModelCheckpoint ck;
  comm_run_agreed(comm, [&] { ck = model_checkpoint_read(checkpoint_dir); });
  return eval_weights(comm, ck.w, ck.meta, ck.content_id, c, out_dir, table_csv, encoder_weights);
}

}  // namespace jwm
