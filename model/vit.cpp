// vit.cpp — the inference pass of the standard pre-norm ViT block (Note [One transformer block]):
// the frozen encoders and the plain predictor blocks at planning time both run exactly this code.
#include "model/vit.h"

#include "model/check.h"
#include "model/layers.h"

namespace jwm {

int64_t vit_block_scratch_floats(int64_t B, int64_t T_, int64_t S, int64_t D, int64_t H, int64_t F, bool causal) {
  const int64_t L = T_ * S;
  const int64_t attn = causal ? attention_scratch_size(H, T_, S) : attention_scratch_size(H, 1, L);
  // ln (B,L,D) + qkv (B,L,3D) + q,k,v (3·B,L,D) + attn out (B,L,D) + mlp hidden (B,L,F) + scores
  return B * L * (D + 3 * D + 3 * D + D + F) + attn;
}

void vit_block_infer(MatmulCtx& mm, float* x, float* scratch, const VitBlockWeights& w, int64_t B, int64_t T_,
                     int64_t S, int64_t D, int64_t H, int64_t F, double eps, bool causal, const RopeGrid* rope) {
  JWM_CHECK(D % H == 0, "vit block: width {} not divisible by heads {}", D, H);
  const int64_t L = T_ * S, M = B * L, Dh = D / H;
  float* ln = scratch;          // (B, L, D)
  float* qkv = ln + M * D;      // (B, L, 3D)
  float* q = qkv + M * 3 * D;   // (B, H, L, Dh)
  float* k = q + M * D;         // (B, H, L, Dh)
  float* v = k + M * D;         // (B, H, L, Dh)
  float* ao = v + M * D;        // (B, L, D)
  float* hid = ao + M * D;      // (B, L, F)
  float* sc = hid + M * F;      // attention scores scratch
  float* y = ln;                // (B, L, D) projections reuse ln once it is consumed

  layernorm_forward(ln, (float*)nullptr, (float*)nullptr, x, w.norm1_w, w.norm1_b, M, D, eps);
  linear_forward(mm, qkv, ln, w.qkv_w, w.qkv_b, M, D, 3 * D);
  qkv_split_forward(q, k, v, qkv, B, L, H, Dh);
  if (rope) {
    JWM_CHECK(rope->C + rope->GH * rope->GW == S, "vit block: rope grid {}+{}x{} != {} tokens per frame", rope->C,
              rope->GH, rope->GW, S);
    rope_forward(q, B, H, T_, rope->C, rope->GH, rope->GW, Dh);
    rope_forward(k, B, H, T_, rope->C, rope->GH, rope->GW, Dh);
  }
  attention_forward(mm, ao, sc, q, k, v, B, H, T_, S, Dh, causal, /*keep=*/false);
  linear_forward(mm, y, ao, w.proj_w, w.proj_b, M, D, D);
#pragma omp parallel for schedule(static)
  for (int64_t m = 0; m < M; ++m)
    for (int64_t c = 0; c < D; ++c) x[m * D + c] += (w.ls1 ? w.ls1[c] : 1.0f) * y[m * D + c];

  layernorm_forward(ln, (float*)nullptr, (float*)nullptr, x, w.norm2_w, w.norm2_b, M, D, eps);
  linear_forward(mm, hid, ln, w.fc1_w, w.fc1_b, M, D, F);
  gelu_forward(hid, hid, M * F);
  linear_forward(mm, y, hid, w.fc2_w, w.fc2_b, M, F, D);
#pragma omp parallel for schedule(static)
  for (int64_t m = 0; m < M; ++m)
    for (int64_t c = 0; c < D; ++c) x[m * D + c] += (w.ls2 ? w.ls2[c] : 1.0f) * y[m * D + c];
}

}  // namespace jwm
