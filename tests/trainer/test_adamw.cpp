// test_adamw.cpp — AdamW + global-norm clipping + cosine WD schedule against torch.optim.AdamW and
// clip_grad_norm_ over four float32 steps (tests/reference/gen_train_golden.py, adamw.safetensors), and the
// schedule's shape on its own.
#include <nlohmann/json.hpp>

#include <omp.h>

#include <cmath>
#include <cstring>
#include <fstream>

#include "tests/model/golden_util.h"
#include "trainer/adamw.h"

using namespace jwm;
using namespace jwm::test;

namespace {

std::vector<float> read_arena(const SafetensorsFile& f, const std::string& prefix, const ParamTable& t) {
  std::vector<float> v(std::size_t(t.total));
  for (const auto& e : t.entries) f.read_f32(prefix + e.name, v.data() + e.offset, e.shape);
  return v;
}

TEST(AdamW, MatchesTorchOverFourStepsWithClippingAndWdSchedule) {
  SafetensorsFile f(golden_path("adamw.safetensors"));
  const auto& md = f.metadata();
  const PredictorConfig c = predictor_config_from_json(nlohmann::json::parse(md.at("config")), f.path());
  const ParamTable t = predictor_param_table(c);
  const int steps = std::stoi(md.at("steps"));
  const double lr = std::stod(md.at("lr")), wd0 = std::stod(md.at("weight_decay")),
               wd1 = std::stod(md.at("final_weight_decay")), clip = std::stod(md.at("clip"));
  const int64_t t_max = std::stoll(md.at("t_max"));
  const AdamWConfig ac{std::stod(md.at("beta1")), std::stod(md.at("beta2")), std::stod(md.at("eps"))};
  std::vector<float> p = read_arena(f, "param0.", t);
  AdamWState s = adamw_init(t);
  int clipped = 0;
  for (int k = 1; k <= steps; ++k) {
    std::vector<float> g = read_arena(f, "grad" + std::to_string(k) + ".", t);
    const double norm = grad_clip_global_norm(g.data(), t.total, clip);
    clipped += norm > clip;
    const std::vector<float> before = p;
    adamw_step(p.data(), g.data(), s, t, ac, lr, cosine_wd_schedule(k, t_max, wd0, wd1));
    const std::vector<float> ref = read_arena(f, "param" + std::to_string(k) + ".", t);
    // the update itself (p_k − p_{k−1}) to float32 rounding: a wrong bias correction, decay group or
    // clip coefficient changes it by far more
    std::vector<double> upd_ref(ref.size());
    std::vector<float> upd(ref.size());
    for (std::size_t i = 0; i < ref.size(); ++i) upd_ref[i] = double(ref[i]) - double(before[i]), upd[i] = p[i] - before[i];
    golden_expect_close("step " + std::to_string(k) + " update", upd.data(), upd_ref, 2e-5);
    float worst = 0;
    for (std::size_t i = 0; i < ref.size(); ++i) worst = std::max(worst, std::fabs(p[i] - ref[i]));
    EXPECT_LE(worst, 1e-6f) << "step " << k;
  }
  EXPECT_EQ(s.step, steps);
  EXPECT_GE(clipped, 2);  // the golden exercises both sides of the clip
  EXPECT_LT(clipped, steps);
}

TEST(AdamW, DecayOnlyOnDecayEntries) {
  PredictorConfig c;
  c.encoder_dim = 8, c.embed_dim = 12, c.depth = 1, c.heads = 2, c.grid_h = c.grid_w = 2, c.proprio_embed_dim = 4;
  predictor_config_finalize(c);
  const ParamTable t = predictor_param_table(c);
  std::vector<float> p(std::size_t(t.total), 1.0f), g(std::size_t(t.total), 0.0f);
  AdamWState s = adamw_init(t);
  adamw_step(p.data(), g.data(), s, t, AdamWConfig{}, 0.1, 0.5);  // zero gradient: only the decay acts
  for (const auto& e : t.entries) EXPECT_FLOAT_EQ(p[std::size_t(e.offset)], e.decay ? 0.95f : 1.0f) << e.name;
}

// The trainer folds the clip into the AdamW pass (grad_scale); it must give the bits of clip-then-step.
TEST(AdamW, FoldedClipEqualsClipThenStepBitwise) {
  PredictorConfig c;
  c.encoder_dim = 8, c.embed_dim = 12, c.depth = 2, c.heads = 2, c.grid_h = c.grid_w = 2, c.proprio_embed_dim = 4;
  predictor_config_finalize(c);
  const ParamTable t = predictor_param_table(c);
  std::vector<float> p0(std::size_t(t.total)), g(std::size_t(t.total));
  for (int64_t i = 0; i < t.total; ++i) p0[std::size_t(i)] = 0.01f * float(i % 97) - 0.3f, g[std::size_t(i)] = 0.05f * float(i % 13) - 0.2f;
  for (const double clip : {0.5, 1e9}) {  // clipped, and not
    std::vector<float> pa = p0, pb = p0, ga = g;
    AdamWState sa = adamw_init(t), sb = adamw_init(t);
    for (int k = 1; k <= 3; ++k) {
      std::vector<float> gk = ga;
      grad_clip_global_norm(gk.data(), t.total, clip);
      adamw_step(pa.data(), gk.data(), sa, t, AdamWConfig{}, 1e-3, 0.05);
      const float cf = grad_clip_coef(grad_global_norm(g.data(), t.total), clip);
      adamw_step(pb.data(), g.data(), sb, t, AdamWConfig{}, 1e-3, 0.05, cf);
    }
    EXPECT_EQ(std::memcmp(pa.data(), pb.data(), pa.size() * sizeof(float)), 0) << "clip " << clip;
    EXPECT_EQ(std::memcmp(sa.v.data(), sb.v.data(), sa.v.size() * sizeof(float)), 0) << "clip " << clip;
  }
  EXPECT_EQ(grad_clip_coef(0.5, 1.0), 1.0f);
  EXPECT_EQ(grad_clip_coef(4.0, 1.0), float(1.0 / (4.0 + 1e-6)));
}

// The norm's summation order is fixed: the same bits for any thread count, and within rounding of a plain sum.
TEST(GradGlobalNorm, SameBitsForAnyThreadCountAndCloseToDirectSum) {
  const int64_t n = 100003;  // several blocks and a ragged tail
  std::vector<float> g(static_cast<std::size_t>(n));
  double direct = 0;
  for (int64_t i = 0; i < n; ++i) {
    g[std::size_t(i)] = std::sin(0.37f * float(i)) * (1.0f + float(i % 7));
    direct += double(g[std::size_t(i)]) * double(g[std::size_t(i)]);
  }
  const int nt0 = omp_get_max_threads();
  omp_set_num_threads(1);
  const double n1 = grad_global_norm(g.data(), n);
  omp_set_num_threads(3);
  const double n3 = grad_global_norm(g.data(), n);
  omp_set_num_threads(nt0);
  EXPECT_EQ(n1, n3);
  EXPECT_NEAR(n1, std::sqrt(direct), 1e-12 * std::sqrt(direct));
  EXPECT_EQ(grad_global_norm(g.data(), 0), 0.0);
  auto sq = [&](int i) { return double(g[std::size_t(i)]) * double(g[std::size_t(i)]); };
  EXPECT_EQ(grad_global_norm(g.data(), 5), std::sqrt(((sq(0) + sq(1)) + (sq(2) + sq(3))) + sq(4)));
}

TEST(WarmupCosineLr, MatchesTheReferenceScheduleOverWholeRuns) {
  // lr_schedule.json: the reference's WarmupCosineSchedule stepped before each optimizer step, as train_run and
  // TrainStep::run call it (step k = global_step + 1, warmup_steps = int(warmup·ipe), T_max = epochs·ipe)
  std::ifstream in(golden_path("lr_schedule.json"));
  ASSERT_TRUE(in) << golden_path("lr_schedule.json");
  const auto j = nlohmann::json::parse(in);
  int decaying = 0, warming = 0;
  for (const auto& c : j.at("cases")) {
    const int64_t epochs = c.at("epochs"), ipe = c.at("ipe");
    const double warmup = c.at("warmup"), start = c.at("start_lr"), ref = c.at("ref_lr"), fin = c.at("final_lr");
    const auto& lr = c.at("lr");
    ASSERT_EQ(int64_t(lr.size()), epochs * ipe);
    for (int64_t k = 1; k <= epochs * ipe; ++k) {
      const double want = lr[std::size_t(k - 1)];
      EXPECT_NEAR(warmup_cosine_lr_schedule(k, int64_t(warmup * double(ipe)), epochs * ipe, start, ref, fin), want,
                  1e-15 * ref)
          << "case epochs " << epochs << " warmup " << warmup << " step " << k;
    }
    decaying += double(lr.back()) < ref;
    warming += double(lr.front()) < ref;
  }
  EXPECT_GE(decaying, 1);  // the golden exercises the decay and the warmup
  EXPECT_GE(warming, 1);
}

TEST(CosineWd, RisesFromRefToFinal) {
  EXPECT_DOUBLE_EQ(cosine_wd_schedule(0, 100, 1e-7, 1e-6), 1e-7);
  EXPECT_NEAR(cosine_wd_schedule(50, 100, 1e-7, 1e-6), 5.5e-7, 1e-18);
  EXPECT_DOUBLE_EQ(cosine_wd_schedule(100, 100, 1e-7, 1e-6), 1e-6);
  EXPECT_LT(cosine_wd_schedule(30, 100, 1e-7, 1e-6), cosine_wd_schedule(31, 100, 1e-7, 1e-6));
  // decreasing schedules are clamped at final from above
  EXPECT_DOUBLE_EQ(cosine_wd_schedule(100, 100, 1e-6, 1e-7), 1e-7);
}

}  // namespace
