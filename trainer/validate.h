// validate.h — the reference's "light eval": open-loop rollouts on validation slices (jepa-wms-code.md §3.6).
// defines: ValReport, ValidationWork, validation_make_work, validate_rollout
//
// For a validation batch of Tv frames (data.val_frames) and K = training.val_steps unroll steps, every prefix
// t ∈ {0, …, Tv−K−1}: context [z_0..z_t] with per-token proprio [qe_0..qe_t]; step j runs the predictor
// (inference) on the last W^t context frames with actions a_{s..t+j}, its last output predicts frame t+1+j and
// is appended (visual and proprio, as in training's rollout). Per step j: L1 = mean |ẑ − z| and L2 = mean
// (ẑ − z)² over (B, N, E) and the prefixes. The noisy variant replaces the actions by N(0, σ²) (quirk Q7: the
// reference replaces, it does not perturb). The "copy last context frame" baseline predicts z_t for every
// step: a model that learned dynamics must beat it.
#pragma once
#include <cstdint>
#include <vector>

#include "comm/comm.h"
#include "data/loader.h"
#include "model/predictor.h"
#include "trainer/run_config.h"

namespace jwm {

struct ValReport {
  std::vector<double> l1, l2, noisy_l1, noisy_l2, copy_l1, copy_l2;  // (K) per unroll step, averaged over ranks
  int64_t samples = 0;                                               // slices × prefixes over all ranks
};

struct ValidationWork {
  PredictorActs<float> acts;                  // inference, (B, W^t)
  std::vector<float> qe_tok;                  // (B, Tv, ptok)
  std::vector<float> ctx_z, ctx_q, a_used;    // (B, Tv, N, E), (B, Tv, ptok), (B, Tv, A)
  std::vector<float> win_z, win_a, win_q;     // (B, W^t, ...)
};

ValidationWork validation_make_work(const PredictorConfig& c, int64_t B, int64_t Tv, int64_t Wt);

// vb: this rank's validation batch (T = Tv). noise_key seeds the noisy actions (same on every rank count:
// keyed per sample by its slice). Collective over comm (the per-step sums are all-reduced).
ValReport validate_rollout(const Comm& comm, MatmulCtx& mm, ValidationWork& wk, const PredictorWeights<float>& w,
                           const Batch& vb, const TrainingConfig& tc, uint64_t noise_key);

}  // namespace jwm
