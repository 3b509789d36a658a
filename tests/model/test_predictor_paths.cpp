// test_predictor_paths.cpp — duplicated paths must agree, sizes are fixed at init, weights round-trip by name.
#include <gtest/gtest.h>

#include <cstdio>
#include <cstring>
#include <limits>
#include <random>

#include "base/check.h"
#include "model/matmul.h"
#include "model/params.h"
#include "model/predictor.h"
#include "model/predictor_io.h"
#include "model/safetensors.h"
#include "tests/test_util.h"

using namespace jwm;
using jwm::test::max_abs_diff;
using jwm::test::rnd;

namespace {
PredictorConfig small(const std::string& variant, ProprioMode pm = ProprioMode::feature) {
  PredictorConfig c;
  c.variant = variant;
  c.encoder_dim = 32, c.embed_dim = 48, c.depth = 2, c.heads = 4, c.frames = 4, c.grid_h = 3, c.grid_w = 4;
  c.action_dim = 6, c.action_embed_dim = 16, c.proprio = pm, c.proprio_dim = 2, c.proprio_embed_dim = pm == ProprioMode::token ? 48 : 16;
  predictor_config_finalize(c);
  return c;
}
}  // namespace

TEST(PredictorPaths, PaperParameterCount) {
  PredictorConfig c;  // paper Wall defaults
  predictor_config_finalize(c);
  const ParamTable t = predictor_param_table(c);
  // jepa-wms-code.md §1.8: 17,626,480 for the predictor + 48 for the proprio Conv1d(2→16)
  EXPECT_EQ(t.total, 17626480 + 48);
  EXPECT_EQ(c.D, 400);
  EXPECT_EQ(t.at("predictor_blocks.3.attn.qkv.weight").shape, (std::vector<int64_t>{1200, 400}));
  EXPECT_TRUE(t.at("predictor_blocks.3.attn.qkv.weight").decay);
  EXPECT_FALSE(t.at("predictor_blocks.3.attn.qkv.bias").decay);
  EXPECT_FALSE(t.at("predictor_norm.weight").decay);
  // block-major: block i's tensors lie in [block_begin[i], block_begin[i+1])
  for (int64_t i = 0; i < c.depth; ++i) {
    const auto& e = t.at("predictor_blocks." + std::to_string(i) + ".mlp.fc2.weight");
    EXPECT_GE(e.offset, t.block_begin[std::size_t(i)]);
    EXPECT_LE(e.offset + e.numel, t.block_begin[std::size_t(i) + 1]);
  }
}

TEST(PredictorPaths, ActivationSizesCannotOverflow) {
  // a batch whose activation table would overflow int64 is a named error, never negative or wrapped sizes
  PredictorConfig c;  // paper Wall shape
  predictor_config_finalize(c);
  for (int64_t B : {int64_t(1) << 40, int64_t(1) << 50, std::numeric_limits<int64_t>::max()}) {
    const std::string e = test::error_of([&] { predictor_acts_make<float>(c, B, c.frames, true, false); });
    EXPECT_NE(e.find("expected < 2^62 (batch or candidates too large)"), std::string::npos) << B << ": " << e;
  }
  // the largest batch model-info accepts (2^20) is sized, not refused, and its total is positive
  const auto a = predictor_acts_make<float>(c, int64_t(1) << 20, c.frames, true, false);
  EXPECT_GT(a.floats, int64_t(0));
}

