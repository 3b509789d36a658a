// half.h — the one fp32 <-> bfloat16 / IEEE float16 conversion of jwm (safetensors weights, bf16 matmul
// inputs, fp16/bf16 feature caches).
// defines: f32_to_bf16, bf16_to_f32, f32_to_f16, f16_to_f32, f16_to_f32_n, bf16_to_f32_n
//
// Round to nearest even everywhere; float16 keeps subnormals, inf and nan; nan stays (quiet) nan.
// Inline: the bf16 matmul packs every input element through f32_to_bf16.
#pragma once
#include <bit>
#include <cmath>
#include <cstdint>
#if defined(__F16C__) && defined(__AVX__)
#include <immintrin.h>
#endif

namespace jwm {

inline float bf16_to_f32(uint16_t h) { return std::bit_cast<float>(uint32_t(h) << 16); }

inline uint16_t f32_to_bf16(float f) {
  uint32_t u = std::bit_cast<uint32_t>(f);
  if ((u & 0x7fffffffu) > 0x7f800000u) return uint16_t((u >> 16) | 0x40);  // nan stays (quiet) nan
  u += 0x7fffu + ((u >> 16) & 1);                                          // round to nearest even
  return uint16_t(u >> 16);
}

inline float f16_to_f32(uint16_t h) {
  const uint32_t sign = uint32_t(h >> 15) << 31;
  const uint32_t exp = (h >> 10) & 0x1f;
  const uint32_t man = h & 0x3ff;
  uint32_t bits;
  if (exp == 0) {
    if (man == 0) {
      bits = sign;
    } else {  // subnormal: value = man · 2^-24, exact in float
      float v = float(man) * 0x1p-24f;
      return sign ? -v : v;
    }
  } else if (exp == 31) {
    bits = sign | 0x7f800000u | (man << 13);  // inf / nan (payload kept)
  } else {
    bits = sign | ((exp + 127 - 15) << 23) | (man << 13);
  }
  return std::bit_cast<float>(bits);
}

inline uint16_t f32_to_f16(float f) {
  uint32_t x = std::bit_cast<uint32_t>(f);
  uint16_t sign = uint16_t((x >> 16) & 0x8000u);
  uint32_t ax = x & 0x7fffffffu;
  if (ax > 0x7f800000u) return uint16_t(sign | 0x7e00u);  // nan
  if (ax >= 0x477ff000u) return uint16_t(sign | 0x7c00u);  // rounds to ≥ 65520 → inf
  if (ax < 0x38800000u) {                                   // below 2^-14: subnormal half (or zero)
    // value = ax_float; half subnormal unit = 2^-24, so the result is round(value · 2^24).
    float v = std::bit_cast<float>(ax) * 16777216.0f;  // exact (power-of-two scale, no overflow)
    float r = std::nearbyint(v);                         // default rounding mode: nearest even
    return uint16_t(sign | uint16_t(r));
  }
  uint32_t e = ((ax >> 23) - 112u) << 10;  // rebias 127 → 15
  uint32_t m = ax & 0x7fffffu;
  uint32_t h = e | (m >> 13);
  uint32_t rest = m & 0x1fffu;
  if (rest > 0x1000u || (rest == 0x1000u && (h & 1u))) ++h;  // carries into the exponent correctly
  return uint16_t(sign | h);
}

// out (n) float32 from n stored float16 bits.
inline void f16_to_f32_n(float* out, const uint16_t* src, int64_t n) {
  int64_t i = 0;
#if defined(__F16C__) && defined(__AVX__)
  // vcvtph2ps is exact (subnormals, inf, nan); 4x the scalar loop, which dominated loader reads.
  for (; i + 8 <= n; i += 8)
    _mm256_storeu_ps(out + i, _mm256_cvtph_ps(_mm_loadu_si128(reinterpret_cast<const __m128i*>(src + i))));
#endif
  for (; i < n; ++i) out[i] = f16_to_f32(src[i]);
}

// out (n) float32 from n stored bfloat16 bits.
inline void bf16_to_f32_n(float* out, const uint16_t* src, int64_t n) {
  for (int64_t i = 0; i < n; ++i) out[i] = bf16_to_f32(src[i]);
}

}  // namespace jwm
