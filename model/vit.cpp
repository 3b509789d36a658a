// vit.cpp — vit_block_infer: the encoders' entry to the one block implementation (Note [One transformer block]).
#include "model/vit.h"

#include "base/check.h"
#include "model/block.h"
#include "model/layers.h"

namespace jwm {

int64_t vit_block_scratch_floats(int64_t B, int64_t T_, int64_t S, int64_t D, int64_t H, int64_t F, bool causal) {
  const int64_t M = B * T_ * S;
  const int64_t attn = causal ? attention_scratch_size(H, T_, S) : attention_scratch_size(H, 1, T_ * S);
  // ln/h/po/f2 (M,D) + qkv (M,3D) + q,k,v (3·M·D) + ao (M,D) + f1/g1 (M,F) + scores + mean/rstd unused
  return M * (D + 3 * D + 3 * D + D + F) + attn;
}

void vit_block_infer(MatmulCtx& mm, float* x, float* scratch, const VitBlockWeights& w, int64_t B, int64_t T_,
                     int64_t S, int64_t D, int64_t H, int64_t F, double eps, bool causal, const RopeGrid* rope,
                     const QkRotate* qk_rotate) {
  JWM_CHECK(D % H == 0, "vit block: width {} not divisible by heads {}", D, H);
  if (rope)
    JWM_CHECK(rope->C + rope->GH * rope->GW == S, "vit block: rope grid {}+{}x{} != {} tokens per frame", rope->C,
              rope->GH, rope->GW, S);
  const int64_t M = B * T_ * S;
  BlockCache<float> c{};
  float* p = scratch;
  c.ln1 = c.h1 = c.po = c.ln2 = c.h2 = c.f2 = p;  // (M, D), reused stage by stage
  p += M * D;
  c.qkv = p;  // (M, 3D)
  p += M * 3 * D;
  c.q = p;  // (B, H, L, Dh) each
  c.k = p + M * D;
  c.v = p + 2 * M * D;
  p += 3 * M * D;
  c.ao = p;  // (M, D)
  p += M * D;
  c.f1 = c.g1 = p;  // (M, F)
  p += M * F;
  c.prob = p;  // scores scratch
  BlockParams<float> bp{};
  bp.norm1_w = const_cast<float*>(w.norm1_w), bp.norm1_b = const_cast<float*>(w.norm1_b);
  bp.qkv_w = const_cast<float*>(w.qkv_w), bp.qkv_b = const_cast<float*>(w.qkv_b);
  bp.proj_w = const_cast<float*>(w.proj_w), bp.proj_b = const_cast<float*>(w.proj_b);
  bp.norm2_w = const_cast<float*>(w.norm2_w), bp.norm2_b = const_cast<float*>(w.norm2_b);
  bp.fc1_w = const_cast<float*>(w.fc1_w), bp.fc1_b = const_cast<float*>(w.fc1_b);
  bp.fc2_w = const_cast<float*>(w.fc2_w), bp.fc2_b = const_cast<float*>(w.fc2_b);
  BlockDims d{B, T_, S, D, H, F, eps, causal, rope != nullptr, rope ? rope->C : 0, rope ? rope->GH : 0,
              rope ? rope->GW : 0, qk_rotate};
  block_forward(mm, c, x, bp, (const float*)nullptr, w.ls1, w.ls2, d, /*train=*/false);
}

}  // namespace jwm