TEST(PredictorPaths, InitFollowsReference) {
  PredictorConfig c;
  predictor_config_finalize(c);
  const ParamTable t = predictor_param_table(c);
  std::vector<float> p(std::size_t(t.total));
  predictor_init_params(c, t, p.data(), 3);
  auto stdev = [&](const std::string& n) {
    const auto& e = t.at(n);
    double s = 0;
    for (int64_t i = 0; i < e.numel; ++i) s += double(p[std::size_t(e.offset + i)]) * p[std::size_t(e.offset + i)];
    return std::sqrt(s / double(e.numel));
  };
  EXPECT_NEAR(stdev("predictor_blocks.0.attn.qkv.weight"), 0.02, 0.0005);
  EXPECT_NEAR(stdev("predictor_blocks.0.attn.proj.weight"), 0.02 / std::sqrt(2.0), 0.0005);
  EXPECT_NEAR(stdev("predictor_blocks.5.mlp.fc2.weight"), 0.02 / std::sqrt(12.0), 0.0003);
  EXPECT_NEAR(stdev("predictor_blocks.2.adaLN_modulation.1.weight"), 0.2, 0.002);
  EXPECT_EQ(stdev("predictor_blocks.2.adaLN_modulation.1.bias"), 0.0);
  EXPECT_EQ(p[std::size_t(t.at("predictor_norm.weight").offset)], 1.0f);
  PredictorConfig z = c;
  z.variant = "adaln_zero";
  predictor_config_finalize(z);
  predictor_init_params(z, t, p.data(), 3);
  EXPECT_EQ(stdev("predictor_blocks.2.adaLN_modulation.1.weight"), 0.0);
}

class PathsByVariant : public ::testing::TestWithParam<std::string> {};

TEST_P(PathsByVariant, TrainForwardEqualsInferenceForward) {
  const auto c = small(GetParam(), GetParam() == "sequence_rope" ? ProprioMode::token : ProprioMode::feature);
  const int64_t B = 3, T = 4;
  auto w = predictor_weights_make<float>(c, true, 5);
  auto tr = predictor_acts_make<float>(c, B, T, true);
  auto inf = predictor_acts_make<float>(c, B + 2, T, false);  // larger capacity, smaller call: still exact
  auto z = rnd(std::size_t(B * T * c.N * c.encoder_dim), 1), a = rnd(std::size_t(B * T * c.action_dim), 2),
       q = rnd(std::size_t(B * T * c.proprio_dim), 3);
  MatmulCtx mm;
  predictor_forward(mm, tr, w, z.data(), a.data(), q.data(), B, T);
  predictor_forward(mm, inf, w, z.data(), a.data(), q.data(), B, T);
  EXPECT_EQ(max_abs_diff(tr.vis, inf.vis, B * T * c.N * c.encoder_dim), 0.0);
  EXPECT_LT(inf.arena.size(), tr.arena.size());
  // a shorter window (planning: 2 frames) through the same arena equals a fresh forward on those frames
  predictor_forward(mm, inf, w, z.data(), a.data(), q.data(), 1, 2);
  auto inf2 = predictor_acts_make<float>(c, 1, 2, false);
  predictor_forward(mm, inf2, w, z.data(), a.data(), q.data(), 1, 2);
  EXPECT_EQ(max_abs_diff(inf.vis, inf2.vis, 2 * c.N * c.encoder_dim), 0.0);
}

