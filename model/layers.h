// layers.h — the layer functions every jwm network is built from (predictor and frozen ViT encoders).
// defines: linear_*, layernorm_*, gelu_*, silu_*, modulate_*, rope_*, attention_*, block_plain_*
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
//   prob:    training cache of the softmax probabilities, frame-block packed: for frame t the block
//            (B, H, S, (t+1)·S); null for inference. Blocks above the diagonal are never computed.
//   causal=false gives full bidirectional attention (then prob holds (B, H, L, L)).
template <class T>
void attention_forward(MatmulCtx& mm, T* out, T* prob, const T* q, const T* k, const T* v, int64_t B, int64_t H,
                       int64_t T_, int64_t S, int64_t Dh, bool causal);
template <class T>
void attention_backward(MatmulCtx& mm, T* dq, T* dk, T* dv, const T* dout, const T* prob, const T* q, const T* k,
                        const T* v, int64_t B, int64_t H, int64_t T_, int64_t S, int64_t Dh, bool causal);
// Elements of the prob cache for these dims.
int64_t attention_prob_size(int64_t B, int64_t H, int64_t T_, int64_t S, bool causal);

}  // namespace jwm
