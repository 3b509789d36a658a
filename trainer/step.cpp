// step.cpp — the objective (teacher forcing + last-gradient-only rollout) and the distributed step.
#include "trainer/step.h"

#include <cmath>
#include <cstring>

#include "base/clock.h"
#include "base/rng.h"
#include "base/check.h"

namespace jwm {

namespace {

// dst (B, len, w) ← src (B, srcT, w) frames [from, from+len)
template <class T>
void copy_frames(T* dst, const T* src, int64_t B, int64_t srcT, int64_t from, int64_t len, int64_t w) {
  for (int64_t b = 0; b < B; ++b)
    std::memcpy(dst + b * len * w, src + (b * srcT + from) * w, sizeof(T) * std::size_t(len * w));
}

}  // namespace

template <class T>
ObjectiveWork<T> objective_make_work(const PredictorConfig& c, int64_t B, int64_t T_) {
  ObjectiveWork<T> k;
  k.cfg = c;
  k.B = B, k.Tf = T_;
  k.ptok = predictor_proprio_floats(c);
  k.acts = predictor_acts_make<T>(c, B, T_, true);
  const int64_t BT = B * T_, fr = c.N * c.encoder_dim;
  k.dvis.assign(std::size_t(BT * fr), T(0));
  k.dprop.assign(std::size_t(std::max<int64_t>(BT * k.ptok, 1)), T(0));
  k.dqe.assign(std::size_t(std::max<int64_t>(BT * c.proprio_embed_dim, 1)), T(0));
  k.qe_tok.assign(std::size_t(std::max<int64_t>(BT * k.ptok, 1)), T(0));
  k.ctx_z.assign(std::size_t(BT * fr), T(0));
  k.ctx_q.assign(k.qe_tok.size(), T(0));
  k.tf_vis.assign(std::size_t(BT * fr), T(0));
  k.tf_prop.assign(k.qe_tok.size(), T(0));
  k.win_z.assign(std::size_t(BT * fr), T(0));
  k.win_a.assign(std::size_t(BT * c.action_dim), T(0));
  k.win_q.assign(k.qe_tok.size(), T(0));
  return k;
}

template <class T>
LossReport objective_forward_backward(MatmulCtx& mm, ObjectiveWork<T>& k, PredictorWeights<T>& w, const T* z,
                                      const T* a, const T* q, int64_t B, int64_t T_, int rollout_t,
                                      const TrainObjectiveConfig& oc, const GradReadyFn* on_ready) {
  const PredictorConfig& c = w.cfg;
  const int R = oc.rollout_steps;
  JWM_CHECK(B == k.B && T_ == k.Tf, "objective: batch (B={}, T={}) differs from the buffers' (B={}, T={})", B, T_, k.B,
            k.Tf);
  JWM_CHECK(R >= 1 && R <= T_ - 1, "objective: rollout_steps {} needs 1..T−1 = {}", R, T_ - 1);
  JWM_CHECK(oc.rollout_window >= 1 && oc.rollout_window <= k.acts.Tf, "objective: rollout_window {} outside 1..{}",
            oc.rollout_window, k.acts.Tf);
  const bool all = rollout_t == kRolloutAllPrefixes;
  if (R > 1 && !all)
    JWM_CHECK(rollout_t >= 0 && rollout_t <= T_ - R - 1, "objective: rollout prefix t={} outside 0..T−R−1 = {}",
              rollout_t, T_ - R - 1);
  const bool prop = c.proprio != ProprioMode::none;
  const int64_t N = c.N, E = c.encoder_dim, fr = N * E, A = c.action_dim, pt = k.ptok;
  auto& acts = k.acts;
  LossReport rep;
  rep.rollout_t = R > 1 ? rollout_t : -1;

  // ---- teacher forcing, weight 1/(R+1)
  double t0 = now_s();
  predictor_forward(mm, acts, w, z, a, q, B, T_);
  const LossParts tf = predictor_loss_tf<T>(c, acts.vis, z, acts.prop, acts.qe, k.dvis.data(),
                                            prop ? k.dprop.data() : nullptr, prop ? k.dqe.data() : nullptr, B, T_,
                                            1.0 / (R + 1));
  rep.tf_visual = tf.visual, rep.tf_proprio = tf.proprio, rep.total = tf.total;
  if (R > 1) {  // the TF predictions (detached) end every prefix's context; the rollouts overwrite acts
    if (prop) predictor_encode_proprio(mm, k.qe_tok.data(), w, q, B * T_);
    std::memcpy(k.tf_vis.data(), acts.vis, sizeof(T) * std::size_t(B * T_ * fr));
    if (prop) std::memcpy(k.tf_prop.data(), acts.prop, sizeof(T) * std::size_t(B * T_ * pt));
  }
  double t1 = now_s();
  rep.forward_s += t1 - t0;
  predictor_backward(mm, acts, w, k.dvis.data(), prop ? k.dprop.data() : nullptr, prop ? k.dqe.data() : nullptr,
                     (T*)nullptr, (T*)nullptr, (T*)nullptr, B, T_, R == 1 ? on_ready : nullptr);
  rep.backward_s += now_s() - t1;

  // ---- per prefix t (one, or all 0..T−R−1: P of them), rollout steps h = 0..R−2, weight 1/(R·P) each,
  // gradient through the last call only
  const int P = R > 1 && all ? int(T_) - R : 1;
  if (R > 1) rep.roll_visual.assign(std::size_t(R - 1), 0.0), rep.roll_proprio.assign(std::size_t(R - 1), 0.0);
  for (int p = 0; p < P && R > 1; ++p) {
    const int64_t t = all ? p : rollout_t;
    // rollout context, detached: frames 0..t from the data, frame t+1 = the TF prediction of it
    for (int64_t b = 0; b < B; ++b) {
      std::memcpy(k.ctx_z.data() + b * T_ * fr, z + b * T_ * fr, sizeof(T) * std::size_t((t + 1) * fr));
      std::memcpy(k.ctx_z.data() + (b * T_ + t + 1) * fr, k.tf_vis.data() + (b * T_ + t) * fr,
                  sizeof(T) * std::size_t(fr));
      if (prop) {
        std::memcpy(k.ctx_q.data() + b * T_ * pt, k.qe_tok.data() + b * T_ * pt, sizeof(T) * std::size_t((t + 1) * pt));
        std::memcpy(k.ctx_q.data() + (b * T_ + t + 1) * pt, k.tf_prop.data() + (b * T_ + t) * pt,
                    sizeof(T) * std::size_t(pt));
      }
    }
    for (int h = 0; h + 2 <= R; ++h) {
      t0 = now_s();
      const int64_t e = t + 1 + h;  // last context frame; its output predicts frame e+1
      const int64_t s = std::max<int64_t>(0, e + 1 - oc.rollout_window), Tw = e - s + 1;
      copy_frames(k.win_z.data(), k.ctx_z.data(), B, T_, s, Tw, fr);
      copy_frames(k.win_a.data(), a, B, T_, s, Tw, A);
      if (prop) copy_frames(k.win_q.data(), k.ctx_q.data(), B, T_, s, Tw, pt);
      if (prop) predictor_forward_qe(mm, acts, w, k.win_z.data(), k.win_a.data(), k.win_q.data(), B, Tw);
      else predictor_forward(mm, acts, w, k.win_z.data(), k.win_a.data(), (const T*)nullptr, B, Tw);
      const double wgt = 1.0 / (R * P);
      std::fill(k.dvis.begin(), k.dvis.begin() + B * Tw * fr, T(0));
      // the last frame of each sample: vis (B, Tw, N, E) row b·Tw + Tw−1 against z frame e+1
      const double lv = loss_mse_rows(acts.vis + (Tw - 1) * fr, Tw * fr, z + (e + 1) * fr, T_ * fr,
                                      k.dvis.data() + (Tw - 1) * fr, B, fr, wgt);
      double lp = 0;
      if (prop) {
        std::fill(k.dprop.begin(), k.dprop.begin() + B * Tw * pt, T(0));
        lp = loss_mse_rows(acts.prop + (Tw - 1) * pt, Tw * pt, k.qe_tok.data() + (e + 1) * pt, T_ * pt,
                           k.dprop.data() + (Tw - 1) * pt, B, pt, wgt);
      }
      rep.roll_visual[std::size_t(h)] += lv / P;  // unweighted, averaged over the prefixes
      rep.roll_proprio[std::size_t(h)] += lp / P;
      rep.total += wgt * (lv + lp);
      if (h + 2 < R)  // feed the prediction back (detached) for the next step
        for (int64_t b = 0; b < B; ++b) {
          std::memcpy(k.ctx_z.data() + (b * T_ + e + 1) * fr, acts.vis + (b * Tw + Tw - 1) * fr,
                      sizeof(T) * std::size_t(fr));
          if (prop)
            std::memcpy(k.ctx_q.data() + (b * T_ + e + 1) * pt, acts.prop + (b * Tw + Tw - 1) * pt,
                        sizeof(T) * std::size_t(pt));
        }
      t1 = now_s();
      rep.forward_s += t1 - t0;
      predictor_backward(mm, acts, w, k.dvis.data(), prop ? k.dprop.data() : nullptr, (const T*)nullptr, (T*)nullptr,
                         (T*)nullptr, (T*)nullptr, B, Tw, h + 2 == R && p + 1 == P ? on_ready : nullptr);
      rep.backward_s += now_s() - t1;
    }
  }
  return rep;
}

int rollout_prefix_draw(const TrainingConfig& tc, int64_t T_, int64_t step) {
  if (tc.rollout_steps <= 1 || tc.rollout_prefixes == RolloutPrefixes::first) return 0;
  if (tc.rollout_prefixes == RolloutPrefixes::all) return kRolloutAllPrefixes;
  uint64_t st = rng_key(tc.seed, 0x524f4c4cULL /* "ROLL" */, uint64_t(step));
  return int(rng_uniform_below(st, uint64_t(T_ - tc.rollout_steps)));
}

// ---- the distributed step -------------------------------------------------------------------------------

TrainStep::TrainStep(const Comm& comm, const RunConfig& rc, PredictorWeights<float>& w, int64_t local_batch)
    : comm_(comm),
      rc_(rc),
      w_(w),
      mm_(rc.training.precision),
      wk_(objective_make_work<float>(w.cfg, local_batch, rc.data.train.frames)),
      opt_(adamw_init(w.table)),
      red_(comm, w.grads.data(), w.table.total, rc.training.reduce_chunk,
           rc.training.reduce_progress) {
  // progress between the backward's GEMMs, not only between its blocks: a 1 MiB chunk needs several rounds
  if (red_.mode() == ReduceProgress::calls) mm_.after_call = [this] { red_.progress(); };
}

StepResult TrainStep::run(const Batch& b, int64_t global_step, int64_t total_steps, int rollout_t) {
  const double t_start = now_s();
  const auto& c = w_.cfg;
  JWM_CHECK(b.B == wk_.B && b.T == wk_.Tf && b.N == c.N && b.E == c.encoder_dim && b.A == c.action_dim,
            "training step: batch (B={}, T={}, N={}, E={}, A={}) does not match the run (B={}, T={}, N={}, E={}, A={})",
            b.B, b.T, b.N, b.E, b.A, wk_.B, wk_.Tf, c.N, c.encoder_dim, c.action_dim);
  StepResult res;
  std::memset(w_.grads.data(), 0, w_.grads.size() * sizeof(float));
  const TrainObjectiveConfig oc{rc_.training.rollout_steps, rc_.training.rollout_window};
  const int t = rollout_t != -1 ? rollout_t : rollout_prefix_draw(rc_.training, b.T, global_step);
  const GradReadyFn ready = [this](int64_t begin, int64_t end) { red_.ready(begin, end); };
  LossReport rep = objective_forward_backward(mm_, wk_, w_, b.z.data(), b.a.data(), b.q.data(), b.B, int64_t(b.T), t,
                                              oc, &ready);
  res.times.forward = rep.forward_s;
  res.times.backward = rep.backward_s;
  res.times.backward_end_clock = now_s();
  const GradReduceStats rs = red_.finish();
  res.times.allreduce_wait = rs.wait_seconds;
  res.times.allreduce_progress = rs.progress_seconds;
  res.times.allreduce_done_early = rs.chunks_done_before_finish;

  // losses averaged over ranks (each rank's loss is the mean over its equal share of the global batch)
  std::vector<double> parts{rep.total, rep.tf_visual, rep.tf_proprio};
  parts.insert(parts.end(), rep.roll_visual.begin(), rep.roll_visual.end());
  parts.insert(parts.end(), rep.roll_proprio.begin(), rep.roll_proprio.end());
  comm_.allreduce_sum(parts.data(), parts.size());
  for (auto& p : parts) p /= comm_.size();
  const size_t nr = rep.roll_visual.size();
  rep.total = parts[0], rep.tf_visual = parts[1], rep.tf_proprio = parts[2];
  for (size_t i = 0; i < nr; ++i) rep.roll_visual[i] = parts[3 + i], rep.roll_proprio[i] = parts[3 + nr + i];
  res.loss = rep;

  const double t_opt = now_s();
  JWM_CHECK(std::isfinite(rep.total), "step {}: loss is not finite ({}; teacher-forcing visual {}, proprio {}); "
            "parameters left as after step {}", global_step, rep.total, rep.tf_visual, rep.tf_proprio, global_step - 1);
  res.grad_norm = grad_global_norm(w_.grads.data(), w_.table.total);
  if (!std::isfinite(res.grad_norm))
    for (const auto& e : w_.table.entries)
      for (int64_t i = 0; i < e.numel; ++i)
        JWM_CHECK(std::isfinite(w_.grads[std::size_t(e.offset + i)]),
                  "step {}: gradient of '{}' is not finite (element {} = {}); parameters left as after step {}",
                  global_step, e.name, i, w_.grads[std::size_t(e.offset + i)], global_step - 1);
  // the clip is folded into the AdamW pass: one read of the gradient arena for the norm, one for the update
  const float clip = rc_.optim.clip_grad > 0 ? grad_clip_coef(res.grad_norm, rc_.optim.clip_grad) : 1.0f;
  OptimConfig o = rc_.optim;
  optim_resolve_lr(o);
  const int64_t ipe = total_steps / std::max<int64_t>(1, o.epochs);  // train_run: total_steps = epochs · ipe
  res.lr = warmup_cosine_lr_schedule(global_step + 1, int64_t(o.warmup * double(ipe)), total_steps, o.start_lr, o.lr,
                                     o.final_lr);
  res.wd = cosine_wd_schedule(global_step + 1, total_steps, o.weight_decay, o.final_weight_decay);
  adamw_step(w_.params.data(), w_.grads.data(), opt_, w_.table, AdamWConfig{o.beta1, o.beta2, o.eps}, res.lr, res.wd,
             clip);
  res.times.optimizer = now_s() - t_opt;
  res.times.total = now_s() - t_start;
  return res;
}

#define JWM_OBJ_INSTANTIATE(T)                                                                                       \
  template ObjectiveWork<T> objective_make_work<T>(const PredictorConfig&, int64_t, int64_t);                      \
  template LossReport objective_forward_backward<T>(MatmulCtx&, ObjectiveWork<T>&, PredictorWeights<T>&, const T*, \
                                                    const T*, const T*, int64_t, int64_t, int,                      \
                                                    const TrainObjectiveConfig&, const GradReadyFn*);
JWM_OBJ_INSTANTIATE(float)
JWM_OBJ_INSTANTIATE(double)

}  // namespace jwm
