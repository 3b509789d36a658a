// predictor.h — the action-conditioned ViT predictor: arenas, training forward/backward, inference forward,
// and the teacher-forcing loss (docs/predictor.md).
// defines: PredictorWeights, PredictorActs, predictor_weights_make, predictor_acts_make, predictor_forward,
//          predictor_forward_qe, predictor_encode_proprio, predictor_backward, predictor_loss_tf,
//          predictor_arena_summary
//
// Arenas (Note [Flat arenas]) are sized from the config at construction and never grow: a forward call with
// more samples or frames than the activations were sized for is an error, not a reallocation.
#pragma once
#include <cstdint>
#include <functional>
#include <string>
#include <vector>

#include "model/block.h"
#include "model/config.h"
#include "model/matmul.h"
#include "model/params.h"

namespace jwm {

template <class T>
struct PredictorWeights {
  PredictorConfig cfg;
  ParamTable table;
  std::vector<T> params;  // (table.total)
  std::vector<T> grads;   // (table.total); empty for inference-only weights
  PredictorParams<T> p, g;
};

// with_grads=false for planning-only weights. Parameters are initialized from seed (reference init).
template <class T>
PredictorWeights<T> predictor_weights_make(const PredictorConfig& c, bool with_grads, uint64_t seed);

template <class T>
struct PredictorActs {
  int64_t B = 0, Tf = 0;  // capacity: samples and frames
  bool train = false;
  bool qe_per_token = false;  // the last forward took proprio embeddings per token (predictor_forward_qe)
  std::vector<T> arena;  // every buffer below points into it
  int64_t floats = 0;    // arena size (also when sized without allocating)
  struct Slot {
    std::string name;
    int64_t floats;
  };
  std::vector<Slot> slots;  // what the arena holds, for the size report

  // inputs (train keeps copies: the caller may reuse its buffers before backward)
  T *z, *a, *q;          // (B, T, N, E), (B, T, A), (B, T, Q)
  T* xe;                 // (B·T·N, P) predictor_embed output
  T* ae;                 // (B·T, Aout) action embedding
  T* sae;                // (B·T, D) silu(ae), AdaLN input
  T* qe;                 // (B·T, Qe) proprio embedding
  T* mods;               // (depth, B·T, 6D) AdaLN modulation (train: per block; infer: one reused)
  T* pos;                // (T·S, D) sincos table
  T* x;                  // (B·L, D) residual stream (after forward: the final residual)
  T *xn, *meanf, *rstdf;  // (B·L, D), (B·L), (B·L) predictor_norm output and cache
  T* xv;                 // (B·T·N, P) visual channels of xn, predictor_proj input
  T* vis;                // (B, T, N, E) output
  T* prop;               // (B, T, N, Qe) [feature] or (B, T, D) [token]
  std::vector<BlockCache<T>> blocks;  // train: one per block; infer: one aliased set
  // backward (train only)
  T *dx, *dxn, *dxv, *dxe, *dmod, *dsae, *dae, *dqe;
  BlockGradScratch<T> gs;
};

// allocate=false only computes the sizes (floats, slots), for reports; no buffer pointer is valid then.
template <class T>
PredictorActs<T> predictor_acts_make(const PredictorConfig& c, int64_t B, int64_t T_, bool train, bool allocate = true);

// Forward for B ≤ acts.B samples of T ≤ acts.T frames (T ≥ 1). Inference (acts.train = false) keeps no caches.
// z (B, T, N, E), a (B, T, A), q (B, T, Q) (q ignored when proprio = none). Outputs in acts.vis / acts.prop.
template <class T>
void predictor_forward(MatmulCtx& mm, PredictorActs<T>& acts, const PredictorWeights<T>& w, const T* z, const T* a,
                       const T* q, int64_t B, int64_t T_);

// Forward with the proprio input given as embeddings per token, in the shape of acts.prop: qe_tok (B, T, N, Qe) for
// proprio = feature, (B, T, D) for proprio = token. The proprio encoder is skipped. Multistep rollouts and the
// planner's unroll feed back the predictor's own proprio output this way (the reference's predict_proprio mode),
// which the tiled per-frame path cannot express. For the same embeddings both entries compute the same numbers.
template <class T>
void predictor_forward_qe(MatmulCtx& mm, PredictorActs<T>& acts, const PredictorWeights<T>& w, const T* z, const T* a,
                          const T* qe_tok, int64_t B, int64_t T_);

// Raw proprio q (BT, Q) → qe_tok in the per-token layout above, exactly as predictor_forward embeds and tiles it.
template <class T>
void predictor_encode_proprio(MatmulCtx& mm, T* qe_tok, const PredictorWeights<T>& w, const T* q, int64_t BT);

// Backward of the last training forward. After predictor_forward_qe, dq receives the gradient w.r.t. qe_tok (same
// shape; no proprio-encoder gradient) and dqe_extra must be null. dvis (B, T, N, E), dprop (shape of acts.prop) may be null;
// dqe_extra (B, T, Qe): gradient reaching the proprio embedding from outside (the loss target), may be null.
// Accumulates into w.grads, and into dz (B, T, N, E), da (B, T, A), dq (B, T, Q) when non-null.
// on_ready (may be null) is called as the gradient arena becomes final, in block-major segments that tile it:
// [block_begin[depth], total) (predictor_norm, predictor_proj) after the head, then predictor_blocks.{l} for
// l = depth−1..0, then [0, block_begin[0]) (proprio encoder, predictor_embed, action_encoder) at the end —
// so the gradient all-reduce can start block by block while the backward continues (comm/grad_reduce.h).
using GradReadyFn = std::function<void(int64_t begin, int64_t end)>;
template <class T>
// weight_grads = false: input gradients only (dz, da, dq) — no weight-gradient GEMM or reduction runs (about
// half the backward's FLOPs) and w.grads may be empty; what the gradient planners need (eval/plan/unroll.h).
void predictor_backward(MatmulCtx& mm, PredictorActs<T>& acts, PredictorWeights<T>& w, const T* dvis, const T* dprop,
                        const T* dqe_extra, T* dz, T* da, T* dq, int64_t B, int64_t T_,
                        const GradReadyFn* on_ready = nullptr, bool weight_grads = true);

struct LossParts {
  double total = 0, visual = 0, proprio = 0;
};

// The one MSE of the objectives (teacher forcing here, the rollout steps in trainer/step.h): B rows of n
// contiguous values, pred row b at pred + b·ps, target row b at tgt + b·ts. Returns the mean over B·n squared
// errors; writes (overwrites) dpred (pred's layout) with the gradient of weight · mean when dpred is non-null.
template <class T>
double loss_mse_rows(const T* pred, int64_t ps, const T* tgt, int64_t ts, T* dpred, int64_t B, int64_t n, double weight);

// Teacher-forcing MSE (docs/predictor.md "Loss"): predictions at frames t < T−1 against targets at t+1.
// vis (B,T,N,E) vs z (B,T,N,E); prop vs qe (B·T, Qe). Writes (overwrites) dvis, dprop (same shapes, scaled by
// `weight`), and dqe (B·T, Qe): the gradient into the proprio target embedding (not detached). Any d* may be null.
template <class T>
LossParts predictor_loss_tf(const PredictorConfig& c, const T* vis, const T* z, const T* prop, const T* qe, T* dvis,
                            T* dprop, T* dqe, int64_t B, int64_t T_, double weight = 1.0);

// One line per arena with MiB, and the total.
std::string predictor_arena_summary(const PredictorConfig& c, int64_t param_floats, bool with_grads,
                                    bool with_adam, int64_t act_floats, const char* act_name);

}  // namespace jwm
