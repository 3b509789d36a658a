// preprocess.cpp — torch-exact separable resampling tables, the DINO frame transform and pos-emb resampling.
#include "model/preprocess.h"

#include <algorithm>
#include <cmath>

#include "base/check.h"

namespace jwm {
namespace {

// torch's cubic_convolution1/2 (UpSample.h), A = −0.75 for the plain bicubic kernel.
float cubic1(float x, float A) { return ((A + 2) * x - (A + 3)) * x * x + 1; }
float cubic2(float x, float A) { return ((A * x - 5 * A) * x + 8 * A) * x - 4 * A; }

// The antialias filters of torch's _upsample_*_aa kernels (support 1 and 2 before widening).
float aa_triangle(float x) {
  x = std::fabs(x);
  return x < 1.0f ? 1.0f - x : 0.0f;
}
float aa_keys(float x) {  // a = −0.5 (Catmull-Rom), as PIL
  const float a = -0.5f;
  x = std::fabs(x);
  if (x < 1.0f) return ((a + 2.0f) * x - (a + 3.0f)) * x * x + 1.0f;
  if (x < 2.0f) return (((x - 5.0f) * x + 8.0f) * x - 4.0f) * a;
  return 0.0f;
}

}  // namespace

ResampleTable resample_table(ResampleMode mode, int64_t in, int64_t out, double scale_factor) {
  JWM_CHECK(in > 0 && out > 0, "resample_table: sizes must be positive, got in={} out={}", in, out);
  if (scale_factor > 0)
    JWM_CHECK(static_cast<int64_t>(std::floor(static_cast<double>(in) * scale_factor)) == out,
              "resample_table: scale_factor {} maps {} to {}, not {}", scale_factor, in,
              static_cast<int64_t>(std::floor(static_cast<double>(in) * scale_factor)), out);
  // area_pixel_compute_scale (align_corners=False): 1/scale_factor if given, else in/out, in float.
  const float s = scale_factor > 0 ? static_cast<float>(1.0 / scale_factor) : static_cast<float>(in) / static_cast<float>(out);
  ResampleTable t;
  t.in = in;
  t.out = out;
  auto clampi = [&](int64_t i) { return static_cast<int32_t>(std::clamp<int64_t>(i, 0, in - 1)); };
  if (mode == ResampleMode::bilinear) {
    t.taps = 2;
    t.idx.resize(out * 2);
    t.w.resize(out * 2);
    for (int64_t d = 0; d < out; ++d) {
      float src = s * (static_cast<float>(d) + 0.5f) - 0.5f;
      if (src < 0) src = 0;
      const int64_t i0 = static_cast<int64_t>(src);
      const int64_t i1 = i0 + (i0 < in - 1 ? 1 : 0);
      const float l1 = src - static_cast<float>(i0);
      t.idx[d * 2] = clampi(i0);
      t.idx[d * 2 + 1] = clampi(i1);
      t.w[d * 2] = 1.0f - l1;
      t.w[d * 2 + 1] = l1;
    }
    return t;
  }
  if (mode == ResampleMode::bicubic) {
    const float A = -0.75f;
    t.taps = 4;
    t.idx.resize(out * 4);
    t.w.resize(out * 4);
    for (int64_t d = 0; d < out; ++d) {
      const float src = s * (static_cast<float>(d) + 0.5f) - 0.5f;  // cubic: no clamp at 0
      const float fl = std::floor(src);
      const int64_t i = static_cast<int64_t>(fl);
      const float x = src - fl;
      const float w[4] = {cubic2(x + 1.0f, A), cubic1(x, A), cubic1(1.0f - x, A), cubic2(2.0f - x, A)};
      for (int j = 0; j < 4; ++j) {
        t.idx[d * 4 + j] = clampi(i - 1 + j);
        t.w[d * 4 + j] = w[j];
      }
    }
    return t;
  }
  // Antialiased (torch _compute_weights_aa): support widens with the downscale factor.
  const bool cubic = mode == ResampleMode::bicubic_aa;
  const float interp = cubic ? 4.0f : 2.0f;
  const float support = s >= 1.0f ? (interp * 0.5f) * s : interp * 0.5f;
  const float invscale = s >= 1.0f ? 1.0f / s : 1.0f;
  t.taps = static_cast<int64_t>(std::ceil(support)) * 2 + 1;
  t.idx.assign(out * t.taps, 0);
  t.w.assign(out * t.taps, 0.0f);
  for (int64_t d = 0; d < out; ++d) {
    const float center = s * (static_cast<float>(d) + 0.5f);
    const int64_t xmin = std::max<int64_t>(static_cast<int64_t>(center - support + 0.5f), 0);
    const int64_t xsize = std::min<int64_t>(static_cast<int64_t>(center + support + 0.5f), in) - xmin;
    JWM_CHECK(xsize >= 1 && xsize <= t.taps, "resample_table: internal tap count {} for in={} out={}", xsize, in, out);
    float total = 0;
    for (int64_t j = 0; j < xsize; ++j) {
      const float arg = (static_cast<float>(j + xmin) - center + 0.5f) * invscale;
      const float w = cubic ? aa_keys(arg) : aa_triangle(arg);
      t.w[d * t.taps + j] = w;
      total += w;
    }
    for (int64_t j = 0; j < t.taps; ++j) {
      t.idx[d * t.taps + j] = clampi(j < xsize ? xmin + j : xmin);
      if (j < xsize && total != 0.0f) t.w[d * t.taps + j] /= total;
    }
  }
  return t;
}

void resample_apply(float* out, const float* inp, const ResampleTable& ty, const ResampleTable& tx, int64_t C) {
  const int64_t IH = ty.in, IW = tx.in, OH = ty.out, OW = tx.out;
  std::vector<float> rows(OH * IW);  // (OH, IW) one channel after the vertical pass
  for (int64_t c = 0; c < C; ++c) {
    const float* src = inp + c * IH * IW;
    for (int64_t o = 0; o < OH; ++o) {
      float* r = rows.data() + o * IW;
      std::fill(r, r + IW, 0.0f);
      for (int64_t j = 0; j < ty.taps; ++j) {
        const float w = ty.w[o * ty.taps + j];
        if (w == 0.0f) continue;
        const float* s = src + static_cast<int64_t>(ty.idx[o * ty.taps + j]) * IW;
        for (int64_t x = 0; x < IW; ++x) r[x] += w * s[x];
      }
    }
    float* dst = out + c * OH * OW;
    for (int64_t o = 0; o < OH; ++o) {
      const float* r = rows.data() + o * IW;
      for (int64_t x = 0; x < OW; ++x) {
        float acc = 0;
        for (int64_t j = 0; j < tx.taps; ++j) acc += tx.w[x * tx.taps + j] * r[tx.idx[x * tx.taps + j]];
        dst[o * OW + x] = acc;
      }
    }
  }
}

void preprocess_frame(float* out, const uint8_t* rgb, int H, int W, int R, const float mean[3], const float std[3]) {
  JWM_CHECK(H > 0 && W > 0 && R > 0, "preprocess_frame: bad sizes H={} W={} R={}", H, W, R);
  std::vector<float> chw(3 * static_cast<int64_t>(H) * W);  // (3, H, W) in [0, 1]
  const int64_t HW = static_cast<int64_t>(H) * W;
  for (int64_t p = 0; p < HW; ++p)
    for (int c = 0; c < 3; ++c) chw[c * HW + p] = static_cast<float>(rgb[p * 3 + c]) / 255.0f;
  const int64_t RR = static_cast<int64_t>(R) * R;
  if (H == R && W == R) {
    std::copy(chw.begin(), chw.end(), out);  // torch's interpolate is the identity at equal size
  } else {
    const ResampleTable ty = resample_table(ResampleMode::bilinear, H, R), tx = resample_table(ResampleMode::bilinear, W, R);
    resample_apply(out, chw.data(), ty, tx, 3);
  }
  for (int c = 0; c < 3; ++c)
    for (int64_t p = 0; p < RR; ++p) out[c * RR + p] = (out[c * RR + p] - mean[c]) / std[c];
}

const char* pos_interp_name(PosInterp p) {
  switch (p) {
    case PosInterp::hub_offset: return "hub_offset";
    case PosInterp::size: return "size";
    case PosInterp::size_antialias: return "size_antialias";
  }
  return "?";
}

PosInterp pos_interp_parse(const std::string& s) {
  if (s == "hub_offset") return PosInterp::hub_offset;
  if (s == "size") return PosInterp::size;
  if (s == "size_antialias") return PosInterp::size_antialias;
  JWM_FAIL("unknown position-embedding interpolation '{}': expected hub_offset, size or size_antialias", s);
}

void pos_embed_interpolate(float* out, const float* pos, int64_t M, int64_t gh, int64_t gw, int64_t D, PosInterp mode) {
  if (gh == M && gw == M) {
    std::copy(pos, pos + M * M * D, out);
    return;
  }
  ResampleTable ty, tx;
  if (mode == PosInterp::hub_offset) {
    // torch.hub: sx = (w0 + 0.1)/M applies to dim 2 (rows), sy to dim 3 (columns).
    ty = resample_table(ResampleMode::bicubic, M, gh, (static_cast<double>(gh) + 0.1) / static_cast<double>(M));
    tx = resample_table(ResampleMode::bicubic, M, gw, (static_cast<double>(gw) + 0.1) / static_cast<double>(M));
  } else {
    const ResampleMode m = mode == PosInterp::size ? ResampleMode::bicubic : ResampleMode::bicubic_aa;
    ty = resample_table(m, M, gh);
    tx = resample_table(m, M, gw);
  }
  // The table is (M·M, D) token-major; resample_apply wants channel-major planes.
  std::vector<float> planes(D * M * M), res(D * gh * gw);  // (D, M, M), (D, gh, gw)
  for (int64_t p = 0; p < M * M; ++p)
    for (int64_t d = 0; d < D; ++d) planes[d * M * M + p] = pos[p * D + d];
  resample_apply(res.data(), planes.data(), ty, tx, D);
  for (int64_t p = 0; p < gh * gw; ++p)
    for (int64_t d = 0; d < D; ++d) out[p * D + d] = res[d * gh * gw + p];
}

}  // namespace jwm
