// block.cpp — block_forward / block_backward (Note [One transformer block]).
#include "model/block.h"

#include <cstring>
#include <type_traits>

#include "base/check.h"
#include "model/attention_fused.h"
#include "model/layers.h"

namespace jwm {

template <class T>
static void zero(T* p, int64_t n) {
  std::memset(p, 0, sizeof(T) * std::size_t(n));
}

// x += gate ⊙ y (gate per frame from mod), or x += ls ⊙ y, or x += y.
template <class T>
static void residual_add(T* x, const T* y, const T* mod, int64_t gate_off, const T* ls, const BlockDims& d) {
  const int64_t L = d.T * d.S, D = d.D;
#pragma omp parallel for schedule(static)
  for (int64_t r = 0; r < d.B * L; ++r) {
    const int64_t bt = (r / L) * d.T + (r % L) / d.S;
    const T* g = mod ? mod + bt * 6 * D + gate_off : ls;
    if (g)
      for (int64_t c = 0; c < D; ++c) x[r * D + c] += g[c] * y[r * D + c];
    else
      for (int64_t c = 0; c < D; ++c) x[r * D + c] += y[r * D + c];
  }
}

// dmod[bt, off + c] += Σ_{rows r of frame bt} a[r, c] · b[r, c]  (the gates' gradients; the shifts' and scales'
// are summed inside layernorm_modulate_backward)
template <class T>
static void frame_reduce(T* dmod, int64_t off, const T* a, const T* b, const BlockDims& d) {
  const int64_t D = d.D;
#pragma omp parallel for schedule(static)
  for (int64_t bt = 0; bt < d.B * d.T; ++bt) {
    T* o = dmod + bt * 6 * D + off;
    const int64_t r0 = bt * d.S;  // rows of frame t of sample b are contiguous: (b·T + t)·S …
    for (int64_t r = r0; r < r0 + d.S; ++r)
      for (int64_t c = 0; c < D; ++c) o[c] += a[r * D + c] * b[r * D + c];
  }
}

// out = u ⊙ m[gate] with the (B·T, 6D) modulation row of each row's frame (the backward through a gated residual).
template <class T>
static void frame_gate(T* out, const T* u, const T* mod, int64_t gate_off, const BlockDims& d) {
  const int64_t D = d.D;
#pragma omp parallel for schedule(static)
  for (int64_t r = 0; r < d.B * d.T * d.S; ++r) {
    const T* g = mod + (r / d.S) * 6 * D + gate_off;  // rows of frame bt are [bt·S, (bt + 1)·S)
    for (int64_t c = 0; c < D; ++c) out[r * D + c] = u[r * D + c] * g[c];
  }
}

// The fused attention's view of the qkv rows, with the RoPE tables when the block rotates.
template <class T>
static AttnQkv<T> block_qkv_view(const T* qkv, const BlockDims& d) {
  const int64_t Dh = d.D / d.H;
  AttnQkv<T> in = attn_qkv_packed(qkv, d.H, d.T * d.S, Dh);
  if (d.rope) {
    rope_tables_get(&in.rope_cs, &in.rope_sn, d.T, d.C, d.GH, d.GW, Dh);
    in.rope_d = rope_width(Dh);
  }
  return in;
}

template <class T>
void block_forward(MatmulCtx& mm, BlockCache<T>& c, T* x, const BlockParams<T>& p, const T* mod, const T* ls1,
                   const T* ls2, const BlockDims& d, bool train) {
  const int64_t L = d.T * d.S, M = d.B * L, D = d.D, F = d.F, Dh = D / d.H;
  if (train) std::memcpy(c.x_in, x, sizeof(T) * std::size_t(M * D));
  // AdaLN: the LayerNorm and its modulation [shift, scale] in one pass; inference writes h only (ln1 = h1)
  if (mod)
    layernorm_modulate_forward(train ? c.ln1 : nullptr, c.h1, c.mean1, c.rstd1, x, p.norm1_w, p.norm1_b, mod + D,
                               mod, 6 * D, d.S, M, D, d.eps);
  else
    layernorm_forward(c.ln1, c.mean1, c.rstd1, x, p.norm1_w, p.norm1_b, M, D, d.eps);
  const T* h1 = mod ? c.h1 : c.ln1;
  linear_forward(mm, c.qkv, h1, p.qkv_w, p.qkv_b, M, D, 3 * D);
  // The fused attention reads q, k, v out of the qkv rows and rotates them as it packs each head; the split
  // copies exist only for the reference attention (the oracle) and a custom rotation (DINOv3 encoder).
  const bool split = mm.attention_reference || d.qk_rotate;
  if (split) {
    JWM_CHECK(c.q && c.k && c.v, "block: the reference attention and custom rotations need q, k, v buffers");
    qkv_split_forward(c.q, c.k, c.v, c.qkv, d.B, L, d.H, Dh);
    if (d.rope) {
      rope_forward(c.q, d.B, d.H, d.T, d.C, d.GH, d.GW, Dh);
      rope_forward(c.k, d.B, d.H, d.T, d.C, d.GH, d.GW, Dh);
    }
  }
  if (d.qk_rotate) {
    JWM_CHECK(!train, "block: a custom q/k rotation is inference-only");
    if constexpr (std::is_same_v<T, float>) {
      d.qk_rotate->apply(d.qk_rotate->ctx, c.q, d.B);
      d.qk_rotate->apply(d.qk_rotate->ctx, c.k, d.B);
    } else {
      JWM_FAIL("block: a custom q/k rotation needs float");
    }
  }
  if (mm.attention_reference) {  // the test oracle: needs probability-sized caches
    JWM_CHECK(c.prob, "block: the reference attention needs a probability/scores buffer");
    attention_forward(mm, c.ao, c.prob, c.q, c.k, c.v, d.B, d.H, d.T, d.S, Dh, d.causal, /*keep=*/train);
  } else if (split) {
    attention_fused_forward(mm, c.ao, train ? c.prob : nullptr, c.q, c.k, c.v, d.B, d.H, d.T, d.S, Dh, d.causal);
  } else {
    attention_fused_forward(mm, c.ao, train ? c.prob : nullptr, block_qkv_view(c.qkv, d), d.B, d.H, d.T, d.S, Dh,
                            d.causal);
  }
  linear_forward(mm, c.po, c.ao, p.proj_w, p.proj_b, M, D, D);
  residual_add(x, c.po, mod, 2 * D, ls1, d);
  if (train) std::memcpy(c.xa, x, sizeof(T) * std::size_t(M * D));
  if (mod)
    layernorm_modulate_forward(train ? c.ln2 : nullptr, c.h2, c.mean2, c.rstd2, x, p.norm2_w, p.norm2_b, mod + 4 * D,
                               mod + 3 * D, 6 * D, d.S, M, D, d.eps);
  else
    layernorm_forward(c.ln2, c.mean2, c.rstd2, x, p.norm2_w, p.norm2_b, M, D, d.eps);
  const T* h2 = mod ? c.h2 : c.ln2;
  linear_forward(mm, c.f1, h2, p.fc1_w, p.fc1_b, M, D, F);
  gelu_forward(c.g1, c.f1, M * F);
  linear_forward(mm, c.f2, c.g1, p.fc2_w, p.fc2_b, M, F, D);
  residual_add(x, c.f2, mod, 5 * D, ls2, d);
}

template <class T>
void block_backward(MatmulCtx& mm, T* dx, T* dmod, const BlockParams<T>& g, const BlockGradScratch<T>& s,
                    const BlockCache<T>& c, const BlockParams<T>& p, const T* mod, const BlockDims& d) {
  const int64_t L = d.T * d.S, M = d.B * L, D = d.D, F = d.F, Dh = D / d.H;
  const T* h1 = mod ? c.h1 : c.ln1;
  const T* h2 = mod ? c.h2 : c.ln2;

  // ---- MLP branch: x_out = xa + gate_mlp ⊙ f2
  const T* df2 = dx;
  if (mod) {
    frame_reduce(dmod, 5 * D, dx, c.f2, d);  // d gate_mlp
    frame_gate(s.dpo, dx, mod, 5 * D, d);
    df2 = s.dpo;
  }
  zero(s.dg, M * F);
  linear_backward(mm, s.dg, g.fc2_w, g.fc2_b, df2, c.g1, p.fc2_w, M, F, D);
  zero(s.df, M * F);
  gelu_backward(s.df, s.dg, c.f1, M * F);
  zero(s.dh, M * D);
  linear_backward(mm, s.dh, g.fc1_w, g.fc1_b, s.df, h2, p.fc1_w, M, D, F);
  if (mod)  // d scale_mlp, d shift_mlp, and the LayerNorm backward of dh ⊙ (1 + scale_mlp), in one pass
    layernorm_modulate_backward(dx, g.norm2_w, g.norm2_b, dmod + 4 * D, dmod + 3 * D, s.dh, c.xa, p.norm2_w, c.mean2,
                                c.rstd2, c.ln2, mod + 4 * D, 6 * D, d.S, M, D);
  else
    layernorm_backward(dx, g.norm2_w, g.norm2_b, s.dh, c.xa, p.norm2_w, c.mean2, c.rstd2, M, D);  // dx: grad of xa

  // ---- attention branch: xa = x_in + gate_msa ⊙ po
  const T* dpo = dx;
  if (mod) {
    frame_reduce(dmod, 2 * D, dx, c.po, d);  // d gate_msa
    frame_gate(s.dpo, dx, mod, 2 * D, d);
    dpo = s.dpo;
  }
  zero(s.dh, M * D);
  linear_backward(mm, s.dh, g.proj_w, g.proj_b, dpo, c.ao, p.proj_w, M, D, D);  // dh: grad of ao
  zero(s.dq, M * D);
  zero(s.dk, M * D);
  zero(s.dv, M * D);
  if (mm.attention_reference)
    attention_backward(mm, s.dq, s.dk, s.dv, s.attn, s.dh, c.prob, c.q, c.k, c.v, d.B, d.H, d.T, d.S, Dh, d.causal);
  else
    attention_fused_backward(mm, s.dq, s.dk, s.dv, s.dh, c.ao, c.prob, block_qkv_view(c.qkv, d), d.B, d.H, d.T, d.S,
                             Dh, d.causal);
  if (d.rope) {
    rope_backward(s.dq, d.B, d.H, d.T, d.C, d.GH, d.GW, Dh);
    rope_backward(s.dk, d.B, d.H, d.T, d.C, d.GH, d.GW, Dh);
  }
  zero(s.dqkv, M * 3 * D);
  qkv_split_backward(s.dqkv, s.dq, s.dk, s.dv, d.B, L, d.H, Dh);
  zero(s.dh, M * D);
  linear_backward(mm, s.dh, g.qkv_w, g.qkv_b, s.dqkv, h1, p.qkv_w, M, D, 3 * D);  // dh: grad of h1
  if (mod)
    layernorm_modulate_backward(dx, g.norm1_w, g.norm1_b, dmod + D, dmod, s.dh, c.x_in, p.norm1_w, c.mean1, c.rstd1,
                                c.ln1, mod + D, 6 * D, d.S, M, D);
  else
    layernorm_backward(dx, g.norm1_w, g.norm1_b, s.dh, c.x_in, p.norm1_w, c.mean1, c.rstd1, M, D);  // dx: grad of x_in
}

template void block_forward<float>(MatmulCtx&, BlockCache<float>&, float*, const BlockParams<float>&, const float*,
                                   const float*, const float*, const BlockDims&, bool);
template void block_forward<double>(MatmulCtx&, BlockCache<double>&, double*, const BlockParams<double>&,
                                    const double*, const double*, const double*, const BlockDims&, bool);
template void block_backward<float>(MatmulCtx&, float*, float*, const BlockParams<float>&,
                                    const BlockGradScratch<float>&, const BlockCache<float>&,
                                    const BlockParams<float>&, const float*, const BlockDims&);
template void block_backward<double>(MatmulCtx&, double*, double*, const BlockParams<double>&,
                                     const BlockGradScratch<double>&, const BlockCache<double>&,
                                     const BlockParams<double>&, const double*, const BlockDims&);

}  // namespace jwm
