// test_predictor_plan.cpp — chunked planning-shape inference (model/predictor_plan.h) equals one forward of all
// candidates, for every variant; chunk choice and bad input.
#include <cmath>

#include "model/predictor_plan.h"
#include "tests/model/fd_util.h"
#include "tests/test_util.h"

using namespace jwm;
using namespace jwm::test;

namespace {
PredictorConfig tiny(const std::string& variant) {  // the shapes of test_predictor_grad
  PredictorConfig c;
  c.variant = variant;
  c.encoder_dim = 20, c.embed_dim = 24, c.depth = 2, c.heads = 2, c.mlp_hidden = 40, c.frames = 3;
  c.grid_h = 2, c.grid_w = 3, c.action_dim = 4, c.action_embed_dim = 4, c.proprio_dim = 3;
  if (variant == "adaln" || variant == "feature_sincos") c.proprio = ProprioMode::feature, c.proprio_embed_dim = 4;
  if (variant == "adaln_zero" || variant == "sequence_rope") c.proprio = ProprioMode::token, c.proprio_embed_dim = 24;
  if (variant == "feature_rope") c.proprio = ProprioMode::none;
  predictor_config_finalize(c, "test");
  return c;
}
}  // namespace

class PlanByVariant : public ::testing::TestWithParam<const char*> {};

TEST_P(PlanByVariant, ChunksEqualOneForward) {
  const auto c = tiny(GetParam());
  const int64_t K = 11, T = 2;
  auto w = predictor_weights_make<double>(c, false, 3);
  const auto z = randn(std::size_t(K * T * c.N * c.encoder_dim), 1, 1), a = randn(std::size_t(K * T * c.action_dim), 1, 2),
             q = randn(std::size_t(K * T * c.proprio_dim), 1, 3);
  MatmulCtx mm;
  auto all = predictor_acts_make<double>(c, K, T, false);
  predictor_forward(mm, all, w, z.data(), a.data(), q.data(), K, T);
  const int64_t nv = K * T * c.N * c.encoder_dim;
  const int64_t np = c.proprio == ProprioMode::feature ? K * T * c.N * c.proprio_embed_dim
                     : c.proprio == ProprioMode::token ? K * T * c.D
                                                       : 0;
  for (int64_t chunk : {1, 4, 11, 50}) {
    auto pf = plan_forward_make<double>(c, K, T, chunk);
    EXPECT_EQ(pf.chunk, std::min<int64_t>(chunk, K));
    std::vector<double> vis(std::size_t(nv), -1), prop(std::size_t(std::max<int64_t>(np, 1)), -1);
    plan_forward_run(mm, pf, w, z.data(), a.data(), q.data(), K, vis.data(), prop.data());
    for (int64_t i = 0; i < nv; ++i) ASSERT_NEAR(vis[i], all.vis[i], 1e-12) << "chunk " << chunk << " vis " << i;
    for (int64_t i = 0; i < np; ++i) ASSERT_NEAR(prop[i], all.prop[i], 1e-12) << "chunk " << chunk << " prop " << i;
  }
}
INSTANTIATE_TEST_SUITE_P(Variants, PlanByVariant,
                         ::testing::Values("adaln", "adaln_zero", "feature_sincos", "feature_rope", "sequence_rope"));

TEST(PredictorPlan, DefaultChunkFitsTheCacheBudget) {
  PredictorConfig c;  // paper shapes: one candidate of 2 frames is 512·(5·400 + 1600)·4 B = 7.4 MB
  predictor_config_finalize(c, "test");
  EXPECT_EQ(plan_chunk_default(c, 300, 2), 2);  // 16 MiB budget
  EXPECT_EQ(plan_chunk_default(c, 300, 2, int64_t(2) << 20), 1);  // never below 1
  EXPECT_EQ(plan_chunk_default(c, 300, 2, int64_t(64) << 20), 9);
  EXPECT_EQ(plan_chunk_default(c, 5, 2, int64_t(1) << 40), 5);  // never more than K
}

TEST(PredictorPlan, BadInput) {
  const auto c = tiny("adaln");
  EXPECT_NE(error_of([&] { plan_forward_make<double>(c, 0, 2); }).find("0 candidates"), std::string::npos);
  EXPECT_NE(error_of([&] { plan_forward_make<double>(c, 4, 2, -1); }).find("chunk -1"), std::string::npos);
  auto w = predictor_weights_make<double>(c, false, 3);
  auto pf = plan_forward_make<double>(c, 4, 2, 2);
  std::vector<double> buf(10000);
  MatmulCtx mm;
  EXPECT_NE(error_of([&] { plan_forward_run(mm, pf, w, buf.data(), buf.data(), buf.data(), 5, buf.data(), (double*)nullptr); })
                .find("5 candidates, sized for 1..4"),
            std::string::npos);
}
