// test_encoder_pyramid.cpp — the built-in "pyramid" encoder against closed forms and an independent naive
// 2-D Gaussian reference, plus identity, determinism and the registry's errors.
#include <gtest/gtest.h>

#include <cmath>
#include <random>
#include <vector>

#include "base/check.h"
#include "model/encoder.h"
#include "model/encoder_pyramid.h"

using namespace jwm;

namespace {

std::vector<uint8_t> random_frames(int B, int H, int W, uint32_t seed) {
  std::mt19937 g(seed);
  std::vector<uint8_t> v(static_cast<size_t>(B) * H * W * 3);
  for (auto& x : v) x = static_cast<uint8_t>(g() & 255);
  return v;
}

}  // namespace

TEST(EncoderPyramid, IdentityAndRegistry) {
  auto enc = encoder_make(EncoderOptions{});
  const EncoderIdentity& id = enc->identity();
  EXPECT_EQ(id.name, "pyramid");
  EXPECT_EQ(id.grid_h, 8);
  EXPECT_EQ(id.grid_w, 8);
  EXPECT_EQ(id.width, 12);
  EXPECT_EQ(id.resolution, 64);
  EXPECT_NE(id.weights_hash.find("builtin:pyramid"), std::string::npos);
  EXPECT_NE(id.describe().find("pyramid"), std::string::npos);
  // A different configuration must not share the identity (the cache refuses mismatches by it).
  PyramidConfig c;
  c.grid = 4;
  EXPECT_NE(pyramid_identity(c).weights_hash, id.weights_hash);

  EncoderOptions bad;
  bad.name = "no_such_encoder";
  try {
    encoder_make(bad);
    FAIL() << "expected an error";
  } catch (const Error& e) {
    EXPECT_NE(std::string(e.what()).find("no_such_encoder"), std::string::npos);
    EXPECT_NE(std::string(e.what()).find("pyramid"), std::string::npos);  // lists the valid names
  }
  EncoderOptions w;
  w.weights = ::testing::TempDir() + "/x.safetensors";  // weights given to the weightless encoder
  EXPECT_THROW(encoder_make(w), Error);
}

TEST(EncoderPyramid, UniformFrameGivesGainTimesColour) {
  PyramidConfig c;
  c.gain_power = 1.0f;
  auto enc = pyramid_encoder_make(c);
  const int H = 65, W = 65;
  std::vector<uint8_t> f(H * W * 3);
  for (int p = 0; p < H * W; ++p) {
    f[p * 3] = 200;
    f[p * 3 + 1] = 30;
    f[p * 3 + 2] = 0;
  }
  std::vector<float> out(64 * 12);
  enc->encode(out.data(), f.data(), 1, H, W);
  const float col[3] = {200 / 255.0f, 30 / 255.0f, 0};
  for (int n = 0; n < 64; ++n)
    for (int s = 0; s < 4; ++s)
      for (int ch = 0; ch < 3; ++ch)
        EXPECT_NEAR(out[n * 12 + s * 3 + ch], c.sigmas[s] / c.sigmas[0] * col[ch], 1e-5) << n << " " << s << " " << ch;
}

