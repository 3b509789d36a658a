// validate.cpp — open-loop validation rollouts, noisy-action variant and the copy-last-frame baseline.
#include "trainer/validate.h"

#include <cmath>
#include <cstring>

#include "base/rng.h"
#include "base/check.h"

namespace jwm {

ValidationWork validation_make_work(const PredictorConfig& c, int64_t B, int64_t Tv, int64_t Wt) {
  ValidationWork k;
  k.acts = predictor_acts_make<float>(c, B, Wt, false);
  const int64_t pt = std::max<int64_t>(predictor_proprio_floats(c), 1), fr = c.N * c.encoder_dim;
  k.qe_tok.resize(std::size_t(B * Tv * pt));
  k.ctx_z.resize(std::size_t(B * Tv * fr));
  k.ctx_q.resize(std::size_t(B * Tv * pt));
  k.a_used.resize(std::size_t(B * Tv * c.action_dim));
  k.win_z.resize(std::size_t(B * Wt * fr));
  k.win_a.resize(std::size_t(B * Wt * c.action_dim));
  k.win_q.resize(std::size_t(B * Wt * pt));
  return k;
}

ValReport validate_rollout(const Comm& comm, MatmulCtx& mm, ValidationWork& k, const PredictorWeights<float>& w,
                           const Batch& vb, const TrainingConfig& tc, uint64_t noise_key) {
  const PredictorConfig& c = w.cfg;
  const int64_t B = vb.B, Tv = vb.T, K = tc.val_steps, Wt = tc.rollout_window, fr = c.N * c.encoder_dim,
                A = c.action_dim, pt = predictor_proprio_floats(c);
  JWM_CHECK(Tv >= K + 1, "validation: {} frames cannot give {} unroll steps", Tv, K);
  JWM_CHECK(B <= k.acts.B, "validation: batch {} exceeds the buffers' {}", B, k.acts.B);
  const bool prop = c.proprio != ProprioMode::none;
  if (prop) predictor_encode_proprio(mm, k.qe_tok.data(), w, vb.q.data(), B * Tv);
  // sums: [l1, l2, noisy l1, noisy l2, copy l1, copy l2] × K, then the sample count
  std::vector<double> sums(std::size_t(6 * K + 1), 0.0);
  for (int noisy = 0; noisy < 2; ++noisy) {
    std::memcpy(k.a_used.data(), vb.a.data(), sizeof(float) * std::size_t(B * Tv * A));
    if (noisy)
      for (int64_t b = 0; b < B; ++b) {
        uint64_t st = rng_key(noise_key, uint64_t(vb.refs[std::size_t(b)].episode), uint64_t(vb.refs[std::size_t(b)].start));
        for (int64_t i = 0; i < Tv * A; ++i) k.a_used[std::size_t(b * Tv * A + i)] = float(tc.val_action_noise * rng_normal(st));
      }
    for (int64_t t = 0; t + K < Tv; ++t) {
      std::memcpy(k.ctx_z.data(), vb.z.data(), sizeof(float) * k.ctx_z.size());
      if (prop) std::memcpy(k.ctx_q.data(), k.qe_tok.data(), sizeof(float) * std::size_t(B * Tv * pt));
      for (int64_t j = 0; j < K; ++j) {
        const int64_t e = t + j, s = std::max<int64_t>(0, e + 1 - Wt), Tw = e - s + 1;
        for (int64_t b = 0; b < B; ++b) {
          std::memcpy(k.win_z.data() + b * Tw * fr, k.ctx_z.data() + (b * Tv + s) * fr, sizeof(float) * std::size_t(Tw * fr));
          std::memcpy(k.win_a.data() + b * Tw * A, k.a_used.data() + (b * Tv + s) * A, sizeof(float) * std::size_t(Tw * A));
          if (prop)
            std::memcpy(k.win_q.data() + b * Tw * pt, k.ctx_q.data() + (b * Tv + s) * pt, sizeof(float) * std::size_t(Tw * pt));
        }
        if (prop) predictor_forward_qe(mm, k.acts, w, k.win_z.data(), k.win_a.data(), k.win_q.data(), B, Tw);
        else predictor_forward(mm, k.acts, w, k.win_z.data(), k.win_a.data(), (const float*)nullptr, B, Tw);
        double l1 = 0, l2 = 0, c1 = 0, c2 = 0;
        for (int64_t b = 0; b < B; ++b) {
          const float* p = k.acts.vis + (b * Tw + Tw - 1) * fr;
          const float* tgt = vb.z.data() + (b * Tv + e + 1) * fr;
          const float* last = vb.z.data() + (b * Tv + t) * fr;
          for (int64_t i = 0; i < fr; ++i) {
            const double d = double(p[i]) - double(tgt[i]), dc = double(last[i]) - double(tgt[i]);
            l1 += std::fabs(d), l2 += d * d, c1 += std::fabs(dc), c2 += dc * dc;
          }
          // feed the prediction back (the ground truth of frame e+1 is never seen by the model)
          std::memcpy(k.ctx_z.data() + (b * Tv + e + 1) * fr, p, sizeof(float) * std::size_t(fr));
          if (prop)
            std::memcpy(k.ctx_q.data() + (b * Tv + e + 1) * pt, k.acts.prop + (b * Tw + Tw - 1) * pt,
                        sizeof(float) * std::size_t(pt));
        }
        sums[std::size_t((noisy ? 2 : 0) * K + j)] += l1 / double(fr);
        sums[std::size_t((noisy ? 3 : 1) * K + j)] += l2 / double(fr);
        if (!noisy) {
          sums[std::size_t(4 * K + j)] += c1 / double(fr);
          sums[std::size_t(5 * K + j)] += c2 / double(fr);
        }
      }
      if (!noisy) sums.back() += double(B);
    }
  }
  comm.allreduce_sum(sums.data(), sums.size());
  ValReport r;
  const double n = sums.back();
  r.samples = int64_t(n);
  auto take = [&](std::vector<double>& out, int which) {
    out.resize(std::size_t(K));
    for (int64_t j = 0; j < K; ++j) out[std::size_t(j)] = sums[std::size_t(which * K + j)] / n;
  };
  take(r.l1, 0), take(r.l2, 1), take(r.noisy_l1, 2), take(r.noisy_l2, 3), take(r.copy_l1, 4), take(r.copy_l2, 5);
  return r;
}

}  // namespace jwm
