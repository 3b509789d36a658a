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
                double wd, float grad_scale) {
  s.step += 1;
  for (const auto& e : t.entries) {
    const float decay = e.decay ? float(1.0 - lr * wd) : 1.0f;
    adam_update(params + e.offset, grads + e.offset, s.m.data() + e.offset, s.v.data() + e.offset, e.numel, s.step,
                lr, c.beta1, c.beta2, c.eps, decay, grad_scale);
  }
}

namespace {
constexpr int64_t kNormBlock = 8192;

// Σ x² over one block in 8 interleaved double lanes (vectorizes without reassociation: the order is written out).
double sumsq_block(const float* g, int64_t n) {
  double lane[8] = {0, 0, 0, 0, 0, 0, 0, 0};
  int64_t i = 0;
  for (; i + 8 <= n; i += 8)
    for (int l = 0; l < 8; ++l) lane[l] += double(g[i + l]) * double(g[i + l]);
  for (; i < n; ++i) lane[i % 8] += double(g[i]) * double(g[i]);
  return ((lane[0] + lane[1]) + (lane[2] + lane[3])) + ((lane[4] + lane[5]) + (lane[6] + lane[7]));
}
}  // namespace

double grad_global_norm(const float* g, int64_t n) {
  const int64_t nb = (n + kNormBlock - 1) / kNormBlock;
  std::vector<double> part(std::size_t(std::max<int64_t>(nb, 1)), 0.0);  // (nb) block sums
#pragma omp parallel for schedule(static) if (nb > 8)
  for (int64_t b = 0; b < nb; ++b)
    part[std::size_t(b)] = sumsq_block(g + b * kNormBlock, std::min(kNormBlock, n - b * kNormBlock));
  double s = 0;
  for (int64_t b = 0; b < nb; ++b) s += part[std::size_t(b)];
  return std::sqrt(s);
}

float grad_clip_coef(double norm, double max_norm) {
  const double coef = max_norm / (norm + 1e-6);  // torch adds 1e-6 the same way
  return coef < 1.0 ? float(coef) : 1.0f;
}

double grad_clip_global_norm(float* g, int64_t n, double max_norm) {
  const double norm = grad_global_norm(g, n);
  const float cf = grad_clip_coef(norm, max_norm);
  if (cf != 1.0f) {
#pragma omp parallel for simd schedule(static) if (n > (int64_t(1) << 15))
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
