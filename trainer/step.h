// step.h — the training step: Batch → objective (teacher forcing + R-step rollout) → backward → gradient
// all-reduce overlapped with the backward → clip → AdamW. `jwm train` and `jwm bench train` call this one step.
// defines: TrainObjectiveConfig, LossReport, ObjectiveWork, objective_make_work, objective_forward_backward,
//          rollout_prefix_draw, StepTimes, StepResult, TrainStep
//
// Objective (jepa-wms-code.md §3.3–3.4, docs/training.md "Objective"), for a batch of T = W+1 frames:
//   L = L_TF / (R+1) + Σ_t Σ_{h=0}^{R−2} L_{t,h} / (R·P), over the step's P prefixes (1, or T−R for "all")
//   * L_TF: predictor_loss_tf on the frame-causal forward over all T frames (visual MSE + proprio MSE, the
//     proprio target embedding NOT detached: its gradient reaches the proprio encoder, quirk Q6).
//   * rollout ("last-gradient only"): one prefix t per global step (rollout_prefix_draw, same on every rank; or
//     every prefix, kRolloutAllPrefixes),
//     context frames [z_0..z_t, P_t] with per-token proprio [qe_0..qe_t, P^prop_t] (P_t = the TF prediction of
//     frame t+1; proprio_rollout_mode = predict_proprio: the predictor's own per-token output is fed back,
//     not a re-encoded raw proprio). Step h appends a_{t+1+h}, runs the predictor on the last W^t frames with
//     every input detached, and the LAST output predicts frame t+2+h: L_h = MSE(vis, z_{t+2+h}) +
//     MSE(prop, qe_{t+2+h}) with both targets detached. The prediction is appended (detached) for step h+1.
//   Every predictor call is therefore its own graph: the gradient is the sum of the calls' backward passes,
//   each run right after its forward, all into the one gradient arena (one activation arena serves them all).
//   The last backward of the step finalizes the gradient segment by segment; that one drives the all-reduce.
#pragma once
#include <cstdint>
#include <functional>
#include <memory>
#include <string>
#include <vector>

#include "comm/comm.h"
#include "comm/grad_reduce.h"
#include "data/loader.h"
#include "model/predictor.h"
#include "trainer/adamw.h"
#include "trainer/run_config.h"

namespace jwm {

struct TrainObjectiveConfig {
  int rollout_steps = 2;   // R
  int rollout_window = 3;  // W^t
};

struct LossReport {
  double total = 0;                 // the weighted objective L
  double tf_visual = 0, tf_proprio = 0;         // unweighted TF terms
  std::vector<double> roll_visual, roll_proprio;  // (R−1) unweighted rollout terms
  int rollout_t = -1;  // the prefix; -1 without rollout (R = 1), kRolloutAllPrefixes for all
  double forward_s = 0, backward_s = 0;  // wall time in forward (incl. loss) and backward calls
};

// Buffers of the objective, sized once for (B, T) (Note [Flat arenas]: no allocation per step).
template <class T>
struct ObjectiveWork {
  PredictorConfig cfg;
  int64_t B = 0, Tf = 0, ptok = 0;  // ptok: per-token proprio floats per frame (N·Qe, D or 0)
  PredictorActs<T> acts;
  std::vector<T> dvis, dprop, dqe;     // (B, T, N, E), (shape of acts.prop), (B·T, Qe)
  std::vector<T> qe_tok;               // (B, T, ptok) encoded proprio per token (detached rollout context/targets)
  std::vector<T> ctx_z, ctx_q;         // (B, T, N, E), (B, T, ptok) rollout context
  std::vector<T> tf_vis, tf_prop;      // (B, T, N, E), (B, T, ptok) TF predictions: frame t+1 of prefix t's context
  std::vector<T> win_z, win_a, win_q;  // (B, W^t, N, E), (B, W^t, A), (B, W^t, ptok) contiguous window
};

template <class T>
ObjectiveWork<T> objective_make_work(const PredictorConfig& c, int64_t B, int64_t T_);

// rollout_t for every prefix in one step (training.rollout_prefixes: all): the reference's
// train_rollout_prefixes "all", each prefix's rollout terms weighted 1/(number of prefixes = T−R).
inline constexpr int kRolloutAllPrefixes = -2;

// Accumulates dL/dθ into w.grads (the caller zeroes it). z (B,T,N,E), a (B,T,A), q (B,T,Q); rollout_t in
// 0..T−R−1 or kRolloutAllPrefixes (ignored when R = 1). on_ready (may be null) is passed to the step's last
// backward. LossReport::roll_* are the unweighted terms, averaged over the prefixes.
template <class T>
LossReport objective_forward_backward(MatmulCtx& mm, ObjectiveWork<T>& wk, PredictorWeights<T>& w, const T* z,
                                      const T* a, const T* q, int64_t B, int64_t T_, int rollout_t,
                                      const TrainObjectiveConfig& oc, const GradReadyFn* on_ready);

// The rollout prefix t of global step `step`: "random" → uniform in 0..T−R−1 keyed by (seed, step), "first" → 0,
// "all" → kRolloutAllPrefixes.
int rollout_prefix_draw(const TrainingConfig& tc, int64_t T_, int64_t step);

struct StepTimes {
  double forward = 0, backward = 0, allreduce_wait = 0, allreduce_progress = 0, optimizer = 0, total = 0;
  double allreduce_done_early = 0;  // fraction of chunks complete before the wait (0..1)
  // steady_clock seconds when this rank's backward ended (its last gradient segment was ready): on one node
  // the ranks' clocks agree, so `jwm bench train` tells waiting for a slower rank from waiting for MPI.
  double backward_end_clock = 0;
};

struct StepResult {
  LossReport loss;         // averaged over ranks (total, TF and rollout terms)
  double grad_norm = 0;    // global norm of the averaged gradient before clipping
  double lr = 0, wd = 0;
  StepTimes times;
};

// Owns the matmul context, objective buffers, AdamW state and the all-reduce for one rank.
class TrainStep {
 public:
  TrainStep(const Comm& comm, const RunConfig& rc, PredictorWeights<float>& w, int64_t local_batch);
  // One optimizer step on this rank's batch (b.B = local batch, b.T = data.frames). global_step counts the
  // optimizer steps taken before this one (0-based) and keys the rollout prefix and the WD schedule.
  // Throws jwm::Error naming the tensor and step if the loss or a gradient is not finite (before any
  // parameter changes).
  // rollout_t ≥ 0 or kRolloutAllPrefixes overrides the drawn prefix (tests).
  StepResult run(const Batch& b, int64_t global_step, int64_t total_steps, int rollout_t = -1);
  AdamWState& optimizer() { return opt_; }
  MatmulCtx& matmul() { return mm_; }
  int64_t activation_floats() const { return int64_t(wk_.acts.arena.size()); }

 private:
  const Comm& comm_;
  RunConfig rc_;
  PredictorWeights<float>& w_;
  MatmulCtx mm_;
  ObjectiveWork<float> wk_;
  AdamWState opt_;
  GradAllreduce red_;
};

}  // namespace jwm
