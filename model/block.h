// block.h — one transformer block, forward and backward, AdaLN-modulated or plain, with optional RoPE.
// defines: BlockCache, BlockDims, block_forward, block_backward
//
// Note [One transformer block]: this is the only block implementation of jwm. The predictor's training
// pass keeps a BlockCache per block; its inference pass and the frozen encoders (vit_block_infer) run the
// same block_forward with a cache whose buffers alias one scratch (train=false), so nothing is written twice.
#pragma once
#include <cstdint>

#include "model/matmul.h"
#include "model/params.h"

namespace jwm {

// A rotation of q and k that is not the predictor's RoPE (DINOv3's 2-D patch RoPE): applied in place to
// q and k (B, H, L, Dh) right after the qkv split. Inference only.
struct QkRotate {
  void (*apply)(const void* ctx, float* x, int64_t B);
  const void* ctx;
};

struct BlockDims {
  int64_t B, T, S, D, H, F;  // L = T·S tokens per sample, M = B·L rows
  double eps;
  bool causal;
  bool rope;
  int64_t C, GH, GW;  // rope grid (rope = true)
  const QkRotate* qk_rotate = nullptr;
};

// Per-block activations. train: every pointer distinct and kept for backward.
// infer: ln1 = h1 = po = xa = ln2 = h2 = f2 may alias one (M, D) buffer, f1 = g1 one (M, F) buffer,
// prob unused (fused attention) or a scratch of attention_scratch_size() (reference); x_in/xa may be null.
template <class T>
struct BlockCache {
  T* x_in;          // (M, D) residual entering the block
  T *mean1, *rstd1;  // (M)
  T* ln1;           // (M, D) LN1 output
  T* h1;            // (M, D) modulated LN1 output (= ln1 when plain)
  T* qkv;           // (M, 3D)
  T *q, *k, *v;     // (B, H, L, Dh), q and k rotated
  T* prob;          // fused attention (default): row log-sum-exp (B, H, L) in training, unused in inference;
                    // reference attention (mm.attention_reference): probabilities (train) / scores scratch (infer)
  T* ao;            // (M, D) attention output, heads merged
  T* po;            // (M, D) attn.proj output
  T* xa;            // (M, D) residual after the attention branch
  T *mean2, *rstd2;  // (M)
  T* ln2;           // (M, D)
  T* h2;            // (M, D)
  T* f1;            // (M, F) fc1 output (pre-GELU)
  T* g1;            // (M, F) GELU output
  T* f2;            // (M, D) fc2 output
};

// Scratch for block_backward, shared by all blocks.
template <class T>
struct BlockGradScratch {
  T *dh, *dpo;        // (M, D)
  T *dq, *dk, *dv;    // (B, H, L, Dh)
  T* dqkv;            // (M, 3D)
  T *dg, *df;         // (M, F)
  T* attn;            // attention_scratch_size(); only the reference attention uses it
};

// x (M, D) in place. mod (B·T, 6D): AdaLN modulation per frame [shift_msa, scale_msa, gate_msa, shift_mlp,
// scale_mlp, gate_mlp], or null for a plain block. ls1, ls2 (D): LayerScale (encoders), or null.
template <class T>
void block_forward(MatmulCtx& mm, BlockCache<T>& c, T* x, const BlockParams<T>& p, const T* mod, const T* ls1,
                   const T* ls2, const BlockDims& d, bool train);

// dx (M, D): gradient of the block output in, gradient of the block input out (in place).
// Accumulates parameter gradients into g and the modulation gradient into dmod (B·T, 6D) (if mod).
template <class T>
void block_backward(MatmulCtx& mm, T* dx, T* dmod, const BlockParams<T>& g, const BlockGradScratch<T>& s,
                    const BlockCache<T>& c, const BlockParams<T>& p, const T* mod, const BlockDims& d);

}  // namespace jwm
