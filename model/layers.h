// layers.h — the layer functions every jwm network is built from (predictor and frozen ViT encoders).
// defines: linear_*, layernorm_*, gelu_*, silu_*, attention_*, rope_*, qkv_split_* (the transformer block built
//          from them: model/block.h)
//
// Conventions (see model/dims.h for the letters):
//   * A layer is a pair of free functions: outputs and caches first, then inputs, then params, dims last.
//   * Forward overwrites its outputs. Backward ACCUMULATES (+=) into every d-buffer it is given, so a
//     zero-grad is one memset of the gradient arena. A null d-pointer means "not needed", skip it.
//   * Every function is a template on the scalar (float for real work, double for finite-difference
//     checks). float matmuls go through oneDNN (model/matmul.h); double matmuls use the plain reference.
//   * Row-major everywhere. Linear weights are stored (out, in) like torch.nn.Linear.
#pragma once
#include <cstdint>

namespace jwm {

struct MatmulCtx;  // model/matmul.h: oneDNN primitive cache + precision mode

// out (M, O) = inp (M, I) · w (O, I)ᵀ + b (O).  b may be null.
template <class T>
void linear_forward(MatmulCtx& mm, T* out, const T* inp, const T* w, const T* b, int64_t M, int64_t I, int64_t O);
// dinp (M, I) += dout · w ; dw (O, I) += doutᵀ · inp ; db (O) += Σ_m dout.
template <class T>
void linear_backward(MatmulCtx& mm, T* dinp, T* dw, T* db, const T* dout, const T* inp, const T* w, int64_t M, int64_t I,
                     int64_t O);

// out (M, C) = (inp − mean) · rstd ⊙ w + b over the last axis; mean, rstd (M) are the backward cache.
// w, b may be null (no affine). eps as torch.nn.LayerNorm.
template <class T>
void layernorm_forward(T* out, T* mean, T* rstd, const T* inp, const T* w, const T* b, int64_t M, int64_t C, double eps);
template <class T>
void layernorm_backward(T* dinp, T* dw, T* db, const T* dout, const T* inp, const T* w, const T* mean, const T* rstd,
                        int64_t M, int64_t C);

// LayerNorm and the AdaLN modulation in one pass over inp (M, C): ln = LN(inp) ⊙ w + b, then
// h = ln ⊙ (1 + scale) + shift, where scale and shift are the rows of the row's frame f = m / rows_per_frame
// (scale + f·mod_stride, C values each). ln may be null (inference keeps h only); h is the same either way.
template <class T>
void layernorm_modulate_forward(T* ln, T* h, T* mean, T* rstd, const T* inp, const T* w, const T* b, const T* scale,
                                const T* shift, int64_t mod_stride, int64_t rows_per_frame, int64_t M, int64_t C,
                                double eps);
// Its backward in one pass, from dh (M, C): dscale, dshift (frame rows as above) += Σ_frame dh ⊙ ln, Σ dh; then the
// LayerNorm backward of dln = dh ⊙ (1 + scale): dinp += …, dw, db += … (as layernorm_backward).
template <class T>
void layernorm_modulate_backward(T* dinp, T* dw, T* db, T* dscale, T* dshift, const T* dh, const T* inp, const T* w,
                                 const T* mean, const T* rstd, const T* ln, const T* scale, int64_t mod_stride,
                                 int64_t rows_per_frame, int64_t M, int64_t C);

// Exact (erf) GELU, torch.nn.GELU(approximate='none').
template <class T>
void gelu_forward(T* out, const T* inp, int64_t n);
template <class T>
void gelu_backward(T* dinp, const T* dout, const T* inp, int64_t n);

template <class T>
void silu_forward(T* out, const T* inp, int64_t n);
template <class T>
void silu_backward(T* dinp, const T* dout, const T* inp, int64_t n);

// Frame-causal multi-head attention on pre-split heads.
//   q, k, v: (B, H, L, Dh) with L = T·S (S tokens per frame).
//   out:     (B, L, H·Dh)   (heads merged, ready for the output projection)
//   prob:    training (keep=true): the softmax probabilities, frame-block packed — per batch b and frame t
//            a block (H, S, (t+1)·S); attention_prob_size() floats. Blocks above the diagonal are never
//            computed. Inference (keep=false): a scratch of attention_scratch_size() floats, reused.
//   causal=false gives full bidirectional attention over all L tokens.
template <class T>
void attention_forward(MatmulCtx& mm, T* out, T* prob, const T* q, const T* k, const T* v, int64_t B, int64_t H,
                       int64_t T_, int64_t S, int64_t Dh, bool causal, bool keep);
// dq, dk, dv (B, H, L, Dh) += ...; scratch: attention_scratch_size() floats.
template <class T>
void attention_backward(MatmulCtx& mm, T* dq, T* dk, T* dv, T* scratch, const T* dout, const T* prob, const T* q,
                        const T* k, const T* v, int64_t B, int64_t H, int64_t T_, int64_t S, int64_t Dh, bool causal);
int64_t attention_prob_size(int64_t B, int64_t H, int64_t T_, int64_t S, bool causal);
int64_t attention_scratch_size(int64_t H, int64_t T_, int64_t S);

// RoPE as the reference's rotate_queries_or_keys, in place on x (B, H, L, Dh), L = T·(C + GH·GW):
// per head, channels [0,d) rotate by the frame index, [d,2d) by the row, [2d,3d) by the column·GH/GW,
// d = 2·((Dh/3)/2); the C conditioning tokens of each frame rotate [0,d) by the frame index only.
// rope_backward applies the transpose (the rotation is not orthogonal: see docs/predictor.md §6).
template <class T>
void rope_forward(T* x, int64_t B, int64_t H, int64_t T_, int64_t C, int64_t GH, int64_t GW, int64_t Dh);
template <class T>
void rope_backward(T* dx, int64_t B, int64_t H, int64_t T_, int64_t C, int64_t GH, int64_t GW, int64_t Dh);

// The rotation of one token's row r (Dh) in place: cs, sn (3, d) are its rows of the tables below.
template <class T>
inline void rope_row(T* r, const T* cs, const T* sn, int64_t d, bool transpose) {
  for (int s = 0; s < 3; ++s) {
    T* u = r + s * d;
    const T* c = cs + s * d;
    const T* sv = sn + s * d;
    for (int64_t j = 0; j < d; j += 2) {
      const T a = u[j], bb = u[j + 1];
      if (!transpose) {
        // out_k = x_k·C_k + y_k·S_k with y = (−x_{2j+1}, x_{2j})
        u[j] = a * c[j] - bb * sv[j];
        u[j + 1] = bb * c[j + 1] + a * sv[j + 1];
      } else {
        u[j] = a * c[j] + bb * sv[j + 1];
        u[j + 1] = bb * c[j + 1] - a * sv[j];
      }
    }
  }
}
// The tables rope_forward uses: cos and sin (L, 3, d) each, d = rope_width(Dh) (0: RoPE leaves x unchanged).
// They belong to the calling thread (built once per grid); pass the pointers, not the call, into parallel code.
inline int64_t rope_width(int64_t Dh) { return 2 * ((Dh / 3) / 2); }
template <class T>
void rope_tables_get(const T** cs, const T** sn, int64_t T_, int64_t C, int64_t GH, int64_t GW, int64_t Dh);

// qkv (B, L, 3, H, Dh) → q, k, v (B, H, L, Dh), and the accumulating reverse.
template <class T>
void qkv_split_forward(T* q, T* k, T* v, const T* qkv, int64_t B, int64_t L, int64_t H, int64_t Dh);
template <class T>
void qkv_split_backward(T* dqkv, const T* dq, const T* dk, const T* dv, int64_t B, int64_t L, int64_t H, int64_t Dh);

}  // namespace jwm
