// unroll.cpp — predictor_unroll_forward / predictor_unroll_backward (float and double).
#include "eval/plan/unroll.h"

#include <algorithm>
#include <cstring>

#include "base/check.h"
#include "model/predictor_plan.h"

namespace jwm {

namespace {
// proprio none has no embedding to feed back: the plain forward (which ignores q) is the same computation
template <class T>
void unroll_step_forward(MatmulCtx& mm, PredictorActs<T>& acts, const PredictorWeights<T>& w, UnrollScratch<T>& s,
                         int64_t Pq, int64_t B, int64_t Tw) {
  if (Pq) predictor_forward_qe(mm, acts, w, s.zin.data(), s.ain.data(), s.qin.data(), B, Tw);
  else predictor_forward(mm, acts, w, s.zin.data(), s.ain.data(), (const T*)nullptr, B, Tw);
}

// window frames [f0, f0+T) of B sequences (F frames each) and their actions → s.zin, s.qin, s.ain (B, T, ·)
template <class T>
void unroll_gather(UnrollScratch<T>& s, const T* seq_v, const T* seq_p, const T* act, int64_t B, int64_t F, int64_t L,
                   int64_t Tw, int64_t f0, int64_t V, int64_t Pq, int64_t A) {
  s.zin.resize(std::size_t(B * Tw * V)), s.ain.resize(std::size_t(B * Tw * A)), s.qin.resize(std::size_t(B * Tw * std::max<int64_t>(Pq, 1)));
#pragma omp parallel for schedule(static) if (B > 8)
  for (int64_t b = 0; b < B; ++b) {
    std::memcpy(s.zin.data() + b * Tw * V, seq_v + (b * F + f0) * V, sizeof(T) * std::size_t(Tw * V));
    if (Pq) std::memcpy(s.qin.data() + b * Tw * Pq, seq_p + (b * F + f0) * Pq, sizeof(T) * std::size_t(Tw * Pq));
    std::memcpy(s.ain.data() + b * Tw * A, act + (b * L + f0) * A, sizeof(T) * std::size_t(Tw * A));
  }
}
}  // namespace

template <class T>
void predictor_unroll_forward(MatmulCtx& mm, PredictorActs<T>& acts, const PredictorWeights<T>& w, T* seq_v, T* seq_p,
                              const T* actions, int64_t B, int64_t L, int64_t W, UnrollScratch<T>& s) {
  const PredictorConfig& c = w.cfg;
  const int64_t V = c.N * c.encoder_dim, Pq = predictor_proprio_floats(c), A = c.action_dim, F = L + 1;
  JWM_CHECK(W >= 1 && W <= c.frames, "unroll: window {} outside 1..frames ({})", W, c.frames);
  for (int64_t h = 0; h < L; ++h) {
    const int64_t Tw = std::min(W, h + 1), f0 = h + 1 - Tw;
    unroll_gather(s, seq_v, seq_p, actions, B, F, L, Tw, f0, V, Pq, A);
    unroll_step_forward(mm, acts, w, s, Pq, B, Tw);
    // the last output frame predicts frame h+1; appended unmodified
#pragma omp parallel for schedule(static) if (B > 8)
    for (int64_t b = 0; b < B; ++b) {
      std::memcpy(seq_v + (b * F + h + 1) * V, acts.vis + (b * Tw + Tw - 1) * V, sizeof(T) * std::size_t(V));
      if (Pq) std::memcpy(seq_p + (b * F + h + 1) * Pq, acts.prop + (b * Tw + Tw - 1) * Pq, sizeof(T) * std::size_t(Pq));
    }
  }
}

template <class T>
void predictor_unroll_backward(MatmulCtx& mm, PredictorActs<T>& acts, PredictorWeights<T>& w, const T* seq_v,
                               const T* seq_p, const T* actions, int64_t L, int64_t W, T* dseq_v, T* dseq_p, T* da,
                               UnrollScratch<T>& s) {
  const PredictorConfig& c = w.cfg;
  JWM_CHECK(acts.train, "unroll backward: needs training activations");
  const int64_t V = c.N * c.encoder_dim, Pq = predictor_proprio_floats(c), A = c.action_dim, F = L + 1,
                Pw = std::max<int64_t>(Pq, 1);
  s.dvis.resize(std::size_t(W * V)), s.dz.resize(std::size_t(W * V));
  s.dprop.resize(std::size_t(W * Pw)), s.dq.resize(std::size_t(W * Pw)), s.da.resize(std::size_t(W * A));
  for (int64_t h = L - 1; h >= 0; --h) {
    // frame h+1's gradient is complete here: only steps > h consume it
    const int64_t Tw = std::min(W, h + 1), f0 = h + 1 - Tw;
    unroll_gather(s, seq_v, seq_p, actions, 1, F, L, Tw, f0, V, Pq, A);
    unroll_step_forward(mm, acts, w, s, Pq, int64_t(1), Tw);
    std::fill(s.dvis.begin(), s.dvis.end(), T(0)), std::fill(s.dprop.begin(), s.dprop.end(), T(0));
    std::memcpy(s.dvis.data() + (Tw - 1) * V, dseq_v + (h + 1) * V, sizeof(T) * std::size_t(V));
    if (Pq) std::memcpy(s.dprop.data() + (Tw - 1) * Pq, dseq_p + (h + 1) * Pq, sizeof(T) * std::size_t(Pq));
    std::fill(s.dz.begin(), s.dz.end(), T(0)), std::fill(s.dq.begin(), s.dq.end(), T(0)), std::fill(s.da.begin(), s.da.end(), T(0));
    predictor_backward(mm, acts, w, s.dvis.data(), Pq ? s.dprop.data() : (const T*)nullptr, (const T*)nullptr, s.dz.data(),
                       s.da.data(), Pq ? s.dq.data() : (T*)nullptr, int64_t(1), Tw, nullptr, /*weight_grads=*/false);
    for (int64_t j = 0; j < Tw; ++j) {
      const int64_t fr = f0 + j;  // sequence frame fr, paired with action fr
      for (int64_t k = 0; k < A; ++k) da[fr * A + k] += s.da[std::size_t(j * A + k)];
      for (int64_t k = 0; k < V; ++k) dseq_v[fr * V + k] += s.dz[std::size_t(j * V + k)];
      for (int64_t k = 0; k < Pq; ++k) dseq_p[fr * Pq + k] += s.dq[std::size_t(j * Pq + k)];
    }
  }
}

PlanUnroll plan_unroll_make(const PredictorConfig& c, int64_t S_max, int64_t L, int64_t W, double memory_mb) {
  JWM_CHECK(S_max >= 1 && L >= 1 && W >= 1 && W <= c.frames,
            "planning unroll: {} candidates, horizon {}, window {}: expected >= 1 each and window <= {}", S_max, L, W,
            c.frames);
  PlanUnroll pu;
  pu.S_max = S_max, pu.L_max = L, pu.W = W;
  const int64_t Tw = std::min(W, L), V = c.N * c.encoder_dim, Pq = predictor_proprio_floats(c), A = c.action_dim;
  pu.chunk = plan_chunk_choose(c, S_max, Tw, memory_mb);
  pu.acts = predictor_acts_make<float>(c, pu.chunk, Tw, false);
  pu.seq_v.resize(std::size_t(pu.chunk * (L + 1) * V));
  pu.seq_p.resize(std::size_t(pu.chunk * (L + 1) * std::max<int64_t>(Pq, 1)));
  pu.s.zin.resize(std::size_t(pu.chunk * Tw * V)), pu.s.ain.resize(std::size_t(pu.chunk * Tw * A));
  pu.s.qin.resize(std::size_t(pu.chunk * Tw * std::max<int64_t>(Pq, 1)));
  return pu;
}

void plan_unroll_run(MatmulCtx& mm, PlanUnroll& pu, const PredictorWeights<float>& w, const float* ctx_v,
                     const float* ctx_p, const float* actions, int64_t S, int64_t L, bool last_only, float* vis,
                     float* prop) {
  const PredictorConfig& c = w.cfg;
  JWM_CHECK(S >= 1 && S <= pu.S_max && L >= 1 && L <= pu.L_max,
            "planning unroll: {} candidates of horizon {}, sized for 1..{} of 1..{}", S, L, pu.S_max, pu.L_max);
  const int64_t V = c.N * c.encoder_dim, Pq = predictor_proprio_floats(c), A = c.action_dim, Lo = last_only ? 1 : L,
                F = L + 1;
  for (int64_t s0 = 0; s0 < S; s0 += pu.chunk) {
    const int64_t B = std::min(pu.chunk, S - s0);
    for (int64_t b = 0; b < B; ++b) {
      std::memcpy(pu.seq_v.data() + b * F * V, ctx_v, sizeof(float) * std::size_t(V));
      if (Pq) std::memcpy(pu.seq_p.data() + b * F * Pq, ctx_p, sizeof(float) * std::size_t(Pq));
    }
    predictor_unroll_forward(mm, pu.acts, w, pu.seq_v.data(), pu.seq_p.data(), actions + s0 * L * A, B, L, pu.W, pu.s);
    for (int64_t b = 0; b < B; ++b)
      for (int64_t t = 0; t < Lo; ++t) {
        const int64_t fr = last_only ? L : t + 1;
        std::memcpy(vis + ((s0 + b) * Lo + t) * V, pu.seq_v.data() + (b * F + fr) * V, sizeof(float) * std::size_t(V));
        if (Pq)
          std::memcpy(prop + ((s0 + b) * Lo + t) * Pq, pu.seq_p.data() + (b * F + fr) * Pq,
                      sizeof(float) * std::size_t(Pq));
      }
  }
}

#define JWM_UNROLL_INSTANTIATE(T)                                                                                    \
  template void predictor_unroll_forward<T>(MatmulCtx&, PredictorActs<T>&, const PredictorWeights<T>&, T*, T*,       \
                                            const T*, int64_t, int64_t, int64_t, UnrollScratch<T>&);                 \
  template void predictor_unroll_backward<T>(MatmulCtx&, PredictorActs<T>&, PredictorWeights<T>&, const T*, const T*, \
                                             const T*, int64_t, int64_t, T*, T*, T*, UnrollScratch<T>&);
JWM_UNROLL_INSTANTIATE(float)
JWM_UNROLL_INSTANTIATE(double)

}  // namespace jwm
