// test_preprocess.cpp — resampling tables and the DINO frame transform against hand-computed cases and
// against torch's own F.interpolate outputs (tests/golden/dino_preprocess.safetensors, written by
// tests/reference/dino_ref.py).
#include <gtest/gtest.h>

#include <cmath>
#include <string>
#include <vector>

#include "base/check.h"
#include "model/preprocess.h"
#include "model/safetensors.h"

using namespace jwm;

namespace {

std::string golden(const std::string& f) { return std::string(JWM_SOURCE_DIR) + "/tests/golden/" + f; }

std::vector<float> apply1d(const ResampleTable& t, const std::vector<float>& x) {
  ResampleTable one;
  one.in = one.out = 1;
  one.taps = 1;
  one.idx = {0};
  one.w = {1.0f};
  std::vector<float> y(t.out);
  resample_apply(y.data(), x.data(), one, t, 1);
  return y;
}

double max_rel_err(const float* a, const float* b, int64_t n) {
  double num = 0, den = 0;
  for (int64_t i = 0; i < n; ++i) {
    num = std::max(num, std::fabs(static_cast<double>(a[i]) - b[i]));
    den = std::max(den, std::fabs(static_cast<double>(b[i])));
  }
  return num / std::max(den, 1e-30);
}

}  // namespace

TEST(Preprocess, BilinearHandCases) {
  // 2 → 4 upsample: half-pixel centres give src = -0.25 (clamped), 0.25, 0.75, 1.25 (→ i0 = 1 = last).
  auto up = apply1d(resample_table(ResampleMode::bilinear, 2, 4), {1.0f, 5.0f});
  EXPECT_FLOAT_EQ(up[0], 1.0f);
  EXPECT_FLOAT_EQ(up[1], 0.75f * 1 + 0.25f * 5);
  EXPECT_FLOAT_EQ(up[2], 0.25f * 1 + 0.75f * 5);
  EXPECT_FLOAT_EQ(up[3], 5.0f);
  // 4 → 2 without antialias averages the two middle-adjacent pixels only.
  auto down = apply1d(resample_table(ResampleMode::bilinear, 4, 2), {0, 1, 2, 3});
  EXPECT_FLOAT_EQ(down[0], 0.5f);
  EXPECT_FLOAT_EQ(down[1], 2.5f);
  // With antialias the triangle widens to support 2: weights (3, 3, 1)/7 and (1, 3, 3)/7.
  auto aa = apply1d(resample_table(ResampleMode::bilinear_aa, 4, 2), {0, 1, 2, 3});
  EXPECT_NEAR(aa[0], (0 * 3 + 1 * 3 + 2 * 1) / 7.0, 1e-6);
  EXPECT_NEAR(aa[1], (1 * 1 + 2 * 3 + 3 * 3) / 7.0, 1e-6);
}

TEST(Preprocess, BicubicIdentityAndScaleFactorForm) {
  std::vector<float> x = {3, -1, 4, 1, -5, 9, 2};
  auto same = apply1d(resample_table(ResampleMode::bicubic, 7, 7), x);
  for (int i = 0; i < 7; ++i) EXPECT_NEAR(same[i], x[i], 1e-6);
  // The scale_factor form must produce floor(in·f) outputs; anything else is a caller bug.
  EXPECT_THROW(resample_table(ResampleMode::bicubic, 37, 17, 16.1 / 37), Error);
  EXPECT_NO_THROW(resample_table(ResampleMode::bicubic, 37, 16, 16.1 / 37));
  // The +0.1 offset shifts sample positions, so hub_offset and size forms differ on a non-linear ramp.
  std::vector<float> ramp(37);
  for (int i = 0; i < 37; ++i) ramp[i] = static_cast<float>(i * i);
  auto a = apply1d(resample_table(ResampleMode::bicubic, 37, 16, 16.1 / 37), ramp);
  auto b = apply1d(resample_table(ResampleMode::bicubic, 37, 16), ramp);
  double diff = 0;
  for (int i = 0; i < 16; ++i) diff = std::max(diff, static_cast<double>(std::fabs(a[i] - b[i])));
  EXPECT_GT(diff, 1.0);
}

