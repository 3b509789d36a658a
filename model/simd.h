// simd.h — the float vector the hand-written kernels (fused attention, fused elementwise passes) are written in:
// one register of the widest ISA this build targets, AVX-512 (16 lanes) or AVX2 + FMA (8 lanes). Kernels are
// written once against these functions and choose their tile shapes from kSimdW (16 zmm vs 16 ymm registers
// decide how many accumulators fit). Without either ISA JWM_SIMD_W is undefined and callers keep their generic
// loops. vexp is exp_fast of model/fastmath.h lane-wise (same constants, same rounding: equal results).
// defines: JWM_SIMD_W, vf, kSimdW, vzero, vset1, vload, vstore, vadd, vsub, vmul, vdiv, vmax, vmin, vfma, vabs,
//          vcopysign, vexp, verf, vkeep, vmax_first, vhmax, vhsum
#pragma once
#include <cstdint>

#if defined(__AVX512F__) || (defined(__AVX2__) && defined(__FMA__))
#include <immintrin.h>
#endif

namespace jwm {

#if defined(__AVX512F__)
#define JWM_SIMD_W 16
using vf = __m512;
constexpr int kSimdW = 16;
inline vf vzero() { return _mm512_setzero_ps(); }
inline vf vset1(float x) { return _mm512_set1_ps(x); }
inline vf vload(const float* p) { return _mm512_loadu_ps(p); }
inline void vstore(float* p, vf v) { _mm512_storeu_ps(p, v); }
inline vf vadd(vf a, vf b) { return _mm512_add_ps(a, b); }
inline vf vsub(vf a, vf b) { return _mm512_sub_ps(a, b); }
inline vf vmul(vf a, vf b) { return _mm512_mul_ps(a, b); }
inline vf vmax(vf a, vf b) { return _mm512_max_ps(a, b); }
inline vf vmin(vf a, vf b) { return _mm512_min_ps(a, b); }
inline vf vfma(vf a, vf b, vf c) { return _mm512_fmadd_ps(a, b, c); }  // a·b + c
inline vf vround(vf x) { return _mm512_roundscale_ps(x, _MM_FROUND_TO_NEAREST_INT | _MM_FROUND_NO_EXC); }
inline vf vpow2i(vf p, vf n) { return _mm512_scalef_ps(p, n); }  // p · 2^n, n integral
inline __mmask16 lanes_below(int64_t left) {
  return left >= 16 ? __mmask16(0xFFFF) : left <= 0 ? __mmask16(0) : __mmask16((1u << left) - 1u);
}
inline vf vkeep(vf v, int64_t left) { return _mm512_maskz_mov_ps(lanes_below(left), v); }  // lanes ≥ left → 0
inline vf vmax_first(vf acc, vf v, int64_t left) {  // max on the first `left` lanes only
  return _mm512_mask_max_ps(acc, lanes_below(left), acc, v);
}
inline vf vdiv(vf a, vf b) { return _mm512_div_ps(a, b); }
inline vf vabs(vf x) { return _mm512_castsi512_ps(_mm512_andnot_si512(_mm512_set1_epi32(INT32_MIN), _mm512_castps_si512(x))); }
inline vf vcopysign(vf mag, vf sgn) {  // |mag| with the sign of sgn (mag ≥ 0)
  return _mm512_castsi512_ps(_mm512_or_si512(_mm512_castps_si512(mag),
                                             _mm512_and_si512(_mm512_set1_epi32(INT32_MIN), _mm512_castps_si512(sgn))));
}
inline float vhmax(vf v) { return _mm512_reduce_max_ps(v); }
inline float vhsum(vf v) { return _mm512_reduce_add_ps(v); }
#elif defined(__AVX2__) && defined(__FMA__)
#define JWM_SIMD_W 8
using vf = __m256;
constexpr int kSimdW = 8;
inline vf vzero() { return _mm256_setzero_ps(); }
inline vf vset1(float x) { return _mm256_set1_ps(x); }
inline vf vload(const float* p) { return _mm256_loadu_ps(p); }
inline void vstore(float* p, vf v) { _mm256_storeu_ps(p, v); }
inline vf vadd(vf a, vf b) { return _mm256_add_ps(a, b); }
inline vf vsub(vf a, vf b) { return _mm256_sub_ps(a, b); }
inline vf vmul(vf a, vf b) { return _mm256_mul_ps(a, b); }
inline vf vmax(vf a, vf b) { return _mm256_max_ps(a, b); }
inline vf vmin(vf a, vf b) { return _mm256_min_ps(a, b); }
inline vf vfma(vf a, vf b, vf c) { return _mm256_fmadd_ps(a, b, c); }
inline vf vround(vf x) { return _mm256_round_ps(x, _MM_FROUND_TO_NEAREST_INT | _MM_FROUND_NO_EXC); }
// p · 2^n by adding n to the exponent field, as exp_fast does (n ∈ [−126, 127] for exp's clamped range)
inline vf vpow2i(vf p, vf n) {
  const __m256i e = _mm256_slli_epi32(_mm256_add_epi32(_mm256_cvtps_epi32(n), _mm256_set1_epi32(127)), 23);
  return _mm256_mul_ps(p, _mm256_castsi256_ps(e));
}
inline vf lanes_below(int64_t left) {
  const float l = left >= 8 ? 8.0f : left <= 0 ? 0.0f : float(left);
  return _mm256_cmp_ps(_mm256_setr_ps(0, 1, 2, 3, 4, 5, 6, 7), _mm256_set1_ps(l), _CMP_LT_OQ);
}
inline vf vkeep(vf v, int64_t left) { return _mm256_and_ps(lanes_below(left), v); }
inline vf vmax_first(vf acc, vf v, int64_t left) { return _mm256_blendv_ps(acc, _mm256_max_ps(acc, v), lanes_below(left)); }
inline vf vdiv(vf a, vf b) { return _mm256_div_ps(a, b); }
inline vf vabs(vf x) { return _mm256_andnot_ps(_mm256_set1_ps(-0.0f), x); }
inline vf vcopysign(vf mag, vf sgn) { return _mm256_or_ps(mag, _mm256_and_ps(_mm256_set1_ps(-0.0f), sgn)); }
inline float vhmax(vf v) {
  __m128 m = _mm_max_ps(_mm256_castps256_ps128(v), _mm256_extractf128_ps(v, 1));
  m = _mm_max_ps(m, _mm_movehl_ps(m, m));
  m = _mm_max_ss(m, _mm_movehdup_ps(m));
  return _mm_cvtss_f32(m);
}
inline float vhsum(vf v) {
  __m128 s = _mm_add_ps(_mm256_castps256_ps128(v), _mm256_extractf128_ps(v, 1));
  s = _mm_add_ps(s, _mm_movehl_ps(s, s));
  s = _mm_add_ss(s, _mm_movehdup_ps(s));
  return _mm_cvtss_f32(s);
}
#endif

#if defined(JWM_SIMD_W)
// exp_fast lane-wise: clamp, n = round(x / ln 2), Cody–Waite reduction, the degree-6 polynomial, scale by 2^n
inline vf vexp(vf x) {
  x = vmin(vmax(x, vset1(-87.3f)), vset1(88.7f));
  const vf n = vround(vmul(x, vset1(1.44269504088896341f)));
  vf r = vfma(n, vset1(-0.693145751953125f), x);
  r = vfma(n, vset1(-1.428606765330187e-06f), r);
  vf p = vset1(1.3981999507e-3f);
  p = vfma(p, r, vset1(8.3334519073e-3f));
  p = vfma(p, r, vset1(4.1665795894e-2f));
  p = vfma(p, r, vset1(1.6666665459e-1f));
  p = vfma(p, r, vset1(5.0000001201e-1f));
  p = vfma(vmul(p, r), r, vadd(r, vset1(1.0f)));
  return vpow2i(p, n);
}
// erf_fast of model/layers.cpp lane-wise: Abramowitz & Stegun 7.1.26, |error| < 1.5e-7
inline vf verf(vf x) {
  const vf ax = vabs(x);
  const vf t = vdiv(vset1(1.0f), vfma(vset1(0.3275911f), ax, vset1(1.0f)));
  vf p = vfma(t, vset1(1.061405429f), vset1(-1.453152027f));
  p = vfma(t, p, vset1(1.421413741f));
  p = vfma(t, p, vset1(-0.284496736f));
  p = vfma(t, p, vset1(0.254829592f));
  p = vmul(t, p);
  const vf r = vsub(vset1(1.0f), vmul(p, vexp(vmul(vsub(vzero(), ax), ax))));
  return vcopysign(r, x);
}
#endif

}  // namespace jwm