TEST_P(PathsByVariant, PerTokenProprioEntryEqualsRawProprioEntry) {
  // predictor_forward(q) ≡ predictor_forward_qe(predictor_encode_proprio(q)), bitwise, in train and inference,
  // and the training backward agrees on every weight gradient but the proprio encoder's, which the per-token
  // entry skips (its input gradient is the per-token one instead).
  const auto pm = GetParam() == "sequence_rope" ? ProprioMode::token : ProprioMode::feature;
  const auto c = small(GetParam(), pm);
  const int64_t B = 3, T = 4, BT = B * T;
  const int64_t nprop = pm == ProprioMode::feature ? BT * c.N * c.proprio_embed_dim : BT * c.D;
  auto z = rnd(std::size_t(BT * c.N * c.encoder_dim), 1), a = rnd(std::size_t(BT * c.action_dim), 2),
       q = rnd(std::size_t(BT * c.proprio_dim), 3);
  MatmulCtx mm;
  for (bool train : {false, true}) {
    auto w1 = predictor_weights_make<float>(c, true, 5), w2 = predictor_weights_make<float>(c, true, 5);
    auto r1 = predictor_acts_make<float>(c, B, T, train), r2 = predictor_acts_make<float>(c, B, T, train);
    std::vector<float> qtok(static_cast<std::size_t>(nprop));
    predictor_encode_proprio(mm, qtok.data(), w2, q.data(), BT);
    if (pm == ProprioMode::feature)  // tiled: every token of a frame carries the same embedding
      EXPECT_EQ(max_abs_diff(qtok.data(), qtok.data() + (c.N - 1) * c.proprio_embed_dim, c.proprio_embed_dim), 0.0);
    predictor_forward(mm, r1, w1, z.data(), a.data(), q.data(), B, T);
    predictor_forward_qe(mm, r2, w2, z.data(), a.data(), qtok.data(), B, T);
    EXPECT_EQ(max_abs_diff(r1.vis, r2.vis, BT * c.N * c.encoder_dim), 0.0);
    EXPECT_EQ(max_abs_diff(r1.prop, r2.prop, nprop), 0.0);
    if (!train) continue;
    auto dvis = rnd(std::size_t(BT * c.N * c.encoder_dim), 7), dprop = rnd(std::size_t(nprop), 8);
    std::vector<float> dz1(z.size(), 0), dz2(z.size(), 0), dq1(q.size(), 0), dqt(std::size_t(nprop), 0);
    predictor_backward(mm, r1, w1, dvis.data(), dprop.data(), (const float*)nullptr, dz1.data(), (float*)nullptr, dq1.data(), B, T);
    predictor_backward(mm, r2, w2, dvis.data(), dprop.data(), (const float*)nullptr, dz2.data(), (float*)nullptr, dqt.data(), B, T);
    EXPECT_EQ(max_abs_diff(dz1.data(), dz2.data(), int64_t(dz1.size())), 0.0);
    for (const auto& e : w1.table.entries) {
      const bool enc = e.name.rfind("proprio_encoder.", 0) == 0;
      const double d = max_abs_diff(w1.grads.data() + e.offset, w2.grads.data() + e.offset, e.numel);
      if (enc)
        EXPECT_EQ(max_abs_diff(w2.grads.data() + e.offset, std::vector<float>(std::size_t(e.numel), 0).data(), e.numel),
                  0.0) << e.name;
      else
        EXPECT_EQ(d, 0.0) << e.name;
    }
    // chain rule: summing the per-token gradient over a frame's tokens gives the embedding gradient, which the raw
    // path maps through the (Qe × Q) encoder; check d loss / d q that way
    const int64_t Qe = c.proprio_embed_dim, Q = c.proprio_dim, per = pm == ProprioMode::feature ? c.N : 1;
    const auto& we = w1.table.at("proprio_encoder.patch_embed.weight");
    for (int64_t bt = 0; bt < BT; ++bt)
      for (int64_t j = 0; j < Q; ++j) {
        double s = 0;
        for (int64_t n = 0; n < per; ++n)
          for (int64_t k = 0; k < Qe; ++k)
            s += double(dqt[std::size_t((bt * per + n) * Qe + k)]) * double(w1.params[std::size_t(we.offset + k * Q + j)]);
        EXPECT_NEAR(dq1[std::size_t(bt * Q + j)], s, 1e-4 * (1 + std::fabs(s)));
      }
  }
}

