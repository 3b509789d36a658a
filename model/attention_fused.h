// attention_fused.h — fused frame-causal multi-head attention, forward and backward (FlashAttention-style).
// defines: attention_fused_forward, attention_fused_backward, attention_fused_stats_size
//
// Note [Fused attention]: the same function as attention_forward/attention_backward of model/layers.h (which
// stay as the test oracle), computed one (sample, head) at a time by one thread:
//   * scores of a query tile against a key block live in an L1-sized buffer; the softmax is the online
//     recurrence (running row max m and sum l, output rescaled by exp(m_old − m_new)), so no (L × L)
//     probability tensor exists, in training or inference;
//   * training keeps only the row log-sum-exp lse = m + log l (B, H, L); backward recomputes each probability
//     block as exp(s − lse) and uses Δ_i = Σ_d dO_id · O_id (O = the forward output), as FlashAttention-2 does;
//   * a query of frame t loops over keys [0, (t+1)·S) only: blocks above the frame-causal diagonal are never
//     read, computed or counted; the last key block of a frame is masked column by column;
//   * the head width is zero-padded to a multiple of 16 inside the per-thread packed copies of q, k, v
//     (Dh = 25 → 32), so AVX-512 micro-kernels run on full vectors; padding is never written back;
//   * bf16 mode (float only): the forward products QKᵀ and PV use the AVX-512 BF16 dot-product instruction
//     (vdpbf16ps, bf16 pairs, fp32 accumulation); softmax, the output and the backward stay fp32.
// Each (b, h) is computed by one thread in a fixed order (dynamically assigned: a descheduled thread on a
// shared node does not hold the others back), so results do not depend on the thread count or schedule.
// FLOPs are counted into mm.stats as the oracle counts them (2 products forward, 4 backward, head width Dh,
// blocks on or below the diagonal); the backward's recomputation of QKᵀ and the padding are not counted.
#pragma once
#include <cstdint>

namespace jwm {

struct MatmulCtx;

// Where one call reads q, k and v: element (b, h, l, j) of q at q[b·sb + h·sh + l·sl + j], k and v alike, so the
// attention reads the qkv GEMM's output (B, L, 3, H, Dh) in place (attn_qkv_packed) instead of a split copy.
// With rope tables (rope_tables_get of model/layers.h), q and k rows are rotated as rope_forward does while the
// kernel packs them: the (B, H, L, Dh) rotated copies never exist.
template <class T>
struct AttnQkv {
  const T *q, *k, *v;
  int64_t sb, sh, sl;
  const T *rope_cs = nullptr, *rope_sn = nullptr;  // (L, 3, d) each, or null: no rotation
  int64_t rope_d = 0;
};
// q, k, v (B, H, L, Dh), already rotated
template <class T>
AttnQkv<T> attn_qkv_heads(const T* q, const T* k, const T* v, int64_t H, int64_t L, int64_t Dh) {
  return {q, k, v, H * L * Dh, L * Dh, Dh};
}
// qkv (B, L, 3·H·Dh) as the qkv linear writes it
template <class T>
AttnQkv<T> attn_qkv_packed(const T* qkv, int64_t H, int64_t L, int64_t Dh) {
  const int64_t D = H * Dh;
  return {qkv, qkv + D, qkv + 2 * D, L * 3 * D, Dh, 3 * D};
}

// lse (B, H, L): row log-sum-exp of the scaled scores; the whole backward cache of the attention.
int64_t attention_fused_stats_size(int64_t B, int64_t H, int64_t T_, int64_t S);

// out (B, L, H·Dh) = softmax(q kᵀ / √Dh, frame-causal) v, q, k, v (B, H, L, Dh), L = T·S.
// lse (B, H, L) written when non-null (training). causal=false: full attention over all L tokens.
template <class T>
void attention_fused_forward(MatmulCtx& mm, T* out, T* lse, const AttnQkv<T>& in, int64_t B, int64_t H, int64_t T_,
                             int64_t S, int64_t Dh, bool causal);
template <class T>
void attention_fused_forward(MatmulCtx& mm, T* out, T* lse, const T* q, const T* k, const T* v, int64_t B, int64_t H,
                             int64_t T_, int64_t S, int64_t Dh, bool causal) {
  attention_fused_forward(mm, out, lse, attn_qkv_heads(q, k, v, H, T_ * S, Dh), B, H, T_, S, Dh, causal);
}

// dq, dk, dv (B, H, L, Dh) += gradients, from dout (B, L, H·Dh), the forward output out (B, L, H·Dh) and lse.
// The inputs as the forward read them (same view, same rotation); the outputs are the gradients of the rotated
// q and k (apply rope_backward for the unrotated ones).
template <class T>
void attention_fused_backward(MatmulCtx& mm, T* dq, T* dk, T* dv, const T* dout, const T* out, const T* lse,
                              const AttnQkv<T>& in, int64_t B, int64_t H, int64_t T_, int64_t S, int64_t Dh,
                              bool causal);
template <class T>
void attention_fused_backward(MatmulCtx& mm, T* dq, T* dk, T* dv, const T* dout, const T* out, const T* lse,
                              const T* q, const T* k, const T* v, int64_t B, int64_t H, int64_t T_, int64_t S,
                              int64_t Dh, bool causal) {
  attention_fused_backward(mm, dq, dk, dv, dout, out, lse, attn_qkv_heads(q, k, v, H, T_ * S, Dh), B, H, T_, S, Dh,
                           causal);
}

}  // namespace jwm
