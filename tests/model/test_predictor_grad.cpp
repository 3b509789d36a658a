// test_predictor_grad.cpp — finite-difference check (double) of the whole predictor + TF loss, every variant:
// every parameter tensor (sampled entries) and every input (z, actions, proprio).
#include <omp.h>

#include "model/predictor.h"
#include "tests/model/fd_util.h"

using namespace jwm;
using namespace jwm::test;

// Tiny shapes; grid 2×3 is non-square on purpose (column RoPE scaling), Dh values leave unrotated channels.
PredictorConfig tiny_config(const std::string& variant) {
  PredictorConfig c;
  c.variant = variant;
  c.encoder_dim = 20, c.embed_dim = 24, c.depth = 2, c.heads = 2, c.mlp_hidden = 40, c.frames = 3;
  c.grid_h = 2, c.grid_w = 3, c.action_dim = 4, c.action_embed_dim = 4, c.proprio_dim = 3;
  if (variant == "adaln") c.proprio = ProprioMode::feature, c.proprio_embed_dim = 4;
  if (variant == "adaln_zero") c.proprio = ProprioMode::token, c.proprio_embed_dim = 24;
  if (variant == "feature_sincos") c.proprio = ProprioMode::feature, c.proprio_embed_dim = 4;
  if (variant == "feature_rope") c.proprio = ProprioMode::none;
  if (variant == "sequence_rope") c.proprio = ProprioMode::token, c.proprio_embed_dim = 24;
  predictor_config_finalize(c);
  return c;
}

class PredictorGrad : public ::testing::TestWithParam<std::string> {};

TEST_P(PredictorGrad, FiniteDifferences) {
  omp_set_num_threads(1);  // tiny shapes: thread start-up would dominate the ~1000 forwards below
  const PredictorConfig c = tiny_config(GetParam());
  const int64_t B = 2, T = 3;
  auto w = predictor_weights_make<double>(c, true, 7);
  // non-trivial weights everywhere (adaln_zero's zero modulation would hide paths)
  auto rw = randn(w.params.size(), 0.2, 99);
  for (std::size_t i = 0; i < rw.size(); ++i) w.params[i] = rw[i];
  auto acts = predictor_acts_make<double>(c, B, T, true);
  MatmulCtx mm;
  auto z = randn(B * T * c.N * c.encoder_dim, 1, 1), a = randn(B * T * c.action_dim, 1, 2),
       q = randn(B * T * c.proprio_dim, 1, 3);
  const auto ztarget = z;  // targets held fixed so dz checks the input path only
  const std::size_t nprop = c.proprio == ProprioMode::feature ? B * T * c.N * c.proprio_embed_dim
                            : c.proprio == ProprioMode::token ? B * T * c.D
                                                              : 0;
  std::vector<double> dvis(B * T * c.N * c.encoder_dim), dprop(nprop), dqe(B * T * std::max<int64_t>(c.proprio_embed_dim, 1));
  auto f = [&] {
    predictor_forward(mm, acts, w, z.data(), a.data(), q.data(), B, T);
    return predictor_loss_tf<double>(c, acts.vis, ztarget.data(), acts.prop, acts.qe, nullptr, nullptr, nullptr, B, T)
        .total;
  };
  predictor_forward(mm, acts, w, z.data(), a.data(), q.data(), B, T);
  auto parts = predictor_loss_tf<double>(c, acts.vis, ztarget.data(), acts.prop, acts.qe, dvis.data(),
                                         nprop ? dprop.data() : nullptr, c.proprio != ProprioMode::none ? dqe.data() : nullptr, B, T);
  EXPECT_GT(parts.visual, 0);
  if (c.proprio != ProprioMode::none) EXPECT_GT(parts.proprio, 0);
  std::vector<double> dz(z.size(), 0), da(a.size(), 0), dq(q.size(), 0);
  predictor_backward(mm, acts, w, dvis.data(), nprop ? dprop.data() : nullptr,
                     c.proprio != ProprioMode::none ? dqe.data() : nullptr, dz.data(), da.data(), dq.data(), B, T);
  for (const auto& e : w.table.entries)
    fd_check(e.name, w.params.data() + e.offset, std::size_t(e.numel), w.grads.data() + e.offset, f, 12, 1e-9, 1e-5);
  fd_check("input z", z.data(), z.size(), dz.data(), f, 40, 1e-9, 1e-5);
  fd_check("input a", a.data(), a.size(), da.data(), f, 40, 1e-9, 1e-5);
  if (c.proprio != ProprioMode::none) fd_check("input q", q.data(), q.size(), dq.data(), f, 40, 1e-9, 1e-5);
}

