// predictor_plan.h — planning-shape inference: K candidates (CEM: 300) × a window of ≤ 2 frames, run through
// predictor_forward in chunks of candidates whose activations stay cache-resident.
// defines: PlanForward, plan_forward_make, plan_forward_run, plan_chunk_default, plan_chunk_choose, kPlanMemoryMb
//
// Note [Planning chunks]: one forward of all K candidates streams (K·T·S, 3D) and (K·T·S, F) activations through
// DRAM between every layer (at the paper's shapes K = 300, T = 2: 0.7 GB and 1 GB); chunks of a few candidates
// keep a layer's input and output in L2/L3, and every chunk reuses the same activation arena and oneDNN
// primitives. Chunks are computed in order by the same threads, so the outputs equal one forward of all K
// candidates up to the matmul's blocking (and are identical for a fixed thread count and chunk).
#pragma once
#include <cstdint>

#include "model/predictor.h"

namespace jwm {

template <class T>
struct PlanForward {
  int64_t K = 0, Tf = 0, chunk = 0;  // candidates, frames, candidates per chunk
  PredictorActs<T> acts;             // inference activations for `chunk` candidates
};

// The chunk chosen when none is given: the largest candidate count whose per-block working set
// (residual, qkv, MLP hidden: chunk·T·S·(5D + F) floats) fits `cache_bytes`, at least 1 and at most K.
// Default 16 MiB, a rank's share of an EPYC L3: measured at the CPU-scale plan shape (docs/performance.md),
// chunks of 16 candidates beat both 1–4 (small matmuls, per-call overhead) and 64–300 (DRAM-bound layers).
int64_t plan_chunk_default(const PredictorConfig& c, int64_t K, int64_t T_, int64_t cache_bytes = int64_t(16) << 20);

// Note [One chunk rule]: every planning forward — `jwm eval`'s unroll (eval/plan/unroll.h), `jwm bench planner`,
// `jwm bench predictor`'s plan cases and `jwm model-info` — takes its candidates per chunk from plan_chunk_choose:
// the cache rule of plan_chunk_default, capped by the memory budget (the largest chunk whose inference activations
// (chunk, T) fit memory_mb). A budget below one candidate's activations is an error naming the bytes, not a chunk
// of 1 that silently overruns it.
constexpr double kPlanMemoryMb = 2048;  // eval.memory_mb's default: planning activations per rank
int64_t plan_chunk_choose(const PredictorConfig& c, int64_t K, int64_t T_, double memory_mb = kPlanMemoryMb);

// chunk = 0: plan_chunk_choose with the default budget. K ≥ 1, 1 ≤ T ≤ frames.
template <class T>
PlanForward<T> plan_forward_make(const PredictorConfig& c, int64_t K, int64_t T_, int64_t chunk = 0);

// z (K, T, N, E), a (K, T, A), q (K, T, Q) → vis (K, T, N, E) and prop (K, T, N, Qe) [feature] / (K, T, D) [token]
// (prop may be null, and is ignored when proprio = none). K ≤ pf.K.
template <class T>
void plan_forward_run(MatmulCtx& mm, PlanForward<T>& pf, const PredictorWeights<T>& w, const T* z, const T* a,
                      const T* q, int64_t K, T* vis, T* prop);

}  // namespace jwm
