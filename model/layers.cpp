// layers.cpp — the layer functions of model/layers.h, for float (oneDNN matmuls) and double (reference).
// Elementwise loops are OpenMP-parallel and written so GCC vectorizes them (expf via libmvec).
#include "model/layers.h"

#include <omp.h>

#include <algorithm>
#include <cmath>
#include <type_traits>
#include <vector>

#include "base/check.h"
#include "model/fastmath.h"
#include "model/matmul.h"
#include "model/simd.h"

namespace jwm {

// ---------------------------------------------------------------------------------------------------
// linear

template <class T>
void linear_forward(MatmulCtx& mm, T* out, const T* inp, const T* w, const T* b, int64_t M, int64_t I, int64_t O) {
  // out (M, O) = inp (M, I) · wᵀ: B[k=i, n=o] = w[o, i] → strides sBk = 1, sBn = I
  matmul_strided(mm, out, 0, O, inp, 0, I, 1, w, 0, 1, I, b, 1, M, O, I, T(1), false);
}

template <class T>
void linear_backward(MatmulCtx& mm, T* dinp, T* dw, T* db, const T* dout, const T* inp, const T* w, int64_t M,
                     int64_t I, int64_t O) {
  // dinp (M, I) += dout (M, O) · w (O, I)
  if (dinp) matmul_strided(mm, dinp, 0, I, dout, 0, O, 1, w, 0, I, 1, nullptr, 1, M, I, O, T(1), true);
  // dw (O, I) += doutᵀ (O, M) · inp (M, I): A[m=o, k=m'] = dout[m', o] → sAm = 1, sAk = O
  if (dw) matmul_strided(mm, dw, 0, I, dout, 0, 1, O, inp, 0, I, 1, nullptr, 1, O, I, M, T(1), true);
  if (db) {
    // column sums; rows split over threads into per-thread partials so the sum order is fixed
    const int nt = omp_get_max_threads();
    std::vector<double> part(std::size_t(nt) * std::size_t(O), 0.0);
#pragma omp parallel num_threads(nt)
    {
      const int t = omp_get_thread_num();
      double* p = part.data() + std::size_t(t) * std::size_t(O);
      const int64_t m0 = M * t / nt, m1 = M * (t + 1) / nt;
      for (int64_t m = m0; m < m1; ++m) {
        const T* r = dout + m * O;
        for (int64_t o = 0; o < O; ++o) p[o] += double(r[o]);
      }
    }
    for (int64_t o = 0; o < O; ++o) {
      double s = 0;
      for (int t = 0; t < nt; ++t) s += part[std::size_t(t) * std::size_t(O) + std::size_t(o)];
      db[o] += T(s);
    }
  }
}

// ---------------------------------------------------------------------------------------------------
// layernorm — reference: https://pytorch.org/docs/stable/generated/torch.nn.LayerNorm.html (biased variance)

// One row: y = (x − μ)·rstd ⊙ w + b, statistics in double (simd reductions: a fixed lane order, so the same
// bits for any thread count).
template <class T>
static inline void ln_row_forward(T* y, T& mu_out, T& rs_out, const T* x, const T* w, const T* b, int64_t C,
                                  double eps) {
  double s = 0;
#pragma omp simd reduction(+ : s)
  for (int64_t c = 0; c < C; ++c) s += double(x[c]);
  const double mu = s / double(C);
  double v = 0;
#pragma omp simd reduction(+ : v)
  for (int64_t c = 0; c < C; ++c) {
    const double d = double(x[c]) - mu;
    v += d * d;
  }
  const double rs = 1.0 / std::sqrt(v / double(C) + eps);
  const T mu_t = T(mu), rs_t = T(rs);
#pragma omp simd
  for (int64_t c = 0; c < C; ++c) {
    const T n = (x[c] - mu_t) * rs_t;
    y[c] = w ? n * w[c] + (b ? b[c] : T(0)) : n;
  }
  mu_out = mu_t, rs_out = rs_t;
}

template <class T>
void layernorm_forward(T* out, T* mean, T* rstd, const T* inp, const T* w, const T* b, int64_t M, int64_t C,
                       double eps) {
#pragma omp parallel for schedule(static)
  for (int64_t m = 0; m < M; ++m) {
    T mu, rs;
    ln_row_forward(out + m * C, mu, rs, inp + m * C, w, b, C, eps);
    if (mean) mean[m] = mu;
    if (rstd) rstd[m] = rs;
  }
}

template <class T>
void layernorm_modulate_forward(T* ln, T* h, T* mean, T* rstd, const T* inp, const T* w, const T* b, const T* scale,
                                const T* shift, int64_t mod_stride, int64_t rows_per_frame, int64_t M, int64_t C,
                                double eps) {
#pragma omp parallel for schedule(static)
  for (int64_t m = 0; m < M; ++m) {
    T* y = ln ? ln + m * C : h + m * C;  // inference: LN into h, modulated in place (same values as training)
    T mu, rs;
    ln_row_forward(y, mu, rs, inp + m * C, w, b, C, eps);
    if (mean) mean[m] = mu;
    if (rstd) rstd[m] = rs;
    const int64_t f = m / rows_per_frame;
    const T* sc = scale + f * mod_stride;
    const T* sh = shift + f * mod_stride;
    T* o = h + m * C;
#pragma omp simd
    for (int64_t c = 0; c < C; ++c) o[c] = y[c] * (T(1) + sc[c]) + sh[c];
  }
}

// One row of the backward: dx += rstd · (g − mean(g) − n·mean(g·n)), g = dy ⊙ w, n = normalized input;
// pw, pb (C) += dy ⊙ n, dy (this thread's partial sums of dw, db; null: not wanted).
template <class T>
static inline void ln_row_backward(T* dx, double* pw, double* pb, const T* dy, const T* x, const T* w, T mu, T rs,
                                   int64_t C) {
  double sg = 0, sgn = 0;
  for (int64_t c = 0; c < C; ++c) {
    const T n = (x[c] - mu) * rs;
    const T g = w ? dy[c] * w[c] : dy[c];
    sg += double(g);
    sgn += double(g) * double(n);
    if (pw) pw[c] += double(dy[c]) * double(n);
    if (pb) pb[c] += double(dy[c]);
  }
  if (dx) {
    const T mg = T(sg / double(C)), mgn = T(sgn / double(C));
    for (int64_t c = 0; c < C; ++c) {
      const T n = (x[c] - mu) * rs;
      const T g = w ? dy[c] * w[c] : dy[c];
      dx[c] += rs * (g - mg - n * mgn);
    }
  }
}

// Runs body(t, nt, pw, pb) on each of nt threads, pw and pb (C) its partial sums of dw and db (null where not
// wanted), then adds the partials to dw, db in thread order: the same bits for a fixed thread count.
template <class T, class F>
static void ln_backward_threads(T* dw, T* db, int64_t C, F&& body) {
  const int nt = omp_get_max_threads();
  const std::size_t n = std::size_t(nt) * std::size_t(C);
  std::vector<double> pw(dw ? n : 0, 0.0), pb(db ? n : 0, 0.0);
#pragma omp parallel num_threads(nt)
  {
    const int t = omp_get_thread_num();
    body(t, nt, dw ? pw.data() + std::size_t(t) * std::size_t(C) : nullptr,
         db ? pb.data() + std::size_t(t) * std::size_t(C) : nullptr);
  }
  for (int64_t c = 0; c < C; ++c) {
    double sw = 0, sb = 0;
    for (int t = 0; t < nt; ++t) {
      if (dw) sw += pw[std::size_t(t) * std::size_t(C) + std::size_t(c)];
      if (db) sb += pb[std::size_t(t) * std::size_t(C) + std::size_t(c)];
    }
    if (dw) dw[c] += T(sw);
    if (db) db[c] += T(sb);
  }
}

template <class T>
void layernorm_backward(T* dinp, T* dw, T* db, const T* dout, const T* inp, const T* w, const T* mean, const T* rstd,
                        int64_t M, int64_t C) {
  ln_backward_threads(dw, db, C, [&](int t, int nt, double* pw, double* pb) {
    for (int64_t m = M * t / nt; m < M * (t + 1) / nt; ++m)
      ln_row_backward(dinp ? dinp + m * C : nullptr, pw, pb, dout + m * C, inp + m * C, w, mean[m], rstd[m], C);
  });
}

template <class T>
void layernorm_modulate_backward(T* dinp, T* dw, T* db, T* dscale, T* dshift, const T* dh, const T* inp, const T* w,
                                 const T* mean, const T* rstd, const T* ln, const T* scale, int64_t mod_stride,
                                 int64_t rows_per_frame, int64_t M, int64_t C) {
  const int64_t nf = M / rows_per_frame;
  JWM_CHECK(nf * rows_per_frame == M, "layernorm_modulate_backward: {} rows are not whole frames of {}", M,
            rows_per_frame);
  ln_backward_threads(dw, db, C, [&](int t, int nt, double* pw, double* pb) {
    // whole frames per thread: a frame's modulation gradient is summed by one thread, in row order
    std::vector<T> dln(static_cast<std::size_t>(C));  // (C) one row's gradient of the LayerNorm output
    for (int64_t f = nf * t / nt; f < nf * (t + 1) / nt; ++f) {
      const T* sc = scale + f * mod_stride;
      T* dsc = dscale + f * mod_stride;
      T* dsh = dshift + f * mod_stride;
      for (int64_t m = f * rows_per_frame; m < (f + 1) * rows_per_frame; ++m) {
        const T* g = dh + m * C;
        const T* y = ln + m * C;
        for (int64_t c = 0; c < C; ++c) {
          dsc[c] += g[c] * y[c];
          dsh[c] += g[c];
          dln[std::size_t(c)] = g[c] * (T(1) + sc[c]);
        }
        ln_row_backward(dinp ? dinp + m * C : nullptr, pw, pb, dln.data(), inp + m * C, w, mean[m], rstd[m], C);
      }
    }
  });
}

// ---------------------------------------------------------------------------------------------------
// GELU (erf) and SiLU

// erf for float: Abramowitz & Stegun 7.1.26 (|error| < 1.5e-7, below fp32 resolution of 1 + erf), written
// branch-free so the loop vectorizes; double uses std::erf (the finite-difference oracle).
static inline float erf_fast(float x) {
  const float ax = x < 0 ? -x : x;
  const float t = 1.0f / (1.0f + 0.3275911f * ax);
  const float poly =
      t * (0.254829592f + t * (-0.284496736f + t * (1.421413741f + t * (-1.453152027f + t * 1.061405429f))));
  const float r = 1.0f - poly * exp_fast(-ax * ax);
  return x < 0 ? -r : r;
}
static inline double erf_any(double x) { return std::erf(x); }
static inline float erf_any(float x) { return erf_fast(x); }

// An elementwise loop over n: float runs vec(i) on model/simd.h vectors in parallel chunks and one(i) on the tail
// (< kSimdW); double, or a build without SIMD, runs one(i) everywhere (the FD oracle keeps std::erf/std::exp).
template <class T, class V, class S>
static void elementwise(int64_t n, V&& vec, S&& one) {
#if defined(JWM_SIMD_W)
  if constexpr (std::is_same_v<T, float>) {
    constexpr int64_t kChunk = 8192;
#pragma omp parallel for schedule(static)
    for (int64_t i0 = 0; i0 < n; i0 += kChunk) {
      const int64_t i1 = std::min(n, i0 + kChunk);
      int64_t i = i0;
      for (; i + kSimdW <= i1; i += kSimdW) vec(i);
      for (; i < i1; ++i) one(i);
    }
    return;
  }
#endif
  (void)vec;
#pragma omp parallel for simd schedule(static)
  for (int64_t i = 0; i < n; ++i) one(i);
}

template <class T>
void gelu_forward(T* out, const T* inp, int64_t n) {
  const T r2 = T(0.70710678118654752440);
  elementwise<T>(
      n,
      [&](int64_t i) {
#if defined(JWM_SIMD_W)
        if constexpr (std::is_same_v<T, float>) {
          const vf x = vload(inp + i);
          vstore(out + i, vmul(vmul(vset1(0.5f), x), vadd(vset1(1.0f), verf(vmul(x, vset1(r2))))));
        }
#endif
      },
      [&](int64_t i) { out[i] = T(0.5) * inp[i] * (T(1) + erf_any(inp[i] * r2)); });
}

template <class T>
void gelu_backward(T* dinp, const T* dout, const T* inp, int64_t n) {
  const T r2 = T(0.70710678118654752440), c = T(0.39894228040143267794);  // 1/√2, 1/√(2π)
  elementwise<T>(
      n,
      [&](int64_t i) {
#if defined(JWM_SIMD_W)
        if constexpr (std::is_same_v<T, float>) {
          const vf x = vload(inp + i);
          const vf cdf = vmul(vset1(0.5f), vadd(vset1(1.0f), verf(vmul(x, vset1(r2)))));
          const vf pdf = vmul(vset1(c), vexp(vmul(vmul(vset1(-0.5f), x), x)));
          vstore(dinp + i, vfma(vload(dout + i), vfma(x, pdf, cdf), vload(dinp + i)));
        }
#endif
      },
      [&](int64_t i) {
        const T x = inp[i];
        const T cdf = T(0.5) * (T(1) + erf_any(x * r2));
        const T pdf = c * exp_any(T(-0.5) * x * x);
        dinp[i] += dout[i] * (cdf + x * pdf);
      });
}

template <class T>
void silu_forward(T* out, const T* inp, int64_t n) {
#pragma omp parallel for simd schedule(static)
  for (int64_t i = 0; i < n; ++i) out[i] = inp[i] / (T(1) + exp_any(-inp[i]));
}

template <class T>
void silu_backward(T* dinp, const T* dout, const T* inp, int64_t n) {
#pragma omp parallel for simd schedule(static)
  for (int64_t i = 0; i < n; ++i) {
    const T s = T(1) / (T(1) + exp_any(-inp[i]));
    dinp[i] += dout[i] * s * (T(1) + inp[i] * (T(1) - s));
  }
}

// ---------------------------------------------------------------------------------------------------
// attention

int64_t attention_prob_size(int64_t B, int64_t H, int64_t T_, int64_t S, bool causal) {
  if (!causal) return B * H * (T_ * S) * (T_ * S);
  return B * H * S * S * (T_ * (T_ + 1) / 2);
}
int64_t attention_scratch_size(int64_t H, int64_t T_, int64_t S) { return H * S * T_ * S; }

// Row-wise softmax of a (R, Cn) block in place.
template <class T>
static void softmax_rows(T* p, int64_t R, int64_t Cn) {
#pragma omp parallel for schedule(static)
  for (int64_t r = 0; r < R; ++r) {
    T* x = p + r * Cn;
    T mx = x[0];
#pragma omp simd reduction(max : mx)
    for (int64_t c = 1; c < Cn; ++c) mx = x[c] > mx ? x[c] : mx;
    T s = 0;
#pragma omp simd reduction(+ : s)
    for (int64_t c = 0; c < Cn; ++c) {
      x[c] = exp_any(x[c] - mx);
      s += x[c];
    }
    const T inv = T(1) / s;
#pragma omp simd
    for (int64_t c = 0; c < Cn; ++c) x[c] *= inv;
  }
}

// Heads per matmul call: keep one call's score block (hg, S, nk) within ~1 MiB so QK, softmax and PV (and the
// four backward products) run on cache-resident scores instead of streaming a (H, S, nk) block through DRAM.
static int64_t attention_head_group(int64_t H, int64_t S, int64_t nk) {
  const int64_t per_head = S * nk;
  return std::clamp<int64_t>((int64_t(1) << 18) / std::max<int64_t>(per_head, 1), 1, H);
}

// Note [Attention stays fp32]: the attention products have an inner or outer dimension of Dh (25 at paper
// shapes); bf16 brgemm pads it to VNNI pairs and the per-call bf16 packing costs more than the narrower
// multiply saves, so in bf16 mode only the linear layers run in bf16 (as autocast keeps softmax in fp32).
struct AttentionPrecision {
  MatmulCtx& mm;
  Precision saved;
  explicit AttentionPrecision(MatmulCtx& m) : mm(m), saved(m.precision) { mm.precision = Precision::fp32; }
  ~AttentionPrecision() { mm.precision = saved; }
};

// Visits every computed attention block: sample b, frame t (queries of frame t see nk = (t+1)·S keys), and a
// group of nh heads from h0, with the offset of that block's (nh, S, nk) probabilities in the packed training
// cache. Full attention is one frame of all L tokens.
template <class F>
static void attention_for_each_block(int64_t B, int64_t H, int64_t T_, int64_t S, bool causal, F&& f) {
  if (!causal) {
    S = T_ * S;
    T_ = 1;
  }
  const int64_t per_b = H * S * S * (T_ * (T_ + 1) / 2);
  for (int64_t b = 0; b < B; ++b)
    for (int64_t t = 0; t < T_; ++t) {
      const int64_t nk = (t + 1) * S;
      const int64_t hg = attention_head_group(H, S, nk);
      for (int64_t h0 = 0; h0 < H; h0 += hg)
        f(b, t, S, T_ * S, h0, std::min(hg, H - h0), nk, b * per_b + H * S * S * (t * (t + 1) / 2) + h0 * S * nk);
    }
}

template <class T>
void attention_forward(MatmulCtx& mm, T* out, T* prob, const T* q, const T* k, const T* v, int64_t B, int64_t H,
                       int64_t T_, int64_t S, int64_t Dh, bool causal, bool keep) {
  AttentionPrecision fp32_attention(mm);  // See Note [Attention stays fp32]
  const int64_t D = H * Dh;
  const T scale = T(1.0 / std::sqrt(double(Dh)));
  attention_for_each_block(B, H, T_, S, causal, [&](int64_t b, int64_t t, int64_t S, int64_t L, int64_t h0, int64_t nh,
                                                    int64_t nk, int64_t poff) {
    const int64_t hb = (b * H + h0) * L * Dh;  // (b, h0) in (B, H, L, Dh)
    T* p = keep ? prob + poff : prob;          // inference reuses one scratch block
    // scores (nh, S, nk) = scale · q_t (nh, S, Dh) · kᵀ (nh, Dh, nk)
    matmul_strided(mm, p, S * nk, nk, q + hb + t * S * Dh, L * Dh, Dh, 1, k + hb, L * Dh, 1, Dh, nullptr, nh, S, nk, Dh,
                   scale, false);
    softmax_rows(p, nh * S, nk);
    // out rows of frame t, head h at column h·Dh: (nh, S, Dh) with batch stride Dh and row stride D
    matmul_strided(mm, out + b * L * D + t * S * D + h0 * Dh, Dh, D, p, S * nk, nk, 1, v + hb, L * Dh, Dh, 1, nullptr,
                   nh, S, Dh, nk, T(1), false);
  });
}

template <class T>
void attention_backward(MatmulCtx& mm, T* dq, T* dk, T* dv, T* scratch, const T* dout, const T* prob, const T* q,
                        const T* k, const T* v, int64_t B, int64_t H, int64_t T_, int64_t S, int64_t Dh, bool causal) {
  AttentionPrecision fp32_attention(mm);  // See Note [Attention stays fp32]
  const int64_t D = H * Dh;
  const T scale = T(1.0 / std::sqrt(double(Dh)));
  attention_for_each_block(B, H, T_, S, causal, [&](int64_t b, int64_t t, int64_t S, int64_t L, int64_t h0, int64_t nh,
                                                    int64_t nk, int64_t poff) {
    const int64_t hb = (b * H + h0) * L * Dh;
    const T* p = prob + poff;                              // (nh, S, nk)
    const T* dO = dout + b * L * D + t * S * D + h0 * Dh;  // (nh, S, Dh) strides (Dh, D, 1)
    T* dp = scratch;                                        // (nh, S, nk)
    // dP = dO · vᵀ
    matmul_strided(mm, dp, S * nk, nk, dO, Dh, D, 1, v + hb, L * Dh, 1, Dh, nullptr, nh, S, nk, Dh, T(1), false);
    // dv (nh, nk, Dh) += Pᵀ · dO
    matmul_strided(mm, dv + hb, L * Dh, Dh, p, S * nk, 1, nk, dO, Dh, D, 1, nullptr, nh, nk, Dh, S, T(1), true);
    // dS = P ⊙ (dP − Σ_j dP·P), in place in dp
#pragma omp parallel for schedule(static)
    for (int64_t r = 0; r < nh * S; ++r) {
      T* g = dp + r * nk;
      const T* pr = p + r * nk;
      T s = 0;
#pragma omp simd reduction(+ : s)
      for (int64_t c = 0; c < nk; ++c) s += g[c] * pr[c];
#pragma omp simd
      for (int64_t c = 0; c < nk; ++c) g[c] = pr[c] * (g[c] - s);
    }
    // dq_t (nh, S, Dh) += scale · dS · k
    matmul_strided(mm, dq + hb + t * S * Dh, L * Dh, Dh, dp, S * nk, nk, 1, k + hb, L * Dh, Dh, 1, nullptr, nh, S, Dh,
                   nk, scale, true);
    // dk (nh, nk, Dh) += scale · dSᵀ · q_t
    matmul_strided(mm, dk + hb, L * Dh, Dh, dp, S * nk, 1, nk, q + hb + t * S * Dh, L * Dh, Dh, 1, nullptr, nh, nk, Dh,
                   S, scale, true);
  });
}

// ---------------------------------------------------------------------------------------------------
// RoPE

// cos (L, 3, d) and sin (L, 3, d) for every token's three slices; unused slices (cond tokens' row/col) hold
// cos 1, sin 0 so one loop handles every token.
template <class T>
struct RopeTables {
  int64_t T_ = -1, C = -1, GH = -1, GW = -1, d = -1;
  std::vector<T> cs, sn;
};

// The tables depend only on the grid, so they are built once per grid and calling thread (a step rotates q and
// k of every block, forward and backward, on the same grid). Callers pass the data pointers, never this object,
// into parallel regions: workers have their own (empty) thread_local instances.
template <class T>
static const RopeTables<T>& rope_tables(int64_t T_, int64_t C, int64_t GH, int64_t GW, int64_t d) {
  thread_local RopeTables<T> tab;
  if (tab.T_ == T_ && tab.C == C && tab.GH == GH && tab.GW == GW && tab.d == d) return tab;
  tab.T_ = T_, tab.C = C, tab.GH = GH, tab.GW = GW, tab.d = d;
  std::vector<T>& cs = tab.cs;
  std::vector<T>& sn = tab.sn;
  const int64_t S = C + GH * GW, L = T_ * S, h = d / 2;
  cs.assign(std::size_t(L * 3 * d), T(1));
  sn.assign(std::size_t(L * 3 * d), T(0));
  const double col_scale = double(GH) / double(GW);
  for (int64_t l = 0; l < L; ++l) {
    const int64_t t = l / S, j = l % S;
    double pos[3] = {double(t), 0, 0};
    int nslices = 1;
    if (j >= C) {
      const int64_t n = j - C;
      pos[1] = double(n / GW);
      pos[2] = double(n % GW) * col_scale;
      nslices = 3;
    }
    for (int s = 0; s < nslices; ++s)
      for (int64_t kk = 0; kk < d; ++kk) {
        const int64_t i = kk % h;
        const double omega = std::pow(10000.0, -double(i) / double(h));
        cs[std::size_t((l * 3 + s) * d + kk)] = T(std::cos(pos[s] * omega));
        sn[std::size_t((l * 3 + s) * d + kk)] = T(std::sin(pos[s] * omega));
      }
  }
  return tab;
}

template <class T>
static void rope_apply(T* x, int64_t B, int64_t H, int64_t T_, int64_t C, int64_t GH, int64_t GW, int64_t Dh,
                       bool transpose) {
  const int64_t d = rope_width(Dh);
  if (d == 0) return;
  const int64_t L = T_ * (C + GH * GW);
  const RopeTables<T>& tab = rope_tables<T>(T_, C, GH, GW, d);
  const T* cs_all = tab.cs.data();
  const T* sn_all = tab.sn.data();
#pragma omp parallel for collapse(2) schedule(static)
  for (int64_t bh = 0; bh < B * H; ++bh)
    for (int64_t l = 0; l < L; ++l) rope_row(x + (bh * L + l) * Dh, cs_all + l * 3 * d, sn_all + l * 3 * d, d, transpose);
}

template <class T>
void rope_tables_get(const T** cs, const T** sn, int64_t T_, int64_t C, int64_t GH, int64_t GW, int64_t Dh) {
  const int64_t d = rope_width(Dh);
  if (d == 0) {
    *cs = *sn = nullptr;
    return;
  }
  const RopeTables<T>& tab = rope_tables<T>(T_, C, GH, GW, d);
  *cs = tab.cs.data();
  *sn = tab.sn.data();
}

template <class T>
void rope_forward(T* x, int64_t B, int64_t H, int64_t T_, int64_t C, int64_t GH, int64_t GW, int64_t Dh) {
  rope_apply(x, B, H, T_, C, GH, GW, Dh, false);
}
template <class T>
void rope_backward(T* dx, int64_t B, int64_t H, int64_t T_, int64_t C, int64_t GH, int64_t GW, int64_t Dh) {
  rope_apply(dx, B, H, T_, C, GH, GW, Dh, true);
}

template <class T>
void qkv_split_forward(T* q, T* k, T* v, const T* qkv, int64_t B, int64_t L, int64_t H, int64_t Dh) {
  const int64_t D = H * Dh;
#pragma omp parallel for collapse(3) schedule(static)
  for (int64_t b = 0; b < B; ++b)
    for (int64_t h = 0; h < H; ++h)
      for (int64_t l = 0; l < L; ++l) {
        const T* src = qkv + (b * L + l) * 3 * D + h * Dh;
        const int64_t o = ((b * H + h) * L + l) * Dh;
        for (int64_t j = 0; j < Dh; ++j) {
          q[o + j] = src[j];
          k[o + j] = src[D + j];
          v[o + j] = src[2 * D + j];
        }
      }
}

template <class T>
void qkv_split_backward(T* dqkv, const T* dq, const T* dk, const T* dv, int64_t B, int64_t L, int64_t H, int64_t Dh) {
  const int64_t D = H * Dh;
#pragma omp parallel for collapse(2) schedule(static)
  for (int64_t b = 0; b < B; ++b)
    for (int64_t l = 0; l < L; ++l)
      for (int64_t h = 0; h < H; ++h) {
        T* dst = dqkv + (b * L + l) * 3 * D + h * Dh;
        const int64_t o = ((b * H + h) * L + l) * Dh;
        for (int64_t j = 0; j < Dh; ++j) {
          dst[j] += dq[o + j];
          dst[D + j] += dk[o + j];
          dst[2 * D + j] += dv[o + j];
        }
      }
}

// ---------------------------------------------------------------------------------------------------

#define JWM_LAYERS_INSTANTIATE(T)                                                                                    \
  template void linear_forward<T>(MatmulCtx&, T*, const T*, const T*, const T*, int64_t, int64_t, int64_t);          \
  template void linear_backward<T>(MatmulCtx&, T*, T*, T*, const T*, const T*, const T*, int64_t, int64_t, int64_t);  \
  template void layernorm_forward<T>(T*, T*, T*, const T*, const T*, const T*, int64_t, int64_t, double);            \
  template void layernorm_backward<T>(T*, T*, T*, const T*, const T*, const T*, const T*, const T*, int64_t, int64_t); \
  template void layernorm_modulate_forward<T>(T*, T*, T*, T*, const T*, const T*, const T*, const T*, const T*,     \
                                              int64_t, int64_t, int64_t, int64_t, double);                          \
  template void layernorm_modulate_backward<T>(T*, T*, T*, T*, T*, const T*, const T*, const T*, const T*, const T*, \
                                               const T*, const T*, int64_t, int64_t, int64_t, int64_t);             \
  template void gelu_forward<T>(T*, const T*, int64_t);                                                              \
  template void gelu_backward<T>(T*, const T*, const T*, int64_t);                                                   \
  template void silu_forward<T>(T*, const T*, int64_t);                                                              \
  template void silu_backward<T>(T*, const T*, const T*, int64_t);                                                   \
  template void attention_forward<T>(MatmulCtx&, T*, T*, const T*, const T*, const T*, int64_t, int64_t, int64_t,    \
                                     int64_t, int64_t, bool, bool);                                                  \
  template void attention_backward<T>(MatmulCtx&, T*, T*, T*, T*, const T*, const T*, const T*, const T*, const T*,  \
                                      int64_t, int64_t, int64_t, int64_t, int64_t, bool);                            \
  template void rope_forward<T>(T*, int64_t, int64_t, int64_t, int64_t, int64_t, int64_t, int64_t);                  \
  template void rope_backward<T>(T*, int64_t, int64_t, int64_t, int64_t, int64_t, int64_t, int64_t);                 \
  template void rope_tables_get<T>(const T**, const T**, int64_t, int64_t, int64_t, int64_t, int64_t);               \
  template void qkv_split_forward<T>(T*, T*, T*, const T*, int64_t, int64_t, int64_t, int64_t);                      \
  template void qkv_split_backward<T>(T*, const T*, const T*, const T*, int64_t, int64_t, int64_t, int64_t);

JWM_LAYERS_INSTANTIATE(float)
JWM_LAYERS_INSTANTIATE(double)

}  // namespace jwm