TEST(Preprocess, AntialiasWeightsSumToOne) {
  for (ResampleMode m : {ResampleMode::bilinear_aa, ResampleMode::bicubic_aa})
    for (auto [in, out] : {std::pair{37, 16}, std::pair{5, 17}, std::pair{224, 64}}) {
      const ResampleTable t = resample_table(m, in, out);
      for (int64_t o = 0; o < out; ++o) {
        double s = 0;
        for (int64_t j = 0; j < t.taps; ++j) {
          s += t.w[o * t.taps + j];
          EXPECT_GE(t.idx[o * t.taps + j], 0);
          EXPECT_LT(t.idx[o * t.taps + j], in);
        }
        EXPECT_NEAR(s, 1.0, 1e-5);
      }
    }
}

TEST(Preprocess, MatchesTorchInterpolate) {
  SafetensorsFile f(golden("dino_preprocess.safetensors"));
  std::vector<float> plane(3 * 9 * 11);
  f.read_f32("plane", plane.data(), {3, 9, 11});
  const std::pair<const char*, ResampleMode> modes[] = {{"bilinear", ResampleMode::bilinear},
                                                        {"bilinear_aa", ResampleMode::bilinear_aa},
                                                        {"bicubic", ResampleMode::bicubic},
                                                        {"bicubic_aa", ResampleMode::bicubic_aa}};
  for (auto [name, mode] : modes)
    for (auto [oh, ow] : {std::pair{4, 5}, std::pair{17, 23}}) {
      const std::string key = fmt::format("{}_{}x{}", name, oh, ow);
      std::vector<float> want(3 * oh * ow), got(3 * oh * ow);
      f.read_f32(key, want.data(), {3, oh, ow});
      resample_apply(got.data(), plane.data(), resample_table(mode, 9, oh), resample_table(mode, 11, ow), 3);
      EXPECT_LT(max_rel_err(got.data(), want.data(), got.size()), 1e-5) << key;
    }
}

TEST(Preprocess, FrameTransformMatchesTorch) {
  SafetensorsFile f(golden("dino_preprocess.safetensors"));
  const StTensor* fr = f.find("frames");
  ASSERT_NE(fr, nullptr);
  ASSERT_EQ(fr->dtype, "U8");
  ASSERT_EQ(fr->shape, (std::vector<int64_t>{2, 37, 53, 3}));
  const uint8_t* rgb = f.data(*fr);
  const float mean[3] = {0.485f, 0.456f, 0.406f}, std_[3] = {0.229f, 0.224f, 0.225f};
  for (int R : {28, 45}) {
    std::vector<float> want(2 * 3 * R * R), got(2 * 3 * R * R);
    f.read_f32(fmt::format("pre_{}", R), want.data(), {2, 3, R, R});
    for (int b = 0; b < 2; ++b) preprocess_frame(got.data() + b * 3 * R * R, rgb + b * 37 * 53 * 3, 37, 53, R, mean, std_);
    EXPECT_LT(max_rel_err(got.data(), want.data(), got.size()), 1e-5) << "R=" << R;
  }
}

TEST(Preprocess, PosEmbedConventionsMatchTorch) {
  SafetensorsFile f(golden("dino_preprocess.safetensors"));
  const int64_t M = 37, D = 6;
  std::vector<float> pos(M * M * D);
  f.read_f32("pos37", pos.data(), {M * M, D});
  for (PosInterp mode : {PosInterp::hub_offset, PosInterp::size, PosInterp::size_antialias})
    for (auto [gh, gw] : {std::pair{16, 16}, std::pair{12, 20}}) {
      const std::string key = fmt::format("pos_{}_{}x{}", pos_interp_name(mode), gh, gw);
      std::vector<float> want(gh * gw * D), got(gh * gw * D);
      f.read_f32(key, want.data(), {gh * gw, D});
      pos_embed_interpolate(got.data(), pos.data(), M, gh, gw, D, mode);
      EXPECT_LT(max_rel_err(got.data(), want.data(), got.size()), 1e-5) << key;
    }
  // Equal grid: the table is returned untouched in every convention.
  std::vector<float> same(M * M * D);
  pos_embed_interpolate(same.data(), pos.data(), M, M, M, D, PosInterp::hub_offset);
  EXPECT_EQ(same, pos);
  EXPECT_THROW(pos_interp_parse("nearest"), Error);
}
