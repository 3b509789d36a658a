// attention_fused.cpp — attention_fused_forward / attention_fused_backward (Note [Fused attention]).
// Generic loops for double (the finite-difference path) and AVX-512 / AVX2 micro-kernels for float (model/simd.h),
// on the same tiling, packing, masking and online-softmax code, so the double tests exercise the float path's
// structure.
#include "model/attention_fused.h"

#include <omp.h>

#include <algorithm>
#include <cmath>
#include <cstring>
#include <type_traits>
#include <vector>


#include "base/check.h"
#include "base/clock.h"
#include "base/half.h"
#include "model/fastmath.h"
#include "model/layers.h"
#include "model/matmul.h"
#include "model/simd.h"

namespace jwm {

namespace {

constexpr int64_t kBc = 128;   // keys per block: the (Rt, kBc) score tile is 16 KiB in fp32
constexpr int64_t kRtMax = 32;  // query rows per tile (a multiple of 8, the micro-kernels' row count)

int64_t round_up(int64_t a, int64_t m) { return (a + m - 1) / m * m; }

// Query tiling of one frame of S rows: nt tiles of Rt rows (Rt a multiple of 8, nt·Rt ≥ S, little waste).
struct QueryTiles {
  int64_t nt, Rt;
  explicit QueryTiles(int64_t S) {
    nt = (S + kRtMax - 1) / kRtMax;
    Rt = round_up((S + nt - 1) / nt, 8);
  }
};

// Per-thread packing buffers, grown on demand and kept (workers of the OpenMP pool persist).
template <class T>
T* thread_scratch(std::size_t n, int slot = 0) {
  thread_local std::vector<T> buf[2];  // slot 0: packs and tiles, slot 1: gathered head rows
  if (buf[slot].size() < n) buf[slot].resize(n);
  return buf[slot].data();
}

// ---------------------------------------------------------------------------------------------------
// Micro-kernels. Shapes: M rows (a multiple of 8), N columns (a multiple of 16), K the reduction.
//   abt: C[m][n]  = Σ_k A[m][k] · Bt[k][n]        (scores QKᵀ, dP = dO Vᵀ; B stored transposed)
//   ax:  C[m][n] += Σ_k A[m][k] · X[k][n]         (O += P V, dQ += dS K)
//   atx: C[j][n] += Σ_r A[r][j] · X[r][n], j < M  (dV += Pᵀ dO, dK += dSᵀ Q), K = rows r

template <class T>
void gen_abt(T* C, int64_t ldc, const T* A, int64_t lda, const T* Bt, int64_t ldb, int64_t M, int64_t N, int64_t K) {
  for (int64_t m = 0; m < M; ++m) {
    T* c = C + m * ldc;
    for (int64_t n = 0; n < N; ++n) c[n] = T(0);
    for (int64_t k = 0; k < K; ++k) {
      const T a = A[m * lda + k];
      const T* b = Bt + k * ldb;
      for (int64_t n = 0; n < N; ++n) c[n] += a * b[n];
    }
  }
}
template <class T>
void gen_ax(T* C, int64_t ldc, const T* A, int64_t lda, const T* X, int64_t ldx, int64_t M, int64_t N, int64_t K) {
  for (int64_t m = 0; m < M; ++m)
    for (int64_t k = 0; k < K; ++k) {
      const T a = A[m * lda + k];
      const T* x = X + k * ldx;
      for (int64_t n = 0; n < N; ++n) C[m * ldc + n] += a * x[n];
    }
}
template <class T>
void gen_atx(T* C, int64_t ldc, const T* A, int64_t lda, const T* X, int64_t ldx, int64_t M, int64_t N, int64_t K) {
  for (int64_t r = 0; r < K; ++r)
    for (int64_t j = 0; j < M; ++j) {
      const T a = A[r * lda + j];
      const T* x = X + r * ldx;
      for (int64_t n = 0; n < N; ++n) C[j * ldc + n] += a * x[n];
    }
}

#if defined(JWM_SIMD_W)
// Vector micro-kernels in model/simd.h's vf (AVX-512 or AVX2). Column counts are multiples of 16 (the padding
// of Geometry), so a 16-column unit is 16 / kSimdW registers. Tile shapes keep accumulators + operands within
// the 32 zmm / 16 ymm registers: AVX-512 8 rows × 32 columns (16 accumulators), AVX2 4 rows × 16 columns (8).
constexpr int kV16 = 16 / kSimdW;  // registers per 16 columns

template <int MR, int NV>
inline void f_abt_tile(float* C, int64_t ldc, const float* A, int64_t lda, const float* Bt, int64_t ldb, int64_t K) {
  vf acc[MR][NV];
  for (int r = 0; r < MR; ++r)
    for (int c = 0; c < NV; ++c) acc[r][c] = vzero();
  for (int64_t k = 0; k < K; ++k) {
    vf b[NV];
    for (int c = 0; c < NV; ++c) b[c] = vload(Bt + k * ldb + kSimdW * c);
    for (int r = 0; r < MR; ++r) {
      const vf a = vset1(A[r * lda + k]);
      for (int c = 0; c < NV; ++c) acc[r][c] = vfma(a, b[c], acc[r][c]);
    }
  }
  for (int r = 0; r < MR; ++r)
    for (int c = 0; c < NV; ++c) vstore(C + r * ldc + kSimdW * c, acc[r][c]);
}
void f_abt(float* C, int64_t ldc, const float* A, int64_t lda, const float* Bt, int64_t ldb, int64_t M, int64_t N,
           int64_t K) {
  if constexpr (kSimdW == 16) {
    for (int64_t m = 0; m < M; m += 8) {
      int64_t n = 0;
      for (; n + 32 <= N; n += 32) f_abt_tile<8, 2>(C + m * ldc + n, ldc, A + m * lda, lda, Bt + n, ldb, K);
      if (n < N) f_abt_tile<8, 1>(C + m * ldc + n, ldc, A + m * lda, lda, Bt + n, ldb, K);
    }
  } else {
    for (int64_t m = 0; m < M; m += 4)
      for (int64_t n = 0; n < N; n += 16)
        f_abt_tile<4, kV16>(C + m * ldc + n, ldc, A + m * lda, lda, Bt + n, ldb, K);
  }
}

// ax and atx are one kernel: C[m][n] += Σ_k a(m, k) · X[k][n] with a(m, k) = A[m·lda + k] (ax) or A[k·lda + m]
// (atx, A read transposed); the reduction runs over K rows of X either way.
template <bool AT, int MR, int NV>
inline void f_axs_tile(float* C, int64_t ldc, const float* A, int64_t lda, const float* X, int64_t ldx, int64_t K) {
  vf acc[MR][NV];
  for (int r = 0; r < MR; ++r)
    for (int v = 0; v < NV; ++v) acc[r][v] = vload(C + r * ldc + kSimdW * v);
  for (int64_t k = 0; k < K; ++k) {
    vf x[NV];
    for (int v = 0; v < NV; ++v) x[v] = vload(X + k * ldx + kSimdW * v);
    for (int r = 0; r < MR; ++r) {
      const vf a = vset1(AT ? A[k * lda + r] : A[r * lda + k]);
      for (int v = 0; v < NV; ++v) acc[r][v] = vfma(a, x[v], acc[r][v]);
    }
  }
  for (int r = 0; r < MR; ++r)
    for (int v = 0; v < NV; ++v) vstore(C + r * ldc + kSimdW * v, acc[r][v]);
}
template <bool AT, int MR, int NV>
void f_axs_rows(float* C, int64_t ldc, const float* A, int64_t lda, const float* X, int64_t ldx, int64_t M,
                int64_t K) {
  for (int64_t m = 0; m < M; m += MR)
    f_axs_tile<AT, MR, NV>(C + m * ldc, ldc, A + (AT ? m : m * lda), lda, X, ldx, K);
}
template <bool AT>
void f_axs(float* C, int64_t ldc, const float* A, int64_t lda, const float* X, int64_t ldx, int64_t M, int64_t N,
           int64_t K) {
  for (int64_t n = 0; n < N;) {
    if constexpr (kSimdW == 16) {
      const int64_t nv = std::min<int64_t>((N - n) / 16, 4);
      switch (nv) {
        case 1: f_axs_rows<AT, 8, 1>(C + n, ldc, A, lda, X + n, ldx, M, K); break;
        case 2: f_axs_rows<AT, 8, 2>(C + n, ldc, A, lda, X + n, ldx, M, K); break;
        case 3: f_axs_rows<AT, 4, 3>(C + n, ldc, A, lda, X + n, ldx, M, K); break;
        default: f_axs_rows<AT, 4, 4>(C + n, ldc, A, lda, X + n, ldx, M, K); break;
      }
      n += 16 * nv;
    } else if (N - n >= 32) {
      f_axs_rows<AT, 2, 4>(C + n, ldc, A, lda, X + n, ldx, M, K);
      n += 32;
    } else {
      f_axs_rows<AT, 4, 2>(C + n, ldc, A, lda, X + n, ldx, M, K);
      n += 16;
    }
  }
}
void f_ax(float* C, int64_t ldc, const float* A, int64_t lda, const float* X, int64_t ldx, int64_t M, int64_t N,
          int64_t K) {
  f_axs<false>(C, ldc, A, lda, X, ldx, M, N, K);
}
void f_atx(float* C, int64_t ldc, const float* A, int64_t lda, const float* X, int64_t ldx, int64_t M, int64_t N,
           int64_t K) {
  f_axs<true>(C, ldc, A, lda, X, ldx, M, N, K);
}
#endif

#if defined(__AVX512BF16__)
#define JWM_FUSED_BF16 1
inline uint16_t to_bf16(float x) { return f32_to_bf16(x); }  // base/half.h: round to nearest even
inline __m512 pair_bcast(const uint16_t* p) {  // (p[0], p[1]) in every 32-bit lane
  int32_t w;
  std::memcpy(&w, p, 4);
  return _mm512_castsi512_ps(_mm512_set1_epi32(w));
}
inline __m512 dp_bf16(__m512 acc, __m512 a, __m512 b) {
  return _mm512_dpbf16_ps(acc, (__m512bh)_mm512_castps_si512(a), (__m512bh)_mm512_castps_si512(b));
}

// abt with K in bf16 pairs: C[m][n] = Σ_p A[m][2p..2p+1] · B2[p][n][0..1]; A rows of bf16 (lda in elements),
// B2 pair-interleaved (ldb elements per pair row), NP pairs.
template <int MR, int NC>
inline void b_abt_tile(float* C, int64_t ldc, const uint16_t* A, int64_t lda, const uint16_t* B2, int64_t ldb,
                       int64_t NP) {
  __m512 acc[MR][NC];
  for (int r = 0; r < MR; ++r)
    for (int c = 0; c < NC; ++c) acc[r][c] = _mm512_setzero_ps();
  for (int64_t p = 0; p < NP; ++p) {
    __m512 b[NC];
    for (int c = 0; c < NC; ++c) b[c] = _mm512_loadu_ps(reinterpret_cast<const float*>(B2 + p * ldb + 32 * c));
    for (int r = 0; r < MR; ++r) {
      const __m512 a = pair_bcast(A + r * lda + 2 * p);
      for (int c = 0; c < NC; ++c) acc[r][c] = dp_bf16(acc[r][c], a, b[c]);
    }
  }
  for (int r = 0; r < MR; ++r)
    for (int c = 0; c < NC; ++c) _mm512_storeu_ps(C + r * ldc + 16 * c, acc[r][c]);
}
void b_abt(float* C, int64_t ldc, const uint16_t* A, int64_t lda, const uint16_t* B2, int64_t ldb, int64_t M,
           int64_t N, int64_t NP) {
  for (int64_t m = 0; m < M; m += 8) {
    int64_t n = 0;
    for (; n + 32 <= N; n += 32) b_abt_tile<8, 2>(C + m * ldc + n, ldc, A + m * lda, lda, B2 + 2 * n, ldb, NP);
    if (n < N) b_abt_tile<8, 1>(C + m * ldc + n, ldc, A + m * lda, lda, B2 + 2 * n, ldb, NP);
  }
}
// ax with K in bf16 pairs: C[m][n] += Σ_p A[m][2p..2p+1] · X2[p][n][0..1].
template <int MR, int NV>
inline void b_ax_tile(float* C, int64_t ldc, const uint16_t* A, int64_t lda, const uint16_t* X2, int64_t ldx,
                      int64_t NP) {
  __m512 acc[MR][NV];
  for (int r = 0; r < MR; ++r)
    for (int v = 0; v < NV; ++v) acc[r][v] = _mm512_loadu_ps(C + r * ldc + 16 * v);
  for (int64_t p = 0; p < NP; ++p) {
    __m512 x[NV];
    for (int v = 0; v < NV; ++v) x[v] = _mm512_loadu_ps(reinterpret_cast<const float*>(X2 + p * ldx + 32 * v));
    for (int r = 0; r < MR; ++r) {
      const __m512 a = pair_bcast(A + r * lda + 2 * p);
      for (int v = 0; v < NV; ++v) acc[r][v] = dp_bf16(acc[r][v], a, x[v]);
    }
  }
  for (int r = 0; r < MR; ++r)
    for (int v = 0; v < NV; ++v) _mm512_storeu_ps(C + r * ldc + 16 * v, acc[r][v]);
}
template <int MR, int NV>
void b_ax_rows(float* C, int64_t ldc, const uint16_t* A, int64_t lda, const uint16_t* X2, int64_t ldx, int64_t M,
               int64_t NP) {
  for (int64_t m = 0; m < M; m += MR) b_ax_tile<MR, NV>(C + m * ldc, ldc, A + m * lda, lda, X2, ldx, NP);
}
void b_ax(float* C, int64_t ldc, const uint16_t* A, int64_t lda, const uint16_t* X2, int64_t ldx, int64_t M, int64_t N,
          int64_t NP) {
  for (int64_t n = 0; n < N;) {
    const int64_t nv = std::min<int64_t>((N - n) / 16, 4);
    switch (nv) {
      case 1: b_ax_rows<8, 1>(C + n, ldc, A, lda, X2 + 2 * n, ldx, M, NP); break;
      case 2: b_ax_rows<8, 2>(C + n, ldc, A, lda, X2 + 2 * n, ldx, M, NP); break;
      case 3: b_ax_rows<4, 3>(C + n, ldc, A, lda, X2 + 2 * n, ldx, M, NP); break;
      default: b_ax_rows<4, 4>(C + n, ldc, A, lda, X2 + 2 * n, ldx, M, NP); break;
    }
    n += 16 * nv;
  }
}
// fp32 row → bf16 row (n a multiple of 16)
inline void row_to_bf16(uint16_t* dst, const float* src, int64_t n) {
  for (int64_t c = 0; c < n; c += 16)
    _mm256_storeu_si256(reinterpret_cast<__m256i*>(dst + c), (__m256i)_mm512_cvtneps_pbh(_mm512_loadu_ps(src + c)));
}
#endif

template <class T>
void k_abt(T* C, int64_t ldc, const T* A, int64_t lda, const T* Bt, int64_t ldb, int64_t M, int64_t N, int64_t K) {
#if defined(JWM_SIMD_W)
  if constexpr (std::is_same_v<T, float>) return f_abt(C, ldc, A, lda, Bt, ldb, M, N, K);
#endif
  gen_abt(C, ldc, A, lda, Bt, ldb, M, N, K);
}
template <class T>
void k_ax(T* C, int64_t ldc, const T* A, int64_t lda, const T* X, int64_t ldx, int64_t M, int64_t N, int64_t K) {
#if defined(JWM_SIMD_W)
  if constexpr (std::is_same_v<T, float>) return f_ax(C, ldc, A, lda, X, ldx, M, N, K);
#endif
  gen_ax(C, ldc, A, lda, X, ldx, M, N, K);
}
template <class T>
void k_atx(T* C, int64_t ldc, const T* A, int64_t lda, const T* X, int64_t ldx, int64_t M, int64_t N, int64_t K) {
#if defined(JWM_SIMD_W)
  if constexpr (std::is_same_v<T, float>) return f_atx(C, ldc, A, lda, X, ldx, M, N, K);
#endif
  gen_atx(C, ldc, A, lda, X, ldx, M, N, K);
}

// One online-softmax step on a score row s (jbp columns, the first jb valid): m, l updated, s overwritten by
// exp(s − m_new) (0 on masked columns); returns the rescale factor exp(m_old − m_new) of earlier blocks.
template <class T>
T online_row(T* s, int64_t jbp, int64_t jb, T& m, T& l) {
#if defined(JWM_SIMD_W)
  if constexpr (std::is_same_v<T, float>) {
    vf mx = vset1(-INFINITY);
    for (int64_t c = 0; c < jbp; c += kSimdW) mx = vmax_first(mx, vload(s + c), jb - c);
    const float mnew = std::max(m, vhmax(mx));
    const vf vm = vset1(mnew);
    vf sum = vzero();
    for (int64_t c = 0; c < jbp; c += kSimdW) {
      const vf p = vkeep(vexp(vsub(vload(s + c), vm)), jb - c);
      vstore(s + c, p);
      sum = vadd(sum, p);
    }
    const float alpha = exp_fast(m - mnew);
    l = l * alpha + vhsum(sum);
    m = mnew;
    return alpha;
  }
#endif
  T mx = m;
  for (int64_t c = 0; c < jb; ++c) mx = std::max(mx, s[c]);
  T sum = 0;
  for (int64_t c = 0; c < jbp; ++c) {
    s[c] = c < jb ? exp_any(s[c] - mx) : T(0);
    sum += s[c];
  }
  const T alpha = exp_any(m - mx);
  l = l * alpha + sum;
  m = mx;
  return alpha;
}

// Backward on one row: p = exp(s − lse) (0 on masked columns) into s; dp ← p ⊙ (dp − Δ).
template <class T>
void recompute_row(T* s, T* dp, int64_t jbp, int64_t jb, T lse, T delta) {
#if defined(JWM_SIMD_W)
  if constexpr (std::is_same_v<T, float>) {
    const vf vl = vset1(lse), vd = vset1(delta);
    for (int64_t c = 0; c < jbp; c += kSimdW) {
      const vf p = vkeep(vexp(vsub(vload(s + c), vl)), jb - c);
      vstore(s + c, p);
      vstore(dp + c, vmul(p, vsub(vload(dp + c), vd)));
    }
    return;
  }
#endif
  for (int64_t c = 0; c < jbp; ++c) {
    const T p = c < jb ? exp_any(s[c] - lse) : T(0);
    s[c] = p;
    dp[c] = p * (dp[c] - delta);
  }
}

template <class T>
void scale_row(T* x, int64_t n, T a) {
  for (int64_t i = 0; i < n; ++i) x[i] *= a;
}

// Layout of one (b, h): L tokens; frames of S rows (full attention: one frame of L rows).
struct Geometry {
  int64_t Tf, S, L, Dh, Dhp, Lkp, Lqp;
  QueryTiles qt;
  Geometry(int64_t T_, int64_t S_, int64_t Dh_, bool causal)
      : Tf(causal ? T_ : 1), S(causal ? S_ : T_ * S_), L(T_ * S_), Dh(Dh_), Dhp(round_up(Dh_, 16)),
        Lkp(round_up(T_ * S_, 16)), Lqp(0), qt(causal ? S_ : T_ * S_) {
    Lqp = (Tf - 1) * S + qt.nt * qt.Rt;
  }
  int64_t keys(int64_t t) const { return (t + 1) * S; }
};

// dst (rows_pad, Dhp) = a · src (rows, Dh) with zero padding of columns and of rows ≥ rows.
template <class T>
void pack_rows(T* dst, const T* src, int64_t rows, int64_t rows_pad, int64_t Dh, int64_t Dhp, T a) {
  for (int64_t l = 0; l < rows_pad; ++l) {
    T* d = dst + l * Dhp;
    if (l < rows)
      for (int64_t j = 0; j < Dh; ++j) d[j] = a * src[l * Dh + j];
    else
      for (int64_t j = 0; j < Dh; ++j) d[j] = T(0);
    for (int64_t j = Dh; j < Dhp; ++j) d[j] = T(0);
  }
}
// dst (Dh, Lp) = srcᵀ, src (rows, Dh), columns ≥ rows zero.
template <class T>
void pack_transposed(T* dst, const T* src, int64_t rows, int64_t Lp, int64_t Dh) {
  for (int64_t j = 0; j < Dh; ++j) {
    T* d = dst + j * Lp;
    for (int64_t l = 0; l < rows; ++l) d[l] = src[l * Dh + j];
    for (int64_t l = rows; l < Lp; ++l) d[l] = T(0);
  }
}

double flops_per_product(int64_t B, int64_t H, const Geometry& g) {
  // 2·rows·keys·Dh per (b, h, frame), summed over frames: keys of frame t are (t + 1)·S
  return 2.0 * double(B * H) * double(g.S) * double(g.S) * double(g.Tf * (g.Tf + 1) / 2) * double(g.Dh);
}



// bf16 copies of one head for the dot-product kernels (only in bf16 mode): rows of bf16 with the head width
// padded to a pair, and pair-interleaved transposes (two consecutive reduction indices per 32-bit lane).
struct Bf16Packs {
  uint16_t *rows = nullptr, *T2 = nullptr, *X2 = nullptr, *P = nullptr;
};
#if defined(JWM_FUSED_BF16)
// dst (rows_pad, Dq2) = bf16(a · src), src (rows, Dh)
void pack_rows_bf16(uint16_t* dst, const float* src, int64_t rows, int64_t rows_pad, int64_t Dh, int64_t Dq2, float a) {
  for (int64_t l = 0; l < rows_pad; ++l)
    for (int64_t j = 0; j < Dq2; ++j) dst[l * Dq2 + j] = l < rows && j < Dh ? to_bf16(a * src[l * Dh + j]) : 0;
}
// dst[p][l][e] = bf16(src[l][2p + e]): (Dq2/2, Lp, 2) — the B operand of b_abt, reduction over the head width
void pack_t2_bf16(uint16_t* dst, const float* src, int64_t rows, int64_t Lp, int64_t Dh, int64_t Dq2) {
  for (int64_t p = 0; p < Dq2 / 2; ++p)
    for (int64_t l = 0; l < Lp; ++l)
      for (int64_t e = 0; e < 2; ++e)
        dst[(p * Lp + l) * 2 + e] = l < rows && 2 * p + e < Dh ? to_bf16(src[l * Dh + 2 * p + e]) : 0;
}
// dst[l/2][d][l%2] = bf16(src[l][d]): (Lp/2, Dhp, 2) — the X operand of b_ax, reduction over tokens
void pack_x2_bf16(uint16_t* dst, const float* src, int64_t rows, int64_t Lp, int64_t Dh, int64_t Dhp) {
  for (int64_t l = 0; l < Lp; ++l)
    for (int64_t d = 0; d < Dhp; ++d)
      dst[((l / 2) * Dhp + d) * 2 + (l & 1)] = l < rows && d < Dh ? to_bf16(src[l * Dh + d]) : 0;
}
#endif

// bf16 mode on a CPU without AVX512-BF16: the fp32 kernels on operands rounded to bf16 at the points where the
// native kernels round them (products of bf16 values are exact in fp32): bf16's numbers, not its speed.
template <class T>
bool emulate_bf16(const MatmulCtx& mm) {
#if defined(JWM_FUSED_BF16)
  (void)mm;
  return false;
#else
  return std::is_same_v<T, float> && mm.precision == Precision::bf16;
#endif
}
template <class T>
void round_bf16(T* x, int64_t n) {
  if constexpr (std::is_same_v<T, float>)
    for (int64_t i = 0; i < n; ++i) x[i] = bf16_round(x[i]);
}

template <class T>
bool use_bf16(const MatmulCtx& mm) {
#if defined(JWM_FUSED_BF16)
  return std::is_same_v<T, float> && mm.precision == Precision::bf16;
#else
  (void)mm;
  return false;
#endif
}

// The (L, Dh) rows of q, k, v of one (b, h) of a view: pointers into it when they are contiguous and unrotated,
// else gathered (q and k rotated) into a per-thread scratch — per head, in cache, instead of a split and a RoPE
// pass over all of q, k, v.
template <class T>
struct HeadRows {
  const T *q, *k, *v;
  HeadRows(const AttnQkv<T>& in, int64_t b, int64_t h, int64_t L, int64_t Dh) {
    T* dst = thread_scratch<T>(std::size_t(3 * L * Dh), 1);  // (3, L, Dh)
    q = gather(dst, in.q, in, b, h, L, Dh, in.rope_cs != nullptr);
    k = gather(dst + L * Dh, in.k, in, b, h, L, Dh, in.rope_cs != nullptr);
    v = gather(dst + 2 * L * Dh, in.v, in, b, h, L, Dh, false);
  }
  static const T* gather(T* dst, const T* base, const AttnQkv<T>& in, int64_t b, int64_t h, int64_t L, int64_t Dh,
                         bool rotate) {
    const T* src = base + b * in.sb + h * in.sh;
    if (in.sl == Dh && !rotate) return src;
    for (int64_t l = 0; l < L; ++l) {
      T* r = dst + l * Dh;
      std::memcpy(r, src + l * in.sl, sizeof(T) * std::size_t(Dh));
      if (rotate) rope_row(r, in.rope_cs + l * 3 * in.rope_d, in.rope_sn + l * 3 * in.rope_d, in.rope_d, false);
    }
    return dst;
  }
};

}  // namespace

int64_t attention_fused_stats_size(int64_t B, int64_t H, int64_t T_, int64_t S) { return B * H * T_ * S; }

template <class T>
void attention_fused_forward(MatmulCtx& mm, T* out, T* lse, const AttnQkv<T>& in, int64_t B, int64_t H, int64_t T_,
                             int64_t S, int64_t Dh, bool causal) {
  JWM_CHECK(B > 0 && H > 0 && T_ > 0 && S > 0 && Dh > 0, "fused attention: bad dims B={} H={} T={} S={} Dh={}", B, H,
            T_, S, Dh);
  const double t0 = now_s();
  const Geometry g(T_, S, Dh, causal);
  const int64_t D = H * Dh, L = g.L, Dhp = g.Dhp, Rt = g.qt.Rt, Lkp = g.Lkp, Lqp = g.Lqp;
  [[maybe_unused]] const int64_t Dq2 = round_up(Dh, 2);  // bf16 kernels only
  const T scale = T(1.0 / std::sqrt(double(Dh)));
  const bool bf = use_bf16<T>(mm), emu = emulate_bf16<T>(mm);
#pragma omp parallel for schedule(dynamic, 1)  // a (b, h) per task: balanced under load, same bits
  for (int64_t bh = 0; bh < B * H; ++bh) {
    const int64_t b = bh / H, h = bh % H;
    const std::size_t nQ = std::size_t(Lqp * Dhp), nK = std::size_t(Dh * Lkp), nV = std::size_t(Lkp * Dhp);
    const std::size_t nf = bf ? 0 : nQ + nK + nV;
    T* Qp = thread_scratch<T>(nf + std::size_t(Rt * kBc + Rt * Dhp + 2 * Rt));
    T* KT = Qp + nQ;                // (Dh, Lkp)
    T* Vp = KT + nK;                // (Lkp, Dhp)
    T* sc = Qp + nf;                // (Rt, kBc) scores / probabilities of one block
    T* oacc = sc + Rt * kBc;        // (Rt, Dhp) unnormalized output
    T* mrow = oacc + Rt * Dhp;      // (Rt) running max
    T* lrow = mrow + Rt;            // (Rt) running sum
    const HeadRows<T> hr(in, b, h, L, Dh);
    const T *qh = hr.q, *kh = hr.k, *vh = hr.v;  // (L, Dh) each
    Bf16Packs pk;
    if (!bf) {
      pack_rows(Qp, qh, L, Lqp, Dh, Dhp, scale);
      pack_transposed(KT, kh, L, Lkp, Dh);
      pack_rows(Vp, vh, L, Lkp, Dh, Dhp, T(1));
      if (emu) round_bf16(Qp, int64_t(nQ + nK + nV));  // q·scale, k, v: as pack_rows_bf16 / pack_*2_bf16
    } else {
#if defined(JWM_FUSED_BF16)
      if constexpr (std::is_same_v<T, float>) {
        pk.rows = thread_scratch<uint16_t>(std::size_t(Lqp * Dq2 + Dq2 * Lkp + Lkp * Dhp + Rt * kBc));
        pk.T2 = pk.rows + Lqp * Dq2;  // (Dq2/2, Lkp, 2) k
        pk.X2 = pk.T2 + Dq2 * Lkp;    // (Lkp/2, Dhp, 2) v
        pk.P = pk.X2 + Lkp * Dhp;     // (Rt, kBc) bf16 probabilities
        pack_rows_bf16(pk.rows, qh, L, Lqp, Dh, Dq2, scale);
        pack_t2_bf16(pk.T2, kh, L, Lkp, Dh, Dq2);
        pack_x2_bf16(pk.X2, vh, L, Lkp, Dh, Dhp);
      }
#endif
    }
    for (int64_t t = 0; t < g.Tf; ++t) {
      const int64_t nk = g.keys(t);
      for (int64_t ti = 0; ti < g.qt.nt; ++ti) {
        const int64_t i0 = t * g.S + ti * Rt;                 // first query row of the tile
        const int64_t nr = std::min(Rt, (t + 1) * g.S - i0);  // valid rows
        if (nr <= 0) break;
        for (int64_t r = 0; r < Rt; ++r) mrow[r] = -INFINITY, lrow[r] = T(0);
        std::memset(oacc, 0, sizeof(T) * std::size_t(Rt * Dhp));
        for (int64_t j0 = 0; j0 < nk; j0 += kBc) {
          const int64_t jb = std::min(kBc, nk - j0), jbp = round_up(jb, 16);
          if (!bf) {
            k_abt(sc, kBc, Qp + i0 * Dhp, Dhp, KT + j0, Lkp, Rt, jbp, Dh);
          } else {
#if defined(JWM_FUSED_BF16)
            if constexpr (std::is_same_v<T, float>)
              b_abt(sc, kBc, pk.rows + i0 * Dq2, Dq2, pk.T2 + 2 * j0, 2 * Lkp, Rt, jbp, Dq2 / 2);
#endif
          }
          for (int64_t r = 0; r < Rt; ++r) {
            const T alpha = online_row(sc + r * kBc, jbp, jb, mrow[r], lrow[r]);
            if (j0 > 0) scale_row(oacc + r * Dhp, Dhp, alpha);
          }
          if (!bf) {
            if (emu) round_bf16(sc, Rt * kBc);  // P, as row_to_bf16 (the row sums above stay fp32)
            k_ax(oacc, Dhp, sc, kBc, Vp + j0 * Dhp, Dhp, Rt, Dhp, jbp);
          } else {
#if defined(JWM_FUSED_BF16)
            if constexpr (std::is_same_v<T, float>) {
              for (int64_t r = 0; r < Rt; ++r) row_to_bf16(pk.P + r * kBc, sc + r * kBc, jbp);
              b_ax(oacc, Dhp, pk.P, kBc, pk.X2 + j0 * Dhp, 2 * Dhp, Rt, Dhp, jbp / 2);
            }
#endif
          }
        }
        for (int64_t r = 0; r < nr; ++r) {
          const T inv = T(1) / lrow[r];
          T* o = out + (b * L + i0 + r) * D + h * Dh;
          for (int64_t j = 0; j < Dh; ++j) o[j] = oacc[r * Dhp + j] * inv;
          if (lse) lse[bh * L + i0 + r] = mrow[r] + std::log(lrow[r]);
        }
      }
    }
  }
  mm.stats.calls += 1;
  mm.stats.flops += 2 * flops_per_product(B, H, g);
  mm.stats.attention_seconds += now_s() - t0;
}

template <class T>
void attention_fused_backward(MatmulCtx& mm, T* dq, T* dk, T* dv, const T* dout, const T* out, const T* lse,
                              const AttnQkv<T>& in, int64_t B, int64_t H, int64_t T_, int64_t S, int64_t Dh,
                              bool causal) {
  JWM_CHECK(B > 0 && H > 0 && T_ > 0 && S > 0 && Dh > 0, "fused attention: bad dims B={} H={} T={} S={} Dh={}", B, H,
            T_, S, Dh);
  const double t0 = now_s();
  const Geometry g(T_, S, Dh, causal);
  const int64_t D = H * Dh, L = g.L, Dhp = g.Dhp, Rt = g.qt.Rt, Lkp = g.Lkp, Lqp = g.Lqp;
  [[maybe_unused]] const int64_t Dq2 = round_up(Dh, 2);  // bf16 kernels only
  const T scale = T(1.0 / std::sqrt(double(Dh)));
  // bf16 mode: the score recomputation (same kernel as the forward, so the same scores the lse was taken of),
  // dP = dO·Vᵀ and dQ = dS·K use the bf16 dot products; dV and dK (reductions over query rows) stay fp32.
  const bool bf = use_bf16<T>(mm), emu = emulate_bf16<T>(mm);
#pragma omp parallel for schedule(dynamic, 1)  // a (b, h) per task: balanced under load, same bits
  for (int64_t bh = 0; bh < B * H; ++bh) {
    const int64_t b = bh / H, h = bh % H;
    const std::size_t nQ = std::size_t(Lqp * Dhp), nT = std::size_t(Dh * Lkp), nP = std::size_t(Lkp * Dhp);
    const std::size_t nE = emu ? 2 * nQ + std::size_t(Rt * kBc) : 0;  // emulated bf16: rounded q, dO, dS
    T* Qp = thread_scratch<T>(2 * nQ + 2 * nT + 3 * nP + std::size_t(2 * Rt * kBc + Rt * Dhp + Lqp) + nE);
    T* dOp = Qp + nQ;              // (Lqp, Dhp) dout of this head
    T* KT = dOp + nQ;              // (Dh, Lkp)
    T* VT = KT + nT;               // (Dh, Lkp)
    T* Kp = VT + nT;               // (Lkp, Dhp)
    T* dKa = Kp + nP;              // (Lkp, Dhp) dk accumulator (of the scaled scores: dk = dSᵀ·(scale·q))
    T* dVa = dKa + nP;             // (Lkp, Dhp)
    T* sc = dVa + nP;              // (Rt, kBc) scores → probabilities
    T* dp = sc + Rt * kBc;         // (Rt, kBc) dP → dS
    T* dQa = dp + Rt * kBc;        // (Rt, Dhp)
    T* delta = dQa + Rt * Dhp;     // (Lqp) Δ_i = Σ_d dO_id · O_id
    T* QpR = delta + Lqp;          // (Lqp, Dhp) emulated bf16 only: bf16(scale·q) for the score recomputation
    T* dOpR = QpR + nQ;            // (Lqp, Dhp) bf16(dO) for dP
    T* dSr = dOpR + nQ;            // (Rt, kBc) bf16(dS) for dQ
    const HeadRows<T> hr(in, b, h, L, Dh);
    const T *qh = hr.q, *kh = hr.k, *vh = hr.v;  // (L, Dh) each
    pack_rows(Qp, qh, L, Lqp, Dh, Dhp, scale);
    if (!bf) {
      pack_transposed(KT, kh, L, Lkp, Dh);
      pack_transposed(VT, vh, L, Lkp, Dh);
      pack_rows(Kp, kh, L, Lkp, Dh, Dhp, T(1));
    }
    for (int64_t l = 0; l < Lqp; ++l) {
      T* d = dOp + l * Dhp;
      std::memset(d, 0, sizeof(T) * std::size_t(Dhp));
      delta[l] = T(0);
      if (l >= L) continue;
      const T* go = dout + (b * L + l) * D + h * Dh;
      const T* o = out + (b * L + l) * D + h * Dh;
      T s = 0;
      for (int64_t j = 0; j < Dh; ++j) {
        d[j] = go[j];
        s += go[j] * o[j];
      }
      delta[l] = s;
    }
    if (emu) {  // the operands the native kernels round; Qp, dOp and dS keep fp32 for dK and dV as there
      round_bf16(KT, int64_t(2 * nT + nP));  // KT, VT, Kp
      std::copy(Qp, Qp + nQ, QpR), round_bf16(QpR, int64_t(nQ));
      std::copy(dOp, dOp + nQ, dOpR), round_bf16(dOpR, int64_t(nQ));
    }
    // bf16 packs: q rows, dO rows, kᵀ and vᵀ pair-interleaved over the head width, k pair-interleaved over tokens
    [[maybe_unused]] uint16_t *Qb = nullptr, *dOb = nullptr, *KT2 = nullptr, *VT2 = nullptr, *K2 = nullptr,
                     *dSb = nullptr;
#if defined(JWM_FUSED_BF16)
    if constexpr (std::is_same_v<T, float>)
      if (bf) {
        Qb = thread_scratch<uint16_t>(std::size_t(2 * Lqp * Dq2 + 2 * Dq2 * Lkp + Lkp * Dhp + Rt * kBc));
        dOb = Qb + Lqp * Dq2, KT2 = dOb + Lqp * Dq2, VT2 = KT2 + Dq2 * Lkp, K2 = VT2 + Dq2 * Lkp, dSb = K2 + Lkp * Dhp;
        pack_rows_bf16(Qb, qh, L, Lqp, Dh, Dq2, scale);
        for (int64_t l = 0; l < Lqp; ++l)
          for (int64_t j = 0; j < Dq2; ++j) dOb[l * Dq2 + j] = j < Dh ? to_bf16(dOp[l * Dhp + j]) : 0;
        pack_t2_bf16(KT2, kh, L, Lkp, Dh, Dq2);
        pack_t2_bf16(VT2, vh, L, Lkp, Dh, Dq2);
        pack_x2_bf16(K2, kh, L, Lkp, Dh, Dhp);
      }
#endif
    std::memset(dKa, 0, sizeof(T) * 2 * nP);
    for (int64_t t = 0; t < g.Tf; ++t) {
      const int64_t nk = g.keys(t);
      for (int64_t ti = 0; ti < g.qt.nt; ++ti) {
        const int64_t i0 = t * g.S + ti * Rt;
        const int64_t nr = std::min(Rt, (t + 1) * g.S - i0);
        if (nr <= 0) break;
        std::memset(dQa, 0, sizeof(T) * std::size_t(Rt * Dhp));
        for (int64_t j0 = 0; j0 < nk; j0 += kBc) {
          const int64_t jb = std::min(kBc, nk - j0), jbp = round_up(jb, 16);
          if (!bf) {
            k_abt(sc, kBc, (emu ? QpR : Qp) + i0 * Dhp, Dhp, KT + j0, Lkp, Rt, jbp, Dh);
            k_abt(dp, kBc, (emu ? dOpR : dOp) + i0 * Dhp, Dhp, VT + j0, Lkp, Rt, jbp, Dh);
          } else {
#if defined(JWM_FUSED_BF16)
            if constexpr (std::is_same_v<T, float>) {
              b_abt(sc, kBc, Qb + i0 * Dq2, Dq2, KT2 + 2 * j0, 2 * Lkp, Rt, jbp, Dq2 / 2);
              b_abt(dp, kBc, dOb + i0 * Dq2, Dq2, VT2 + 2 * j0, 2 * Lkp, Rt, jbp, Dq2 / 2);
            }
#endif
          }
          for (int64_t r = 0; r < nr; ++r)
            recompute_row(sc + r * kBc, dp + r * kBc, jbp, jb, lse[bh * L + i0 + r], delta[i0 + r]);
          for (int64_t r = nr; r < Rt; ++r) {  // rows past the frame: no contribution
            std::memset(sc + r * kBc, 0, sizeof(T) * std::size_t(jbp));
            std::memset(dp + r * kBc, 0, sizeof(T) * std::size_t(jbp));
          }
          k_atx(dVa + j0 * Dhp, Dhp, sc, kBc, dOp + i0 * Dhp, Dhp, jbp, Dhp, nr);
          if (!bf) {
            if (emu) std::copy(dp, dp + Rt * kBc, dSr), round_bf16(dSr, Rt * kBc);
            k_ax(dQa, Dhp, emu ? dSr : dp, kBc, Kp + j0 * Dhp, Dhp, Rt, Dhp, jbp);
          } else {
#if defined(JWM_FUSED_BF16)
            if constexpr (std::is_same_v<T, float>) {
              for (int64_t r = 0; r < Rt; ++r) row_to_bf16(dSb + r * kBc, dp + r * kBc, jbp);
              b_ax(dQa, Dhp, dSb, kBc, K2 + j0 * Dhp, 2 * Dhp, Rt, Dhp, jbp / 2);
            }
#endif
          }
          k_atx(dKa + j0 * Dhp, Dhp, dp, kBc, Qp + i0 * Dhp, Dhp, jbp, Dhp, nr);
        }
        for (int64_t r = 0; r < nr; ++r) {
          T* o = dq + (bh * L + i0 + r) * Dh;
          for (int64_t j = 0; j < Dh; ++j) o[j] += scale * dQa[r * Dhp + j];
        }
      }
    }
    for (int64_t l = 0; l < L; ++l) {
      T* ok = dk + (bh * L + l) * Dh;
      T* ov = dv + (bh * L + l) * Dh;
      for (int64_t j = 0; j < Dh; ++j) {
        ok[j] += dKa[l * Dhp + j];
        ov[j] += dVa[l * Dhp + j];
      }
    }
  }
  mm.stats.calls += 1;
  mm.stats.flops += 4 * flops_per_product(B, H, g);
  mm.stats.attention_seconds += now_s() - t0;
}

template void attention_fused_forward<float>(MatmulCtx&, float*, float*, const AttnQkv<float>&, int64_t, int64_t,
                                             int64_t, int64_t, int64_t, bool);
template void attention_fused_forward<double>(MatmulCtx&, double*, double*, const AttnQkv<double>&, int64_t, int64_t,
                                              int64_t, int64_t, int64_t, bool);
template void attention_fused_backward<float>(MatmulCtx&, float*, float*, float*, const float*, const float*,
                                              const float*, const AttnQkv<float>&, int64_t, int64_t, int64_t, int64_t,
                                              int64_t, bool);
template void attention_fused_backward<double>(MatmulCtx&, double*, double*, double*, const double*, const double*,
                                               const double*, const AttnQkv<double>&, int64_t, int64_t, int64_t,
                                               int64_t, int64_t, bool);

}  // namespace jwm