// Independent reference at native resolution: a direct 2-D Gaussian blur of every pixel (wide 6σ window,
// pixels outside the frame replaced by the nearest edge pixel), then the mean over each cell's pixels.
TEST(EncoderPyramid, MatchesNaiveGaussian) {
  PyramidConfig c;
  c.resolution = 32;
  c.grid = 4;
  c.sigmas = {1.5f, 3.0f};
  c.gain_power = 0.0f;
  auto enc = pyramid_encoder_make(c);
  const int R = 32, G = 4, cell = R / G;
  auto f = random_frames(2, R, R, 7);
  std::vector<float> out(2 * G * G * 6);
  enc->encode(out.data(), f.data(), 2, R, R);
  double worst = 0;
  for (int b = 0; b < 2; ++b)
    for (int s = 0; s < 2; ++s) {
      const double sg = c.sigmas[s];
      const int reach = static_cast<int>(6 * sg) + 1;
      std::vector<double> blur(R * R * 3, 0.0);  // (R, R, 3)
      for (int y = 0; y < R; ++y)
        for (int x = 0; x < R; ++x) {
          double tot = 0;
          for (int ty = -reach; ty <= reach; ++ty)
            for (int tx = -reach; tx <= reach; ++tx) {
              const double w = std::exp(-(ty * ty + tx * tx) / (2 * sg * sg));
              const int yy = std::clamp(y + ty, 0, R - 1), xx = std::clamp(x + tx, 0, R - 1);
              for (int ch = 0; ch < 3; ++ch) blur[(y * R + x) * 3 + ch] += w * f[((b * R + yy) * R + xx) * 3 + ch] / 255.0;
              tot += w;
            }
          for (int ch = 0; ch < 3; ++ch) blur[(y * R + x) * 3 + ch] /= tot;
        }
      for (int gy = 0; gy < G; ++gy)
        for (int gx = 0; gx < G; ++gx)
          for (int ch = 0; ch < 3; ++ch) {
            double want = 0;
            for (int y = gy * cell; y < (gy + 1) * cell; ++y)
              for (int x = gx * cell; x < (gx + 1) * cell; ++x) want += blur[(y * R + x) * 3 + ch];
            want /= cell * cell;
            const double got = out[((b * G + gy) * G + gx) * 6 + s * 3 + ch];
            worst = std::max(worst, std::fabs(got - want));
          }
    }
  EXPECT_LT(worst, 2e-4);  // 4σ truncation in the encoder loses < 1e-4 of the mass
}

TEST(EncoderPyramid, BatchEqualsSingleAndDeterministic) {
  auto enc = encoder_make(EncoderOptions{});
  const int H = 50, W = 70;  // non-square, resized to 64×64 (shrinks W, grows H)
  auto f = random_frames(3, H, W, 11);
  std::vector<float> all(3 * 64 * 12), again(3 * 64 * 12), one(64 * 12);
  enc->encode(all.data(), f.data(), 3, H, W);
  enc->encode(again.data(), f.data(), 3, H, W);
  EXPECT_EQ(all, again);
  for (int b = 0; b < 3; ++b) {
    enc->encode(one.data(), f.data() + b * H * W * 3, 1, H, W);
    for (int i = 0; i < 64 * 12; ++i) ASSERT_EQ(one[i], all[b * 64 * 12 + i]);
  }
}

TEST(EncoderPyramid, DistanceGrowsAsADotMovesAway) {
  // A dark dot on white moved away from a goal position: the embedding distance must increase strictly,
  // also far away (where raw pixel distance is flat because the two dots no longer overlap).
  auto enc = encoder_make(EncoderOptions{});
  const int S = 64;
  auto render = [&](double px, double py) {
    std::vector<uint8_t> f(S * S * 3, 255);
    for (int y = 0; y < S; ++y)
      for (int x = 0; x < S; ++x) {
        const double v = std::exp(-((x - px) * (x - px) + (y - py) * (y - py)) / (2 * 1.7 * 1.7));
        const uint8_t u = static_cast<uint8_t>(255 - static_cast<int>(255 * v));
        f[(y * S + x) * 3 + 1] = u;
        f[(y * S + x) * 3 + 2] = u;
      }
    return f;
  };
  std::vector<float> goal(64 * 12), cur(64 * 12);
  auto g = render(10, 30);
  enc->encode(goal.data(), g.data(), 1, S, S);
  double prev = -1;
  for (int dx = 2; dx <= 44; dx += 6) {
    auto f = render(10 + dx, 30);
    enc->encode(cur.data(), f.data(), 1, S, S);
    double d = 0;
    for (int i = 0; i < 64 * 12; ++i) d += (cur[i] - goal[i]) * (cur[i] - goal[i]);
    EXPECT_GT(d, prev) << "dx=" << dx;
    prev = d;
  }
}
