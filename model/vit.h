// vit.h — the standard pre-norm ViT block, shared by the frozen encoders (DINOv2/DINOv3, model/encoder_*)
// and the plain (non-AdaLN) predictor blocks. Written once; see Note [One transformer block].
// defines: VitBlockWeights, vit_block_scratch_floats, vit_block_infer
//
//   x = x + ls1 ⊙ proj(attn(LN1(x)))
//   x = x + ls2 ⊙ fc2(gelu(fc1(LN2(x))))
// with qkv fused (3·D, D) rows [q; k; v] as timm / torch.hub DINOv2 store it (HF's separate
// query/key/value are concatenated at load). ls1/ls2 (LayerScale) may be null (= 1).
#pragma once
#include <cstdint>

#include "model/matmul.h"

namespace jwm {

struct VitBlockWeights {
  const float *norm1_w, *norm1_b;  // (D)
  const float *qkv_w, *qkv_b;      // (3D, D), (3D)
  const float *proj_w, *proj_b;    // (D, D), (D)
  const float* ls1;                // (D) or null
  const float *norm2_w, *norm2_b;  // (D)
  const float *fc1_w, *fc1_b;      // (F, D), (F)
  const float *fc2_w, *fc2_b;      // (D, F), (D)
  const float* ls2;                // (D) or null
};

// RoPE token grid of a frame (predictor blocks): C conditioning tokens then GH×GW patches. Null = no RoPE.
struct RopeGrid {
  int64_t C, GH, GW;
};

// Floats of scratch one vit_block_infer call needs for these dims (T_ frames of S tokens, L = T_·S).
int64_t vit_block_scratch_floats(int64_t B, int64_t T_, int64_t S, int64_t D, int64_t H, int64_t F, bool causal);

// In place on x (B, L, D). T_ frames of S tokens each (L = T_·S); causal selects frame-causal attention,
// otherwise full attention over all L tokens (encoders: T_ = 1, S = L). scratch: vit_block_scratch_floats.
// qk_rotate: another rotation of q and k (DINOv3's patch RoPE, model/block.h), or null.
struct QkRotate;
void vit_block_infer(MatmulCtx& mm, float* x, float* scratch, const VitBlockWeights& w, int64_t B, int64_t T_,
                     int64_t S, int64_t D, int64_t H, int64_t F, double eps, bool causal, const RopeGrid* rope,
                     const QkRotate* qk_rotate = nullptr);

}  // namespace jwm
