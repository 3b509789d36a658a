// adamw.h — AdamW over the flat parameter arena (torch.optim.AdamW semantics), global-norm gradient clipping,
// and the reference schedules (constant LR, cosine weight decay).
// defines: AdamWConfig, AdamWState, adamw_init, adamw_step, grad_global_norm, grad_clip_global_norm,
//          cosine_wd_schedule
#pragma once
#include <cstdint>
#include <vector>

#include "model/params.h"

namespace jwm {

struct AdamWConfig {
  double beta1 = 0.9, beta2 = 0.999, eps = 1e-8;
};

struct AdamWState {
  std::vector<float> m, v;  // (table.total) each, same layout as the parameters
  int64_t step = 0;
};

AdamWState adamw_init(const ParamTable& t);

// One step on every table entry: decoupled weight decay p ← p·(1 − lr·wd) on entries with decay=true, then the
// bias-corrected Adam update (https://pytorch.org/docs/stable/generated/torch.optim.AdamW.html).
void adamw_step(float* params, const float* grads, AdamWState& s, const ParamTable& t, const AdamWConfig& c, double lr,
                double wd);

double grad_global_norm(const float* g, int64_t n);
// Scales g so its global L2 norm is at most max_norm (torch.nn.utils.clip_grad_norm_); returns the norm before.
double grad_clip_global_norm(float* g, int64_t n, double max_norm);

// CosineWDSchedule: wd(step) = final + (ref − final)·½(1 + cos(π·step/T_max)), clamped at final.
double cosine_wd_schedule(int64_t step, int64_t t_max, double ref_wd, double final_wd);

}  // namespace jwm
