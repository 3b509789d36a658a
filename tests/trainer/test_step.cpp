// test_step.cpp — the training step against the PyTorch reference objective (tests/reference/
// gen_train_golden.py: TF + R-step rollout + clip + AdamW), the last-gradient-only rollout against a
// hand-built finite-difference oracle, and learning on synthetic dynamics for every conditioning variant.
#include <nlohmann/json.hpp>

#include <random>

#include "comm/comm.h"
#include "tests/model/golden_util.h"
#include "tests/test_util.h"
#include "trainer/step.h"

JWM_TEST_MPI_ENVIRONMENT()

using namespace jwm;
using namespace jwm::test;

namespace {

struct Golden {
  PredictorConfig c;
  int64_t B, T;
  int R, Wt, t;
  std::vector<double> z, a, q;
};

template <class T>
void load_params(const SafetensorsFile& f, PredictorWeights<T>& w) {
  for (const auto& e : w.table.entries) {
    std::vector<double> v(std::size_t(e.numel));
    f.read_f64(e.name, v.data(), e.shape);
    for (int64_t i = 0; i < e.numel; ++i) w.params[std::size_t(e.offset + i)] = T(v[std::size_t(i)]);
  }
}

Golden golden_open(const SafetensorsFile& f) {
  const auto& md = f.metadata();
  Golden g;
  g.c = predictor_config_from_json(nlohmann::json::parse(md.at("config")), f.path());
  g.B = std::stoll(md.at("B")), g.T = std::stoll(md.at("T"));
  g.R = std::stoi(md.at("rollout_steps")), g.Wt = std::stoi(md.at("rollout_window"));
  g.t = md.at("rollout_t") == "all" ? kRolloutAllPrefixes : std::stoi(md.at("rollout_t"));
  g.z = golden_read(f, "input.z"), g.a = golden_read(f, "input.a"), g.q = golden_read(f, "input.q");
  return g;
}

class TrainGolden : public ::testing::TestWithParam<const char*> {};

TEST_P(TrainGolden, ObjectiveAndGradientsMatchInDouble) {
  SafetensorsFile f(golden_path(std::string("train_step_") + GetParam() + ".safetensors"));
  const Golden g = golden_open(f);
  auto w = predictor_weights_make<double>(g.c, true, 0);
  load_params(f, w);
  MatmulCtx mm;
  auto wk = objective_make_work<double>(g.c, g.B, g.T);
  const LossReport r = objective_forward_backward(mm, wk, w, g.z.data(), g.a.data(), g.q.data(), g.B, g.T, g.t,
                                                  TrainObjectiveConfig{g.R, g.Wt}, nullptr);
  EXPECT_NEAR(r.total, golden_read(f, "output.loss")[0], 1e-12);
  EXPECT_NEAR(r.tf_visual, golden_read(f, "output.tf_visual")[0], 1e-12);
  ASSERT_EQ(int(r.roll_visual.size()), g.R - 1);
  for (int h = 0; h + 1 < g.R; ++h) {
    EXPECT_NEAR(r.roll_visual[std::size_t(h)], golden_read(f, "output.roll_visual." + std::to_string(h))[0], 1e-12);
    if (g.c.proprio != ProprioMode::none) {
      EXPECT_NEAR(r.roll_proprio[std::size_t(h)], golden_read(f, "output.roll_proprio." + std::to_string(h))[0], 1e-12);
    }
  }
  for (const auto& e : w.table.entries)
    golden_expect_close("grad." + e.name, w.grads.data() + e.offset, golden_read(f, "grad." + e.name), 1e-10);
}

TEST_P(TrainGolden, FullFloatStepWithClipAndAdamW) {
  SafetensorsFile f(golden_path(std::string("train_step_") + GetParam() + ".safetensors"));
  const Golden g = golden_open(f);
  const auto& md = f.metadata();
  RunConfig rc;
  rc.predictor = g.c;
  rc.data.train.frames = int(g.T);
  rc.training.rollout_steps = g.R, rc.training.rollout_window = g.Wt;
  // "all" goes through the config (training.rollout_prefixes → rollout_prefix_draw), a single prefix is forced
  if (g.t == kRolloutAllPrefixes) rc.training.rollout_prefixes = RolloutPrefixes::all;
  rc.optim.lr = std::stod(md.at("lr"));
  rc.optim.weight_decay = std::stod(md.at("weight_decay"));
  rc.optim.final_weight_decay = std::stod(md.at("final_weight_decay"));
  rc.optim.clip_grad = std::stod(md.at("clip"));
  auto w = predictor_weights_make<float>(g.c, true, 0);
  load_params(f, w);
  const std::vector<float> before = w.params;
  Comm comm;
  TrainStep step(comm, rc, w, g.B);
  Batch b;
  b.B = g.B, b.T = int(g.T), b.N = int(g.c.N), b.E = int(g.c.encoder_dim), b.A = int(g.c.action_dim),
  b.Q = int(g.c.proprio_dim);
  b.z.assign(g.z.begin(), g.z.end()), b.a.assign(g.a.begin(), g.a.end()), b.q.assign(g.q.begin(), g.q.end());
  const StepResult r = step.run(b, 0, std::stoll(md.at("t_max")), g.t == kRolloutAllPrefixes ? -1 : g.t);
  EXPECT_NEAR(r.loss.total, golden_read(f, "output.loss")[0], 1e-5 * golden_read(f, "output.loss")[0]);
  EXPECT_NEAR(r.grad_norm, golden_read(f, "output.grad_norm")[0], 1e-5 * golden_read(f, "output.grad_norm")[0]);
  EXPECT_GT(r.grad_norm, 1.0);  // the clip is active in every case
  // the update p1 − p0: one Adam step is ≈ lr·g/(|g| + eps) per element plus the decay, so float32 gradient
  // rounding moves it only where |g| is tiny; 1e-3 relative over each tensor's update. Exception: the key-bias
  // channels that RoPE leaves unrotated (channel ≥ 3d within a head, docs/predictor.md §6) have an exactly zero
  // gradient — a constant added to every key shifts each query's scores by a constant, which the softmax
  // ignores — so their float32 gradient is rounding noise (~1e-9) and Adam's update is noise/(|noise| + 1e-8)·lr:
  // arbitrary but bounded by lr. Checked separately (and that the reference's update there is ~0).
  const int64_t D = g.c.D, Dh = g.c.Dh, d3 = 3 * (2 * ((Dh / 3) / 2));
  auto zero_grad_key_bias = [&](int64_t i) { return i >= D && i < 2 * D && (i - D) % Dh >= d3; };
  for (const auto& e : w.table.entries) {
    const auto ref = golden_read(f, "updated." + e.name);
    const bool qkv_b = e.name.find("attn.qkv.bias") != std::string::npos;
    std::vector<double> du;
    std::vector<float> d;
    for (std::size_t i = 0; i < ref.size(); ++i) {
      const double r = ref[i] - double(before[std::size_t(e.offset) + i]);
      const float x = w.params[std::size_t(e.offset) + i] - before[std::size_t(e.offset) + i];
      if (qkv_b && zero_grad_key_bias(int64_t(i))) {
        EXPECT_LE(std::fabs(x), 1.01 * rc.optim.lr) << e.name << "[" << i << "]";
        EXPECT_LE(std::fabs(r), 1e-3 * rc.optim.lr) << e.name << "[" << i << "]: the reference's key-bias gradient is ~0";
        continue;
      }
      du.push_back(r), d.push_back(x);
    }
    golden_expect_close("update." + e.name, d.data(), du, 1e-3);
  }
}

// *_all_*: training.rollout_prefixes all (every prefix in one step, each weighted 1/(T−R))
INSTANTIATE_TEST_SUITE_P(Cases, TrainGolden, ::testing::Values("adaln_r2", "sequence_r3", "feature_r2", "adaln_all_r2",
                                                               "sequence_all_r3"));

// ---- last-gradient-only: the rollout's gradient is the gradient of its LAST predictor call with every
// input held at its value (context from the unperturbed parameters), not the total derivative.

PredictorConfig tiny(const std::string& variant, ProprioMode pm) {
  PredictorConfig c;
  c.variant = variant;
  c.encoder_dim = 6, c.embed_dim = 12, c.depth = 1, c.heads = 2, c.mlp_hidden = 16, c.frames = 5;
  c.grid_h = 2, c.grid_w = 2, c.action_dim = 3, c.action_embed_dim = 4, c.proprio = pm, c.proprio_dim = 2;
  c.proprio_embed_dim = pm == ProprioMode::token ? 12 : 4;
  if (pm == ProprioMode::token && variant.rfind("feature", 0) == 0) c.proprio_embed_dim = 16;
  predictor_config_finalize(c);
  return c;
}

std::vector<double> randn(std::size_t n, uint64_t seed, double s = 1.0) {
  std::mt19937_64 g(seed);
  std::normal_distribution<double> d(0, s);
  std::vector<double> v(n);
  for (auto& x : v) x = d(g);
  return v;
}

// Oracle objective in double: TF at θ, rollout calls at θ on contexts built at θ0 (frozen).
double oracle_loss(const PredictorConfig& c, const std::vector<double>& theta, const std::vector<double>& theta0,
                   const std::vector<double>& z, const std::vector<double>& a, const std::vector<double>& q, int64_t B,
                   int64_t T, int R, int Wt, int t, bool frozen) {
  MatmulCtx mm;
  auto w = predictor_weights_make<double>(c, true, 0), w0 = predictor_weights_make<double>(c, true, 0);
  w.params = theta, w0.params = frozen ? theta0 : theta;
  auto wk = objective_make_work<double>(c, B, T);
  // TF term at θ (the objective with R = 1 is L_TF alone; rescale its 1/(1+1)... no: R = 1 weight is 1/2)
  double total = objective_forward_backward(mm, wk, w, z.data(), a.data(), q.data(), B, T, 0, TrainObjectiveConfig{1, Wt},
                                            nullptr).total * 2.0 / (R + 1);
  // context from θ0 (frozen) or θ (total derivative)
  auto acts = predictor_acts_make<double>(c, B, T, false);
  predictor_forward(mm, acts, w0, z.data(), a.data(), q.data(), B, T);
  const int64_t fr = c.N * c.encoder_dim;
  const int64_t pt = predictor_proprio_floats(c);
  std::vector<double> qtok(std::size_t(std::max<int64_t>(B * T * pt, 1))), ctx_z(z.size()), ctx_q(qtok.size());
  if (pt) predictor_encode_proprio(mm, qtok.data(), w0, q.data(), B * T);
  ctx_z = z, ctx_q = qtok;
  for (int64_t b = 0; b < B; ++b) {
    std::copy_n(acts.vis + (b * T + t) * fr, fr, ctx_z.begin() + (b * T + t + 1) * fr);
    if (pt) std::copy_n(acts.prop + (b * T + t) * pt, pt, ctx_q.begin() + (b * T + t + 1) * pt);
  }
  std::vector<double> qtok_target(qtok.size());
  if (pt) predictor_encode_proprio(mm, qtok_target.data(), w0, q.data(), B * T);  // targets detached: at θ0
  auto racts = predictor_acts_make<double>(c, B, T, false);
  for (int h = 0; h + 2 <= R; ++h) {
    const int64_t e = t + 1 + h, s = std::max<int64_t>(0, e + 1 - Wt), Tw = e - s + 1;
    std::vector<double> wz(std::size_t(B * Tw * fr)), wa(std::size_t(B * Tw * c.action_dim)), wq(std::size_t(std::max<int64_t>(B * Tw * pt, 1)));
    for (int64_t b = 0; b < B; ++b) {
      std::copy_n(ctx_z.begin() + (b * T + s) * fr, Tw * fr, wz.begin() + b * Tw * fr);
      std::copy_n(a.begin() + (b * T + s) * c.action_dim, Tw * c.action_dim, wa.begin() + b * Tw * c.action_dim);
      if (pt) std::copy_n(ctx_q.begin() + (b * T + s) * pt, Tw * pt, wq.begin() + b * Tw * pt);
    }
    // the last call at θ
    if (pt) predictor_forward_qe(mm, racts, w, wz.data(), wa.data(), wq.data(), B, Tw);
    else predictor_forward(mm, racts, w, wz.data(), wa.data(), (const double*)nullptr, B, Tw);
    double lv = 0, lp = 0;
    for (int64_t b = 0; b < B; ++b) {
      for (int64_t i = 0; i < fr; ++i) {
        const double d = racts.vis[(b * Tw + Tw - 1) * fr + i] - z[std::size_t((b * T + e + 1) * fr + i)];
        lv += d * d;
      }
      for (int64_t i = 0; i < pt; ++i) {
        const double d = racts.prop[(b * Tw + Tw - 1) * pt + i] - qtok_target[std::size_t((b * T + e + 1) * pt + i)];
        lp += d * d;
      }
    }
    total += (lv / double(B * fr) + (pt ? lp / double(B * pt) : 0.0)) / R;
    // the context of the next step: the prediction at θ0 (frozen) — recomputed with w0
    if (pt) predictor_forward_qe(mm, racts, w0, wz.data(), wa.data(), wq.data(), B, Tw);
    else predictor_forward(mm, racts, w0, wz.data(), wa.data(), (const double*)nullptr, B, Tw);
    for (int64_t b = 0; b < B; ++b) {
      std::copy_n(racts.vis + (b * Tw + Tw - 1) * fr, fr, ctx_z.begin() + (b * T + e + 1) * fr);
      if (pt) std::copy_n(racts.prop + (b * Tw + Tw - 1) * pt, pt, ctx_q.begin() + (b * T + e + 1) * pt);
    }
  }
  return total;
}

TEST(Rollout, GradientFlowsOnlyThroughTheLastCall) {
  for (auto [variant, pm] : {std::pair{"adaln", ProprioMode::feature}, std::pair{"sequence_rope", ProprioMode::token}}) {
    const PredictorConfig c = tiny(variant, pm);
    const int64_t B = 2, T = 5;
    const int R = 3, Wt = 3, t = 1;
    auto w = predictor_weights_make<double>(c, true, 5);
    for (auto& p : w.params) p *= 5.0;  // away from the tiny init so every path carries signal
    const auto z = randn(std::size_t(B * T * c.N * c.encoder_dim), 1), a = randn(std::size_t(B * T * c.action_dim), 2),
               q = randn(std::size_t(B * T * c.proprio_dim), 3);
    MatmulCtx mm;
    auto wk = objective_make_work<double>(c, B, T);
    objective_forward_backward(mm, wk, w, z.data(), a.data(), q.data(), B, T, t, TrainObjectiveConfig{R, Wt}, nullptr);
    const auto dir = randn(w.params.size(), 9);
    double gd = 0;
    for (std::size_t i = 0; i < dir.size(); ++i) gd += w.grads[i] * dir[i];
    const double eps = 1e-5;
    auto fd = [&](bool frozen) {
      std::vector<double> tp = w.params, tm = w.params;
      for (std::size_t i = 0; i < dir.size(); ++i) tp[i] += eps * dir[i], tm[i] -= eps * dir[i];
      return (oracle_loss(c, tp, w.params, z, a, q, B, T, R, Wt, t, frozen) -
              oracle_loss(c, tm, w.params, z, a, q, B, T, R, Wt, t, frozen)) / (2 * eps);
    };
    const double fd_frozen = fd(true), fd_total = fd(false);
    EXPECT_NEAR(gd, fd_frozen, 1e-6 * std::max(1.0, std::fabs(fd_frozen))) << variant;
    // and it is NOT the total derivative through the fed-back context (the test has the power to tell)
    EXPECT_GT(std::fabs(gd - fd_total), 1e-3 * std::fabs(fd_total)) << variant;
  }
}

// ---- learning: a dynamics the predictor represents exactly — every token of frame t+1 is the same linear
// function of the action — drives the loss to near zero for every conditioning variant.
TEST(Learning, LossGoesToNearZeroOnSyntheticDynamics) {
  Comm comm;
  for (const char* variant : {"adaln", "adaln_zero", "feature_sincos", "feature_rope", "sequence_rope"}) {
    PredictorConfig c;
    c.variant = variant;
    c.encoder_dim = 4, c.embed_dim = 16, c.depth = 1, c.heads = 2, c.mlp_hidden = 32, c.frames = 3;
    c.grid_h = 2, c.grid_w = 2, c.action_dim = 2, c.action_embed_dim = 4;
    c.proprio = ProprioMode::feature, c.proprio_dim = 2, c.proprio_embed_dim = 4;
    if (std::string(variant) == "sequence_rope") c.proprio = ProprioMode::none;
    predictor_config_finalize(c);
    RunConfig rc;
    rc.predictor = c;
    rc.data.train.frames = 3;
    rc.training.rollout_steps = 2, rc.training.rollout_window = 2, rc.training.seed = 1;
    rc.optim.lr = 3e-3, rc.optim.weight_decay = rc.optim.final_weight_decay = 0;
    const int64_t B = 16, T = 3, fr = c.N * c.encoder_dim;
    auto w = predictor_weights_make<float>(c, true, 3);
    TrainStep step(comm, rc, w, B);
    std::mt19937_64 g(11);
    std::normal_distribution<float> nd(0, 1);
    const float M[4][2] = {{0.8f, -0.3f}, {0.1f, 0.9f}, {-0.5f, 0.4f}, {0.3f, 0.2f}};
    Batch b;
    b.B = B, b.T = int(T), b.N = int(c.N), b.E = int(c.encoder_dim), b.A = 2, b.Q = 2;
    b.z.resize(std::size_t(B * T * fr)), b.a.resize(std::size_t(B * T * 2)), b.q.resize(std::size_t(B * T * 2));
    double first = 0, last = 0;
    const int steps = 400;
    for (int it = 0; it < steps; ++it) {
      for (int64_t s = 0; s < B; ++s)
        for (int64_t t = 0; t < T; ++t) {
          float* a = &b.a[std::size_t((s * T + t) * 2)];
          a[0] = nd(g), a[1] = nd(g);
          b.q[std::size_t((s * T + t) * 2)] = a[0], b.q[std::size_t((s * T + t) * 2 + 1)] = a[1];
          // frame t+1's features depend on the action after frame t only (frame 0: action "−1" = zero)
          const float* ap = t > 0 ? &b.a[std::size_t((s * T + t - 1) * 2)] : nullptr;
          for (int64_t n = 0; n < c.N; ++n)
            for (int64_t e = 0; e < c.encoder_dim; ++e)
              b.z[std::size_t((s * T + t) * fr + n * c.encoder_dim + e)] =
                  ap ? M[e][0] * ap[0] + M[e][1] * ap[1] + 0.1f * float(n) : 0.1f * float(n);
        }
      const double l = step.run(b, it, steps).loss.tf_visual;
      if (it == 0) first = l;
      last = l;
    }
    EXPECT_LT(last, 0.02 * first) << variant << ": first " << first << " last " << last;
  }
}

}  // namespace
