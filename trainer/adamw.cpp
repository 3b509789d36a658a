// adamw.cpp — AdamW and clipping over flat arenas (Note [Flat arenas]).
#include "trainer/adamw.h"

#include "base/adam.h"

#include <algorithm>
#include <cmath>

namespace jwm {

AdamWState adamw_init(const ParamTable& t) {
  AdamWState s;
  s.m.assign(std::size_t(t.total), 0.0f);
  s.v.assign(std::size_t(t.total), 0.0f);
  return s;
}

void adamw_step(float* params, const float* grads, AdamWState& s, const ParamTable& t, const AdamWConfig& c, double lr,
                double wd) {
  s.step += 1;
  for (const auto& e : t.entries) {
    const float decay = e.decay ? float(1.0 - lr * wd) : 1.0f;
    adam_update(params + e.offset, grads + e.offset, s.m.data() + e.offset, s.v.data() + e.offset, e.numel, s.step,
                lr, c.beta1, c.beta2, c.eps, decay);
  }
}

double grad_global_norm(const float* g, int64_t n) {
  double s = 0;
#pragma omp parallel for reduction(+ : s) schedule(static)
  for (int64_t i = 0; i < n; ++i) s += double(g[i]) * double(g[i]);
  return std::sqrt(s);
}

double grad_clip_global_norm(float* g, int64_t n, double max_norm) {
  const double norm = grad_global_norm(g, n);
  const double coef = max_norm / (norm + 1e-6);  // torch adds 1e-6 the same way
  if (coef < 1.0) {
    const float cf = float(coef);
#pragma omp parallel for simd schedule(static)
    for (int64_t i = 0; i < n; ++i) g[i] *= cf;
  }
  return norm;
}

double warmup_cosine_lr_schedule(int64_t step, int64_t warmup_steps, int64_t t_max, double start_lr, double ref_lr,
                                 double final_lr) {
  if (step < warmup_steps) return start_lr + double(step) / double(std::max<int64_t>(1, warmup_steps)) * (ref_lr - start_lr);
  const double progress = double(step - warmup_steps) / double(std::max<int64_t>(1, t_max - warmup_steps));
  return std::max(final_lr, final_lr + (ref_lr - final_lr) * 0.5 * (1.0 + std::cos(M_PI * progress)));
}

double cosine_wd_schedule(int64_t step, int64_t t_max, double ref_wd, double final_wd) {
  if (t_max <= 0) return ref_wd;
  const double progress = double(step) / double(t_max);
  double wd = final_wd + (ref_wd - final_wd) * 0.5 * (1.0 + std::cos(M_PI * progress));
  // the reference's schedule clamps toward the final value whichever side it lies on
  if (final_wd <= ref_wd) wd = std::max(final_wd, wd);
  else wd = std::min(final_wd, wd);
  return wd;
}

}  // namespace jwm
