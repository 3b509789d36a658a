// test_encoder_dino.cpp — DINOv2 / DINOv2-with-registers / DINOv3 loading and forward against the PyTorch
// reference (tests/reference/dino_ref.py: tiny random-weight models in the HF naming), loader errors, the
// file hash, and the built-in random ViT.
#include "tests/test_util.h"
#include <gtest/gtest.h>

#include <cmath>
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <vector>

#include "base/check.h"
#include "model/encoder.h"
#include "model/encoder_dino.h"
#include "model/safetensors.h"
using jwm::test::error_of;

using namespace jwm;

namespace {

std::string golden(const std::string& f) { return std::string(JWM_SOURCE_DIR) + "/tests/golden/" + f; }

DinoArch tiny(DinoFamily fam, int registers, PosInterp pi) {
  DinoArch a;
  a.family = fam;
  a.name = fam == DinoFamily::dinov2 ? "tiny_v2" : "tiny_v3";
  a.width = 32, a.depth = 2, a.heads = 2, a.mlp = 64, a.registers = registers;
  if (fam == DinoFamily::dinov2) {
    a.patch = 14, a.pos_grid = 5, a.eps = 1e-6, a.resolution = 70;
  } else {
    a.patch = 16, a.pos_grid = 0, a.eps = 1e-5, a.rope_theta = 100, a.resolution = 64;
  }
  a.pos_interp = pi;
  return a;
}

struct Io {
  SafetensorsFile f{golden("dino_io.safetensors")};
  const uint8_t* frames() const {
    const StTensor* t = f.find("frames");
    EXPECT_TRUE(t && t->dtype == "U8" && t->shape == (std::vector<int64_t>{2, 50, 60, 3}));
    return f.data(*t);
  }
  std::vector<float> want(const std::string& key, int64_t N, int64_t E) const {
    std::vector<float> v(2 * N * E);
    f.read_f32(key, v.data(), {2, N, E});
    return v;
  }
};

double rel_err(const std::vector<float>& got, const std::vector<float>& want) {
  double num = 0, den = 0;
  for (size_t i = 0; i < got.size(); ++i) {
    num = std::max(num, std::fabs(static_cast<double>(got[i]) - want[i]));
    den = std::max(den, std::fabs(static_cast<double>(want[i])));
  }
  return num / den;
}

void expect_golden(const DinoArch& a, const std::string& file, int res, const std::string& key) {
  Io io;
  auto enc = dino_encoder_make(a, golden(file), res);
  const EncoderIdentity& id = enc->identity();
  const int64_t N = id.grid_h * id.grid_w;
  std::vector<float> got(2 * N * id.width);
  enc->encode(got.data(), io.frames(), 2, 50, 60);
  const auto want = io.want(key, N, id.width);
  EXPECT_LT(rel_err(got, want), 1e-4) << key;
}


}  // namespace

TEST(EncoderDino, Dinov2HubOffsetMatchesTorch) {
  expect_golden(tiny(DinoFamily::dinov2, 0, PosInterp::hub_offset), "dino_v2_tiny.safetensors", 56, "v2_hub_offset_56");
}

TEST(EncoderDino, Dinov2HfSizeConventionMatchesTorchAndDiffers) {
  const DinoArch a = tiny(DinoFamily::dinov2, 0, PosInterp::size);
  expect_golden(a, "dino_v2_tiny.safetensors", 56, "v2_size_56");
  // The two conventions give different features for the same weights (why the choice is recorded).
  Io io;
  EXPECT_GT(rel_err(io.want("v2_size_56", 16, 32), io.want("v2_hub_offset_56", 16, 32)), 1e-3);
}

TEST(EncoderDino, Dinov2NativeGridNeedsNoInterpolation) {
  expect_golden(tiny(DinoFamily::dinov2, 0, PosInterp::hub_offset), "dino_v2_tiny.safetensors", 70, "v2_native_70");
}

TEST(EncoderDino, Dinov2WithRegistersMatchesTorch) {
  expect_golden(tiny(DinoFamily::dinov2, 4, PosInterp::size_antialias), "dino_v2reg_tiny.safetensors", 56,
                "v2reg_size_antialias_56");
}

TEST(EncoderDino, Dinov3RopeMatchesTorch) {
  expect_golden(tiny(DinoFamily::dinov3, 4, PosInterp::hub_offset), "dino_v3_tiny.safetensors", 64, "v3_64");
  expect_golden(tiny(DinoFamily::dinov3, 4, PosInterp::hub_offset), "dino_v3_tiny.safetensors", 48, "v3_48x");
}

