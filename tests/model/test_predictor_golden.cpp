// test_predictor_golden.cpp — the C++ predictor against the PyTorch reference (tests/reference/predictor_ref.py):
// same weights, same inputs → outputs, loss, every parameter gradient and the input gradients agree.
// Goldens are float64 (tests/reference/gen_golden.py); we run the double path (exact to ~1e-12), the fp32 path
// (oneDNN) and the bf16 mode, each with its own tolerance.
#include <nlohmann/json.hpp>

#include "model/predictor.h"
#include "tests/model/golden_util.h"

using namespace jwm;
using namespace jwm::test;

namespace {

struct GoldenRun {
  double worst_output = 0, worst_grad = 0;
};

template <class T>
GoldenRun run_golden(const std::string& variant, Precision prec, double rtol_out, double rtol_grad) {
  SafetensorsFile f(golden_path("predictor_" + variant + ".safetensors"));
  const auto& md = f.metadata();
  PredictorConfig c = predictor_config_from_json(nlohmann::json::parse(md.at("config")), f.path());
  const int64_t B = std::stoll(md.at("B")), Tn = std::stoll(md.at("T"));
  auto w = predictor_weights_make<T>(c, true, 0);
  for (const auto& e : w.table.entries) {
    std::vector<double> v(std::size_t(e.numel));
    f.read_f64(e.name, v.data(), e.shape);  // fails naming the tensor if name or shape differ
    for (int64_t i = 0; i < e.numel; ++i) w.params[std::size_t(e.offset + i)] = T(v[std::size_t(i)]);
  }
  auto to = [](const std::vector<double>& v) { return std::vector<T>(v.begin(), v.end()); };
  auto z = to(golden_read(f, "input.z")), a = to(golden_read(f, "input.a")), q = to(golden_read(f, "input.q"));
  MatmulCtx mm(prec);
  auto acts = predictor_acts_make<T>(c, B, Tn, true);
  predictor_forward(mm, acts, w, z.data(), a.data(), q.data(), B, Tn);
  const bool has_prop = c.proprio != ProprioMode::none;
  const std::size_t nprop = has_prop ? golden_read(f, "output.prop").size() : 0;
  std::vector<T> dvis(z.size()), dprop(std::max<std::size_t>(nprop, 1)), dqe(std::size_t(B * Tn * std::max<int64_t>(c.proprio_embed_dim, 1)));
  auto loss = predictor_loss_tf<T>(c, acts.vis, z.data(), acts.prop, acts.qe, dvis.data(), has_prop ? dprop.data() : nullptr,
                                   has_prop ? dqe.data() : nullptr, B, Tn);
  std::vector<T> dz(z.size(), 0), da(a.size(), 0), dq(q.size(), 0);
  predictor_backward(mm, acts, w, dvis.data(), has_prop ? dprop.data() : nullptr, has_prop ? dqe.data() : nullptr,
                     dz.data(), da.data(), dq.data(), B, Tn);
  GoldenRun r;
  r.worst_output = std::max(r.worst_output, golden_expect_close(variant + " output.vis", acts.vis, golden_read(f, "output.vis"), rtol_out));
  if (has_prop)
    r.worst_output = std::max(r.worst_output, golden_expect_close(variant + " output.prop", acts.prop, golden_read(f, "output.prop"), rtol_out));
  const double ref_loss = golden_read(f, "output.loss")[0];
  EXPECT_NEAR(loss.total, ref_loss, rtol_out * std::fabs(ref_loss)) << variant << " loss";
  for (const auto& e : w.table.entries)
    r.worst_grad = std::max(r.worst_grad, golden_expect_close(variant + " grad." + e.name, w.grads.data() + e.offset,
                                                              golden_read(f, "grad." + e.name), rtol_grad));
  r.worst_grad = std::max(r.worst_grad, golden_expect_close(variant + " grad_input.z", dz.data(), golden_read(f, "grad_input.z"), rtol_grad));
  r.worst_grad = std::max(r.worst_grad, golden_expect_close(variant + " grad_input.a", da.data(), golden_read(f, "grad_input.a"), rtol_grad));
  if (has_prop)
    r.worst_grad = std::max(r.worst_grad, golden_expect_close(variant + " grad_input.q", dq.data(), golden_read(f, "grad_input.q"), rtol_grad));
  return r;
}

}  // namespace

class PredictorGolden : public ::testing::TestWithParam<std::string> {};

TEST_P(PredictorGolden, Float64MatchesPyTorch) { run_golden<double>(GetParam(), Precision::fp32, 1e-12, 1e-10); }

// fp32: oneDNN matmuls + fp32 elementwise (erf/exp approximations < 2e-7): ≈1e-5 relative as per layer.
TEST_P(PredictorGolden, Float32MatchesPyTorch) {
  auto r = run_golden<float>(GetParam(), Precision::fp32, 1e-5, 1e-5);
  RecordProperty("worst_output_rel", std::to_string(r.worst_output));
  RecordProperty("worst_grad_rel", std::to_string(r.worst_grad));
}

// bf16: every matmul input is rounded to bf16 (8 mantissa bits, relative rounding error ≤ 2^-9 ≈ 2e-3 per
// element). A depth-2 predictor chains ~10 matmuls on any path (embed, 2×(qkv, QK, PV, proj, fc1, fc2), proj)
// and backward as many again; independent rounding errors add in quadrature, so sqrt(20)·2^-9 ≈ 9e-3 is the
// expected relative L2 error of a gradient; the bound is 3× that. fp32 at this bound would be a broken test,
// so the test also requires that bf16 is measurably *less* accurate than fp32 (it really ran in bf16).
TEST_P(PredictorGolden, BFloat16WithinItsTolerance) {
  auto r32 = run_golden<float>(GetParam(), Precision::fp32, 1e-5, 1e-5);
  auto r16 = run_golden<float>(GetParam(), Precision::bf16, 3e-2, 3e-2);
  EXPECT_GT(r16.worst_grad, 10 * r32.worst_grad) << "bf16 mode gave fp32 accuracy: is it really rounding?";
  RecordProperty("bf16_worst_output_rel", std::to_string(r16.worst_output));
  RecordProperty("bf16_worst_grad_rel", std::to_string(r16.worst_grad));
}

INSTANTIATE_TEST_SUITE_P(Variants, PredictorGolden,
                         ::testing::Values("adaln", "adaln_zero", "feature_sincos", "feature_rope", "sequence_rope"));
