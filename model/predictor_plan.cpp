// predictor_plan.cpp — chunked planning-shape inference (Note [Planning chunks]).
#include "model/predictor_plan.h"

#include <algorithm>
#include <cmath>
#include <cstring>

#include "base/check.h"

namespace jwm {

int64_t plan_chunk_default(const PredictorConfig& c, int64_t K, int64_t T_, int64_t cache_bytes) {
  const int64_t per_candidate = T_ * c.S * (5 * c.D + c.F) * int64_t(sizeof(float));
  return std::clamp<int64_t>(cache_bytes / std::max<int64_t>(per_candidate, 1), 1, K);
}

int64_t plan_chunk_choose(const PredictorConfig& c, int64_t K, int64_t T_, double memory_mb) {
  JWM_CHECK(K >= 1 && T_ >= 1, "planning chunk: {} candidates of {} frames, expected at least 1 of each", K, T_);
  JWM_CHECK(std::isfinite(memory_mb) && memory_mb > 0, "planning memory budget {} MB: expected a positive number",
            memory_mb);
  const double budget = memory_mb * 1024.0 * 1024.0;  // bytes
  auto bytes = [&](int64_t B) {
    return double(predictor_acts_make<float>(c, B, T_, false, /*allocate=*/false).floats) * double(sizeof(float));
  };
  JWM_CHECK(bytes(1) <= budget,
            "planning memory budget (eval.memory_mb) {} MB is below one candidate's inference activations "
            "({} bytes for {} frames)", memory_mb, int64_t(bytes(1)), T_);
  int64_t lo = 1, hi = plan_chunk_default(c, K, T_);  // the cache rule is the upper end
  while (lo < hi) {  // largest chunk ≤ the cache rule whose activations fit the budget
    const int64_t mid = (lo + hi + 1) / 2;
    if (bytes(mid) <= budget) lo = mid;
    else hi = mid - 1;
  }
  return lo;
}

template <class T>
PlanForward<T> plan_forward_make(const PredictorConfig& c, int64_t K, int64_t T_, int64_t chunk) {
  JWM_CHECK(K >= 1, "planning forward: {} candidates, expected at least 1", K);
  JWM_CHECK(chunk >= 0, "planning forward: chunk {} candidates, expected >= 1 (or 0 for the default)", chunk);
  PlanForward<T> pf;
  pf.K = K, pf.Tf = T_;
  pf.chunk = chunk == 0 ? plan_chunk_choose(c, K, T_) : std::min(chunk, K);
  pf.acts = predictor_acts_make<T>(c, pf.chunk, T_, false);
  return pf;
}

template <class T>
void plan_forward_run(MatmulCtx& mm, PlanForward<T>& pf, const PredictorWeights<T>& w, const T* z, const T* a,
                      const T* q, int64_t K, T* vis, T* prop) {
  const PredictorConfig& c = w.cfg;
  JWM_CHECK(K >= 1 && K <= pf.K, "planning forward: {} candidates, sized for 1..{}", K, pf.K);
  const int64_t T_ = pf.Tf, zs = T_ * c.N * c.encoder_dim, as = T_ * c.action_dim, qs = T_ * c.proprio_dim;
  const int64_t ps = T_ * predictor_proprio_floats(c);
  for (int64_t k0 = 0; k0 < K; k0 += pf.chunk) {
    const int64_t n = std::min(pf.chunk, K - k0);
    predictor_forward(mm, pf.acts, w, z + k0 * zs, a + k0 * as, c.proprio != ProprioMode::none ? q + k0 * qs : q, n, T_);
    std::memcpy(vis + k0 * zs, pf.acts.vis, sizeof(T) * std::size_t(n * zs));
    if (prop && ps) std::memcpy(prop + k0 * ps, pf.acts.prop, sizeof(T) * std::size_t(n * ps));
  }
}

template PlanForward<float> plan_forward_make<float>(const PredictorConfig&, int64_t, int64_t, int64_t);
template PlanForward<double> plan_forward_make<double>(const PredictorConfig&, int64_t, int64_t, int64_t);
template void plan_forward_run<float>(MatmulCtx&, PlanForward<float>&, const PredictorWeights<float>&, const float*,
                                      const float*, const float*, int64_t, float*, float*);
template void plan_forward_run<double>(MatmulCtx&, PlanForward<double>&, const PredictorWeights<double>&,
                                       const double*, const double*, const double*, int64_t, double*, double*);

}  // namespace jwm