TEST_P(PathsByVariant, InputGradientsWithoutWeightGradientsAreTheSame) {
  // the planners' backward (weight_grads = false) must give exactly the input gradients of the full backward,
  // on weights that have no gradient arena at all
  const auto pm = GetParam() == "sequence_rope" ? ProprioMode::token : ProprioMode::feature;
  const auto c = small(GetParam(), pm);
  const int64_t B = 2, T = 3, BT = B * T;
  const int64_t nprop = pm == ProprioMode::feature ? BT * c.N * c.proprio_embed_dim : BT * c.D;
  auto z = rnd(std::size_t(BT * c.N * c.encoder_dim), 1), a = rnd(std::size_t(BT * c.action_dim), 2),
       q = rnd(std::size_t(BT * c.proprio_dim), 3);
  auto dvis = rnd(std::size_t(BT * c.N * c.encoder_dim), 7), dprop = rnd(std::size_t(nprop), 8);
  auto full = predictor_weights_make<float>(c, true, 5), bare = predictor_weights_make<float>(c, false, 5);
  // perturb the zero-initialized AdaLN modulation so every path carries gradient
  for (std::size_t i = 0; i < full.params.size(); ++i)
    full.params[i] = bare.params[i] = full.params[i] + 0.05f * float(std::sin(0.37 * double(i)));
  ASSERT_TRUE(bare.grads.empty());
  MatmulCtx mm;
  std::vector<float> dz[2], da[2], dq[2];
  for (int k = 0; k < 2; ++k) {
    auto& w = k == 0 ? full : bare;
    auto acts = predictor_acts_make<float>(c, B, T, true);
    predictor_forward(mm, acts, w, z.data(), a.data(), q.data(), B, T);
    dz[k].assign(z.size(), 0.0f), da[k].assign(a.size(), 0.0f), dq[k].assign(q.size(), 0.0f);
    predictor_backward(mm, acts, w, dvis.data(), dprop.data(), (const float*)nullptr, dz[k].data(), da[k].data(),
                       dq[k].data(), B, T, nullptr, /*weight_grads=*/k == 0);
  }
  EXPECT_EQ(dz[0], dz[1]);
  EXPECT_EQ(da[0], da[1]);
  EXPECT_EQ(dq[0], dq[1]);
  EXPECT_GT(max_abs_diff(da[0].data(), std::vector<float>(da[0].size(), 0.0f).data(), int64_t(da[0].size())), 0.0);
  // and the full backward on gradient-less weights is still refused
  auto acts = predictor_acts_make<float>(c, B, T, true);
  predictor_forward(mm, acts, bare, z.data(), a.data(), q.data(), B, T);
  EXPECT_NE(test::error_of([&] {
              predictor_backward(mm, acts, bare, dvis.data(), dprop.data(), (const float*)nullptr, dz[1].data(),
                                 da[1].data(), dq[1].data(), B, T);
            }).find("weights were made without gradients"),
            std::string::npos);
}

TEST_P(PathsByVariant, FrameCausal) {
  // predictions for frames < t do not depend on inputs at frames ≥ t
  const auto c = small(GetParam());
  const int64_t B = 1, T = 4;
  auto w = predictor_weights_make<float>(c, false, 5);
  auto acts = predictor_acts_make<float>(c, B, T, false);
  auto z = rnd(std::size_t(B * T * c.N * c.encoder_dim), 1), a = rnd(std::size_t(B * T * c.action_dim), 2),
       q = rnd(std::size_t(B * T * c.proprio_dim), 3);
  MatmulCtx mm;
  predictor_forward(mm, acts, w, z.data(), a.data(), q.data(), B, T);
  std::vector<float> v0(acts.vis, acts.vis + B * T * c.N * c.encoder_dim);
  for (int64_t i = 2 * c.N * c.encoder_dim; i < int64_t(z.size()); ++i) z[std::size_t(i)] += 1.0f;
  a[std::size_t(3 * c.action_dim)] += 1.0f;
  predictor_forward(mm, acts, w, z.data(), a.data(), q.data(), B, T);
  const int64_t fr = c.N * c.encoder_dim;
  EXPECT_EQ(max_abs_diff(v0.data(), acts.vis, 2 * fr), 0.0);
  EXPECT_GT(max_abs_diff(v0.data() + 2 * fr, acts.vis + 2 * fr, fr), 1e-4);
}

TEST_P(PathsByVariant, Bf16CloseToFp32) {
  const auto c = small(GetParam());
  const int64_t B = 2, T = 4, n = B * T * c.N * c.encoder_dim;
  auto w = predictor_weights_make<float>(c, false, 5);
  auto a32 = predictor_acts_make<float>(c, B, T, false);
  auto a16 = predictor_acts_make<float>(c, B, T, false);
  auto z = rnd(std::size_t(n), 1), a = rnd(std::size_t(B * T * c.action_dim), 2), q = rnd(std::size_t(B * T * c.proprio_dim), 3);
  MatmulCtx m32(Precision::fp32), m16(Precision::bf16);
  predictor_forward(m32, a32, w, z.data(), a.data(), q.data(), B, T);
  predictor_forward(m16, a16, w, z.data(), a.data(), q.data(), B, T);
  double num = 0, den = 0;
  for (int64_t i = 0; i < n; ++i) {
    num += double(a32.vis[i] - a16.vis[i]) * (a32.vis[i] - a16.vis[i]);
    den += double(a32.vis[i]) * a32.vis[i];
  }
  const double rel = std::sqrt(num / den);
  EXPECT_LT(rel, 2e-2);  // bf16 input rounding 2^-9 per element over ~10 chained matmuls
  EXPECT_GT(rel, 1e-5);  // and it did round
}