TEST(EncoderDino, LoaderNamesFirstMismatch) {
  DinoArch wide = tiny(DinoFamily::dinov2, 0, PosInterp::hub_offset);
  wide.width = 48;
  std::string e = error_of([&] { dino_encoder_make(wide, golden("dino_v2_tiny.safetensors")); });
  EXPECT_NE(e.find("embeddings.cls_token"), std::string::npos) << e;
  EXPECT_NE(e.find("[1, 1, 32]"), std::string::npos) << e;
  EXPECT_NE(e.find("[1, 1, 48]"), std::string::npos) << e;
  EXPECT_NE(e.find("dino_v2_tiny.safetensors"), std::string::npos) << e;

  // A registers checkpoint loaded as a plain one: the extra tensor is named.
  e = error_of([&] { dino_encoder_make(tiny(DinoFamily::dinov2, 0, PosInterp::size), golden("dino_v2reg_tiny.safetensors")); });
  EXPECT_NE(e.find("embeddings.register_tokens"), std::string::npos) << e;
  // ... and the reverse: missing.
  e = error_of([&] { dino_encoder_make(tiny(DinoFamily::dinov2, 4, PosInterp::size), golden("dino_v2_tiny.safetensors")); });
  EXPECT_NE(e.find("embeddings.register_tokens"), std::string::npos) << e;
  EXPECT_NE(e.find("missing"), std::string::npos) << e;
  // A DINOv2 file as DINOv3: the first DINOv3-only name is reported.
  e = error_of([&] { dino_encoder_make(tiny(DinoFamily::dinov3, 4, PosInterp::size), golden("dino_v2_tiny.safetensors")); });
  EXPECT_NE(e.find("embeddings.mask_token"), std::string::npos) << e;

  // The real ViT-S/14 architecture against the tiny file, through the registry.
  EncoderOptions o;
  o.name = "dinov2_vits14";
  o.weights = golden("dino_v2_tiny.safetensors");
  e = error_of([&] { encoder_make(o); });
  EXPECT_NE(e.find("[1, 1, 384]"), std::string::npos) << e;
  o.weights.clear();
  e = error_of([&] { encoder_make(o); });
  EXPECT_NE(e.find("safetensors"), std::string::npos) << e;
  o.weights = "/nonexistent/model.safetensors";
  e = error_of([&] { encoder_make(o); });
  EXPECT_NE(e.find("/nonexistent/model.safetensors"), std::string::npos) << e;
}

TEST(EncoderDino, TruncatedFileIsAnError) {
  const std::string src = golden("dino_v2_tiny.safetensors");
  const std::string dst = (std::filesystem::temp_directory_path() / "jwm_test_dino_trunc.safetensors").string();
  std::ifstream in(src, std::ios::binary);
  std::vector<char> bytes((std::istreambuf_iterator<char>(in)), {});
  std::ofstream(dst, std::ios::binary).write(bytes.data(), static_cast<std::streamsize>(bytes.size() / 2));
  EXPECT_THROW(dino_encoder_make(tiny(DinoFamily::dinov2, 0, PosInterp::size), dst), Error);
  std::filesystem::remove(dst);
}

TEST(EncoderDino, IdentityHashesTheFile) {
  const std::string p = (std::filesystem::temp_directory_path() / "jwm_test_sha.txt").string();
  std::ofstream(p) << "abc";
  EXPECT_EQ(sha256_file_hex(p), "ba7816bf8f01cfea414140de5dae2223b00361a396177a9cb410ff61f20015ad");  // FIPS 180-2 B.1
  std::filesystem::remove(p);
  auto enc = dino_encoder_make(tiny(DinoFamily::dinov2, 0, PosInterp::hub_offset), golden("dino_v2_tiny.safetensors"), 56);
  const EncoderIdentity& id = enc->identity();
  EXPECT_EQ(id.weights_hash, sha256_file_hex(golden("dino_v2_tiny.safetensors")));
  EXPECT_EQ(id.weights_hash.size(), 64u);
  EXPECT_EQ(id.grid_h, 4);
  EXPECT_EQ(id.width, 32);
  EXPECT_FLOAT_EQ(id.mean[0], 0.485f);
  EXPECT_FLOAT_EQ(id.std[2], 0.225f);
}