INSTANTIATE_TEST_SUITE_P(Variants, PredictorGrad,
                         ::testing::Values("adaln", "adaln_zero", "feature_sincos", "feature_rope", "sequence_rope"));

// The per-token proprio entry (predictor_forward_qe): FD check of the gradient w.r.t. the given embeddings and of
// every weight, in double. The loss uses a fixed proprio target, so qe_tok reaches it only through the predictor.
class PredictorGradQe : public ::testing::TestWithParam<std::string> {};

TEST_P(PredictorGradQe, FiniteDifferences) {
  omp_set_num_threads(1);
  const PredictorConfig c = tiny_config(GetParam());
  ASSERT_NE(c.proprio, ProprioMode::none);
  const int64_t B = 2, T = 3, Qe = c.proprio_embed_dim;
  auto w = predictor_weights_make<double>(c, true, 7);
  auto rw = randn(w.params.size(), 0.2, 99);
  for (std::size_t i = 0; i < rw.size(); ++i) w.params[i] = rw[i];
  auto acts = predictor_acts_make<double>(c, B, T, true);
  MatmulCtx mm;
  const std::size_t nprop = c.proprio == ProprioMode::feature ? B * T * c.N * Qe : B * T * c.D;
  auto z = randn(B * T * c.N * c.encoder_dim, 1, 1), a = randn(B * T * c.action_dim, 1, 2),
       qtok = randn(nprop, 1, 4), qtarget = randn(B * T * Qe, 1, 5);
  const auto ztarget = z;
  std::vector<double> dvis(B * T * c.N * c.encoder_dim), dprop(nprop);
  auto f = [&] {
    predictor_forward_qe(mm, acts, w, z.data(), a.data(), qtok.data(), B, T);
    return predictor_loss_tf<double>(c, acts.vis, ztarget.data(), acts.prop, qtarget.data(), nullptr, nullptr, nullptr,
                                     B, T)
        .total;
  };
  predictor_forward_qe(mm, acts, w, z.data(), a.data(), qtok.data(), B, T);
  predictor_loss_tf<double>(c, acts.vis, ztarget.data(), acts.prop, qtarget.data(), dvis.data(), dprop.data(), nullptr,
                            B, T);
  std::vector<double> dz(z.size(), 0), da(a.size(), 0), dqt(nprop, 0);
  predictor_backward(mm, acts, w, dvis.data(), dprop.data(), (const double*)nullptr, dz.data(), da.data(), dqt.data(), B,
                     T);
  for (const auto& e : w.table.entries) {
    if (e.name.rfind("proprio_encoder.", 0) == 0) {  // skipped by this entry: no gradient may appear
      for (int64_t i = 0; i < e.numel; ++i) ASSERT_EQ(w.grads[std::size_t(e.offset + i)], 0.0) << e.name;
      continue;
    }
    fd_check(e.name, w.params.data() + e.offset, std::size_t(e.numel), w.grads.data() + e.offset, f, 12, 1e-9, 1e-5);
  }
  fd_check("input qe_tok", qtok.data(), qtok.size(), dqt.data(), f, 40, 1e-9, 1e-5);
  fd_check("input z", z.data(), z.size(), dz.data(), f, 20, 1e-9, 1e-5);
  fd_check("input a", a.data(), a.size(), da.data(), f, 20, 1e-9, 1e-5);
  // a non-null dqe_extra is a usage error after the per-token entry
  std::vector<double> dqe(B * T * Qe, 0);
  EXPECT_THROW(predictor_backward(mm, acts, w, dvis.data(), dprop.data(), dqe.data(), (double*)nullptr, (double*)nullptr,
                                  (double*)nullptr, B, T),
               std::exception);
}

INSTANTIATE_TEST_SUITE_P(Variants, PredictorGradQe, ::testing::Values("adaln", "adaln_zero", "feature_sincos"));