INSTANTIATE_TEST_SUITE_P(Variants, PathsByVariant,
                         ::testing::Values("adaln", "adaln_zero", "feature_sincos", "feature_rope", "sequence_rope"));

TEST(PredictorPaths, SizesFixedAtInit) {
  const auto c = small("adaln");
  auto w = predictor_weights_make<float>(c, true, 5);
  auto acts = predictor_acts_make<float>(c, 2, 3, true);
  std::vector<float> z(std::size_t(4 * 4 * c.N * c.encoder_dim)), a(64), q(64);
  MatmulCtx mm;
  EXPECT_THROW(predictor_forward(mm, acts, w, z.data(), a.data(), q.data(), 3, 3), Error);
  EXPECT_THROW(predictor_forward(mm, acts, w, z.data(), a.data(), q.data(), 2, 4), Error);
  EXPECT_THROW(predictor_acts_make<float>(c, 2, 5, true), Error);  // more frames than the config's window
}

TEST(PredictorPaths, PrimitivesCreatedOncePerShape) {
  const auto c = small("adaln");
  auto w = predictor_weights_make<float>(c, true, 5);
  auto acts = predictor_acts_make<float>(c, 2, 4, true);
  auto z = rnd(std::size_t(2 * 4 * c.N * c.encoder_dim), 1), a = rnd(64, 2), q = rnd(64, 3);
  std::vector<float> dvis(z.size());
  MatmulCtx mm;
  auto step = [&] {
    predictor_forward(mm, acts, w, z.data(), a.data(), q.data(), 2, 4);
    for (std::size_t i = 0; i < dvis.size(); ++i) dvis[i] = acts.vis[i];
    predictor_backward(mm, acts, w, dvis.data(), (float*)nullptr, (float*)nullptr, (float*)nullptr, (float*)nullptr,
                       (float*)nullptr, 2, 4);
  };
  step();
  const int64_t after_first = mm.stats.primitives;
  EXPECT_GT(after_first, 5);
  step();
  step();
  EXPECT_EQ(mm.stats.primitives, after_first);
}

TEST(PredictorPaths, CheckpointRoundTripAndMismatch) {
  const auto c = small("adaln");
  auto w = predictor_weights_make<float>(c, false, 5);
  const std::string path = ::testing::TempDir() + "/pred.safetensors";
  predictor_save(path, w);
  auto w2 = predictor_weights_make<float>(c, false, 6);
  EXPECT_NE(w2.params, w.params);
  EXPECT_EQ(predictor_load(path, w2, true), 0);
  EXPECT_EQ(w2.params, w.params);
  // another depth: the stored config names the differing key
  auto c3 = c;
  c3.depth = 3;
  predictor_config_finalize(c3);
  auto w3 = predictor_weights_make<float>(c3, false, 5);
  try {
    predictor_load(path, w3, true);
    FAIL() << "loading a depth-2 checkpoint into a depth-3 model must fail";
  } catch (const Error& e) {
    EXPECT_NE(std::string(e.what()).find("depth"), std::string::npos) << e.what();
  }
  // a converted file without our metadata but with a wrong shape: the first mismatching tensor and both shapes
  std::vector<StWrite> ts;
  std::vector<float> junk(1000, 0.f);
  for (const auto& e : w.table.entries) {
    auto shape = e.shape;
    if (e.name == "predictor_embed.weight") shape = {48, 31};
    int64_t n = 1;
    for (auto s : shape) n *= s;
    ts.push_back({e.name, "F32", shape, n <= 1000 ? (const void*)junk.data() : (const void*)(w.params.data() + e.offset),
                  n * 4});
  }
  safetensors_write(path, ts);
  try {
    predictor_load(path, w2);
    FAIL() << "shape mismatch must fail";
  } catch (const Error& e) {
    const std::string m = e.what();
    EXPECT_NE(m.find("predictor_embed.weight"), std::string::npos) << m;
    EXPECT_NE(m.find("[48, 31]"), std::string::npos) << m;
    EXPECT_NE(m.find("[48, 32]"), std::string::npos) << m;
  }
  std::remove(path.c_str());
}
