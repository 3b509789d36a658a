// adam.h — the Adam/AdamW elementwise update with torch 1.13's float32 arithmetic, shared by the trainer's AdamW
// (trainer/adamw.h) and the planner's Adam over actions (eval/plan/planner.cpp), which sits below the trainer.
// defines: adam_update
#pragma once
#include <cmath>
#include <cstdint>

namespace jwm {

// One step t (1-based) on n entries: p ← p·decay, then the bias-corrected Adam update; m, v (n) are the moments.
// decay = 1 − lr·wd for decoupled weight decay (AdamW), 1 for plain Adam. The gradient read is g·grad_scale in
// float: the global-norm clip folded into this pass (torch scales g in place first; the float product is the same,
// and ·1.0f is exact, so grad_scale = 1 is plain Adam bit for bit).
inline void adam_update(float* p, const float* g, float* m, float* v, int64_t n, int64_t t, double lr, double beta1,
                        double beta2, double eps, float decay, float grad_scale = 1.0f) {
  const double bc1 = 1.0 - std::pow(beta1, double(t)), bc2 = 1.0 - std::pow(beta2, double(t));
  // torch passes these Python floats to float32 tensor ops, which round them to float32
  const float step_size = float(lr / bc1), bc2_sqrt = float(std::sqrt(bc2));
  const float b1 = float(beta1), b2 = float(beta2), e = float(eps);
  const float omb1 = float(1.0 - beta1), omb2 = float(1.0 - beta2);
  // a parallel region costs more than ~10^4 updates (the small models' bias and norm vectors are 10^2)
#pragma omp parallel for simd schedule(static) if (n > (int64_t(1) << 15))
  for (int64_t i = 0; i < n; ++i) {
    const float gi = g[i] * grad_scale;
    const float pi = p[i] * decay;
    m[i] = m[i] * b1 + gi * omb1;
    v[i] = v[i] * b2 + gi * gi * omb2;
    const float denom = std::sqrt(v[i]) / bc2_sqrt + e;
    p[i] = pi - step_size * (m[i] / denom);
  }
}

}  // namespace jwm
