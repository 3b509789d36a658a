// adamw.h — AdamW over the flat parameter arena (torch.optim.AdamW semantics), global-norm gradient clipping,
// and the reference schedules (warmup-cosine LR, constant in the paper's configs; cosine weight decay).
// defines: AdamWConfig, AdamWState, adamw_init, adamw_step, grad_global_norm, grad_clip_global_norm,
//          warmup_cosine_lr_schedule, cosine_wd_schedule
//
// Order inside one training step (jepa-wms-code.md §3.4–3.5, what tests/reference/gen_train_golden.py checks):
// the averaged gradient is clipped to global L2 norm 1.0, the WD schedule is stepped (its counter is
// incremented BEFORE evaluating, so optimizer step k uses wd(k)), then adamw_step.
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
  int64_t step = 0;         // optimizer steps taken (torch's state['step'])
};

AdamWState adamw_init(const ParamTable& t);

// One step on every table entry: decoupled weight decay p ← p·(1 − lr·wd) on entries with decay=true (the
// others are torch's weight_decay=0 group), then the bias-corrected Adam update, written as torch 1.13's
// _single_tensor_adamw: denom = sqrt(v)/sqrt(1−β2^k) + eps; p −= lr/(1−β1^k) · m/denom.
// grad_scale: the gradient is read as g·grad_scale (the clip coefficient of grad_clip_coef, folded into this one
// pass over the arena instead of a separate in-place scaling; the result is the same bits).
void adamw_step(float* params, const float* grads, AdamWState& s, const ParamTable& t, const AdamWConfig& c, double lr,
                double wd, float grad_scale = 1.0f);

// Global L2 norm, accumulated in double, in a fixed order for any thread count: blocks of kNormBlock values, each
// summed in 8 interleaved lanes, the block sums added in block order (so the norm — and the clip that uses it — is
// the same whatever OMP_NUM_THREADS is).
double grad_global_norm(const float* g, int64_t n);
// What clip_grad_norm_ multiplies g by: max_norm/(norm + 1e-6) rounded to float if that is below 1, else 1.
float grad_clip_coef(double norm, double max_norm);
// torch.nn.utils.clip_grad_norm_: g ·= min(1, max_norm/(norm + 1e-6)); returns the norm before clipping.
double grad_clip_global_norm(float* g, int64_t n, double max_norm);

// WarmupCosineSchedule, stepped before every optimizer step (so step k ≥ 1 for the k-th): linear from start_lr to
// ref_lr for step < warmup_steps, then final + (ref − final)·½(1 + cos(π·(step − warmup)/(T_max − warmup))),
// never below final_lr.
double warmup_cosine_lr_schedule(int64_t step, int64_t warmup_steps, int64_t t_max, double start_lr, double ref_lr,
                                 double final_lr);

// CosineWDSchedule: wd(step) = final + (ref − final)·½(1 + cos(π·step/T_max)), clamped at final.
double cosine_wd_schedule(int64_t step, int64_t t_max, double ref_wd, double final_wd);

}  // namespace jwm