TEST(EncoderDino, KnownArchitectures) {
  const DinoArch s = dino_arch("dinov2_vits14");
  EXPECT_EQ(s.width, 384);
  EXPECT_EQ(s.pos_interp, PosInterp::hub_offset);
  EXPECT_EQ(dino_arch("dinov2_vitb14_reg").pos_interp, PosInterp::size_antialias);
  EXPECT_EQ(dino_arch("dinov2_vits14@size").pos_interp, PosInterp::size);
  const DinoArch v3 = dino_arch("dinov3_vitl16");
  EXPECT_EQ(v3.width, 1024);
  EXPECT_EQ(v3.resolution / v3.patch, 16);
  EXPECT_THROW(dino_arch("dinov3_vitl16@size"), Error);
  EXPECT_THROW(dino_arch("dinov2_vitg14"), Error);
  // ViT-S/14 parameter count from the expected table = 22,056,576 (users-and-performance.md §4c).
  int64_t n = 0;
  for (const auto& [name, shape] : dino_expected_tensors(s)) {
    int64_t k = 1;
    for (int64_t d : shape) k *= d;
    n += k;
  }
  EXPECT_EQ(n, 22056576);
}

TEST(EncoderDino, RandomVitIsDeterministicAndNormalized) {
  EncoderOptions o;
  o.name = "random_vit";
  auto a = encoder_make(o), b = encoder_make(o);
  const EncoderIdentity& id = a->identity();
  EXPECT_EQ(id.grid_h, 8);
  EXPECT_EQ(id.width, 64);
  EXPECT_NE(id.weights_hash.find("builtin:random_vit"), std::string::npos);
  std::vector<uint8_t> f(2 * 65 * 65 * 3);
  for (size_t i = 0; i < f.size(); ++i) f[i] = static_cast<uint8_t>((i * 2654435761u) >> 24);
  std::vector<float> ea(2 * 64 * 64), eb(2 * 64 * 64);
  a->encode(ea.data(), f.data(), 2, 65, 65);
  b->encode(eb.data(), f.data(), 2, 65, 65);
  EXPECT_EQ(ea, eb);
  // Final LayerNorm without affine: every token has mean 0 and variance 1 (up to eps).
  for (int t = 0; t < 2 * 64; ++t) {
    double m = 0, v = 0;
    for (int j = 0; j < 64; ++j) m += ea[t * 64 + j];
    m /= 64;
    for (int j = 0; j < 64; ++j) v += (ea[t * 64 + j] - m) * (ea[t * 64 + j] - m);
    EXPECT_NEAR(m, 0, 1e-4);
    EXPECT_NEAR(v / 64, 1, 1e-3);
  }
  RandomVitConfig c;
  c.seed = 1;
  auto other = random_vit_encoder_make(c);
  std::vector<float> ec(2 * 64 * 64);
  other->encode(ec.data(), f.data(), 2, 65, 65);
  EXPECT_NE(ec, ea);
}

// The feature cache splits frames over ranks and calls encode() with varying batch sizes: a frame's tokens
// must not depend on which other frames share its call (bitwise, so caches are identical for any split).
TEST(EncoderDino, FrameResultIndependentOfBatchComposition) {
  for (DinoFamily fam : {DinoFamily::dinov2, DinoFamily::dinov3}) {
    const bool v2 = fam == DinoFamily::dinov2;
    auto enc = dino_encoder_make(tiny(fam, v2 ? 0 : 4, PosInterp::hub_offset),
                                 golden(v2 ? "dino_v2_tiny.safetensors" : "dino_v3_tiny.safetensors"), v2 ? 56 : 64);
    const int64_t n = enc->identity().grid_h * enc->identity().grid_w * enc->identity().width;
    const int B = 11, H = 40, W = 30;  // 11 frames: several calls of each internal shape
    std::vector<uint8_t> f(static_cast<size_t>(B) * H * W * 3);
    for (size_t i = 0; i < f.size(); ++i) f[i] = static_cast<uint8_t>((i * 2654435761u) >> 23);
    std::vector<float> all(B * n), one(n);
    enc->encode(all.data(), f.data(), B, H, W);
    for (int b = 0; b < B; ++b) {
      enc->encode(one.data(), f.data() + static_cast<size_t>(b) * H * W * 3, 1, H, W);
      for (int64_t i = 0; i < n; ++i) ASSERT_EQ(one[i], all[b * n + i]) << (v2 ? "v2" : "v3") << " frame " << b;
    }
  }
}
