// unroll.h — the planning unroll of the predictor (EncPredWM.unroll) as a pair of free functions: the autoregressive
// forward over a sliding window of W^p frames that feeds back the predicted visual tokens and per-token proprio
// embeddings, and its backward to the actions (for the gradient planners).
// defines: UnrollScratch, predictor_unroll_forward, predictor_unroll_backward, PlanUnroll, plan_unroll_make,
//          plan_unroll_run
//
// Frame f of a sequence is paired with action f (the action chunk executed after it), as in training. Step h
// (0 ≤ h < L) runs the predictor on frames [h+1−T, h] with T = min(W^p, h+1) and appends its last output as frame
// h+1; RoPE time positions restart at 0 in every window (Q5), so a step sees exactly a training-shaped input.
#pragma once
#include <cstdint>
#include <vector>

#include "model/matmul.h"
#include "model/predictor.h"

namespace jwm {

template <class T>
struct UnrollScratch {
  std::vector<T> zin, qin, ain;      // one window: (B, W, N·E), (B, W, Pq), (B, W, A)
  std::vector<T> dvis, dprop, dz, dq, da;  // backward, B = 1
};

// seq_v (B, L+1, N·E), seq_p (B, L+1, Pq): frame 0 holds the context on entry, frames 1..L are written.
// actions (B, L, A). acts: inference or training activations with capacity ≥ (B, min(W, L)).
template <class T>
void predictor_unroll_forward(MatmulCtx& mm, PredictorActs<T>& acts, const PredictorWeights<T>& w, T* seq_v, T* seq_p,
                              const T* actions, int64_t B, int64_t L, int64_t W, UnrollScratch<T>& s);

// One sequence (B = 1) after predictor_unroll_forward filled seq_v/seq_p. dseq_v (L+1, N·E), dseq_p (L+1, Pq): on
// entry the cost's gradient w.r.t. each frame; on exit also the gradient that flowed back through later steps.
// da (L, A) receives (+=) d cost / d actions. Each step's training activations are recomputed just before its
// backward (acts: training activations, capacity ≥ (1, W)), so memory does not grow with L. No weight gradient
// is formed (predictor_backward with weight_grads = false): w.grads may be empty.
template <class T>
void predictor_unroll_backward(MatmulCtx& mm, PredictorActs<T>& acts, PredictorWeights<T>& w, const T* seq_v,
                               const T* seq_p, const T* actions, int64_t L, int64_t W, T* dseq_v, T* dseq_p, T* da,
                               UnrollScratch<T>& s);

// The planners' batched unroll (what `jwm eval` and `jwm bench planner` run for every candidate batch): S candidates
// from one context frame, in chunks of plan_chunk_choose (Note [One chunk rule], model/predictor_plan.h). Every
// buffer is sized once, at plan_unroll_make, for up to S_max candidates; a run never allocates.
struct PlanUnroll {
  int64_t S_max = 0, L_max = 0, W = 0, chunk = 0;
  PredictorActs<float> acts;        // inference activations for (chunk, min(W, L_max))
  std::vector<float> seq_v, seq_p;  // (chunk, L_max+1, N·E), (chunk, L_max+1, Pq)
  UnrollScratch<float> s;
};

// memory_mb: the planning-activation budget (eval.memory_mb). L_max: the horizon, W: W^p.
PlanUnroll plan_unroll_make(const PredictorConfig& c, int64_t S_max, int64_t L_max, int64_t W, double memory_mb);

// ctx_v (N·E), ctx_p (Pq): the context frame, as the predictor sees it (standardized features). actions (S, L, A).
// vis (S, Lo, N·E), prop (S, Lo, Pq) with Lo = last_only ? 1 : L: predicted frames 1..L (or only L).
// S ≤ S_max, L ≤ L_max.
void plan_unroll_run(MatmulCtx& mm, PlanUnroll& pu, const PredictorWeights<float>& w, const float* ctx_v,
                     const float* ctx_p, const float* actions, int64_t S, int64_t L, bool last_only, float* vis,
                     float* prop);

}  // namespace jwm
