// test_unroll.cpp — the planning unroll against the PyTorch reference of EncPredWM.unroll (tests/reference/unroll_ref.py):
// fed-back visual tokens and per-token proprio embeddings over a sliding window, the gradient through the whole
// unroll to the actions (golden and double-precision finite differences), candidate chunking, window validation.
#include <gtest/gtest.h>

#include <nlohmann/json.hpp>

#include "eval/plan/predictor_model.h"
#include "eval/plan/unroll.h"
#include "model/predictor_plan.h"
#include "model/encoder_pyramid.h"
#include "tests/model/golden_util.h"
#include "tests/test_util.h"

using namespace jwm;
using namespace jwm::test;

namespace {

template <class T>
struct Golden {
  PredictorConfig c;
  PredictorWeights<T> w;
  int64_t S, L, W, V, Pq;
  std::vector<double> ctx_vis, ctx_q, actions, cv, cp, seq_vis, seq_prop, ctx_prop, grad;
};

template <class T>
Golden<T> load(const std::string& variant) {
  SafetensorsFile f(golden_path("unroll_" + variant + ".safetensors"));
  const auto& md = f.metadata();
  Golden<T> g;
  g.c = predictor_config_from_json(nlohmann::json::parse(md.at("config")), f.path());
  g.w = predictor_weights_make<T>(g.c, true, 0);
  for (const auto& e : g.w.table.entries) {
    std::vector<double> v(static_cast<std::size_t>(e.numel));
    f.read_f64(e.name, v.data(), e.shape);
    for (int64_t i = 0; i < e.numel; ++i) g.w.params[std::size_t(e.offset + i)] = T(v[std::size_t(i)]);
  }
  g.S = std::stoll(md.at("S")), g.L = std::stoll(md.at("L")), g.W = std::stoll(md.at("W"));
  g.V = g.c.N * g.c.encoder_dim, g.Pq = predictor_proprio_floats(g.c);
  g.ctx_vis = golden_read(f, "input.ctx_vis"), g.ctx_q = golden_read(f, "input.ctx_q");
  g.actions = golden_read(f, "input.actions"), g.cv = golden_read(f, "input.cv"), g.cp = golden_read(f, "input.cp");
  g.seq_vis = golden_read(f, "output.seq_vis"), g.seq_prop = golden_read(f, "output.seq_prop");
  g.ctx_prop = golden_read(f, "output.ctx_prop"), g.grad = golden_read(f, "output.grad_actions");
  return g;
}

template <class T>
std::vector<T> to(const std::vector<double>& v) {
  return std::vector<T>(v.begin(), v.end());
}

// seq buffers (S, L+1, ·) with the context in frame 0 (proprio through predictor_encode_proprio)
template <class T>
void init_seq(MatmulCtx& mm, Golden<T>& g, std::vector<T>& sv, std::vector<T>& sp, int64_t S) {
  const int64_t F = g.L + 1;
  sv.assign(std::size_t(S * F * g.V), T(0));
  sp.assign(std::size_t(S * F * std::max<int64_t>(g.Pq, 1)), T(0));
  std::vector<T> qe(static_cast<std::size_t>(std::max<int64_t>(g.Pq, 1)));
  const auto q = to<T>(g.ctx_q);
  predictor_encode_proprio(mm, qe.data(), g.w, q.data(), int64_t(1));
  for (int64_t s = 0; s < S; ++s) {
    for (int64_t i = 0; i < g.V; ++i) sv[std::size_t(s * F * g.V + i)] = T(g.ctx_vis[std::size_t(i)]);
    for (int64_t i = 0; i < g.Pq; ++i) sp[std::size_t(s * F * g.Pq + i)] = qe[std::size_t(i)];
  }
}

template <class T>
void check_forward(const std::string& variant, Precision prec, double rtol) {
  auto g = load<T>(variant);
  MatmulCtx mm(prec);
  std::vector<T> sv, sp;
  init_seq(mm, g, sv, sp, g.S);
  golden_expect_close(variant + " ctx proprio embedding", sp.data(), g.ctx_prop, rtol);
  auto acts = predictor_acts_make<T>(g.c, g.S, g.W, false);
  UnrollScratch<T> scr;
  const auto a = to<T>(g.actions);
  predictor_unroll_forward(mm, acts, g.w, sv.data(), sp.data(), a.data(), g.S, g.L, g.W, scr);
  golden_expect_close(variant + " seq_vis", sv.data(), g.seq_vis, rtol);
  golden_expect_close(variant + " seq_prop", sp.data(), g.seq_prop, rtol);
}

// d c_s / d actions[s] for the golden's linear cost, by predictor_unroll_backward one candidate at a time
template <class T>
std::vector<T> backward_all(MatmulCtx& mm, Golden<T>& g) {
  const int64_t F = g.L + 1, A = g.c.action_dim, Pw = std::max<int64_t>(g.Pq, 1);
  auto acts = predictor_acts_make<T>(g.c, 1, g.W, true);
  UnrollScratch<T> scr;
  std::vector<T> grad(g.actions.size(), T(0));
  for (int64_t s = 0; s < g.S; ++s) {
    std::vector<T> sv, sp;
    init_seq(mm, g, sv, sp, 1);
    const auto a = to<T>(std::vector<double>(g.actions.begin() + s * g.L * A, g.actions.begin() + (s + 1) * g.L * A));
    predictor_unroll_forward(mm, acts, g.w, sv.data(), sp.data(), a.data(), 1, g.L, g.W, scr);
    std::vector<T> dv(static_cast<std::size_t>(F * g.V), T(0)), dp(static_cast<std::size_t>(F * Pw), T(0));
    for (int64_t i = 0; i < g.L * g.V; ++i) dv[std::size_t(g.V + i)] = T(g.cv[std::size_t(i)]);
    for (int64_t i = 0; i < g.L * g.Pq; ++i) dp[std::size_t(g.Pq + i)] = T(g.cp[std::size_t(i)]);
    predictor_unroll_backward(mm, acts, g.w, sv.data(), sp.data(), a.data(), g.L, g.W, dv.data(), dp.data(),
                              grad.data() + s * g.L * A, scr);
  }
  return grad;
}

}  // namespace

TEST(Unroll, MatchesPyTorchReferenceDouble) {
  check_forward<double>("adaln", Precision::fp32, 1e-11);
  check_forward<double>("sequence_rope", Precision::fp32, 1e-11);
}

TEST(Unroll, MatchesPyTorchReferenceFloat) {
  check_forward<float>("adaln", Precision::fp32, 2e-5);
  check_forward<float>("sequence_rope", Precision::fp32, 2e-5);
}

TEST(Unroll, GradientThroughTheWholeUnrollMatchesAutograd) {
  for (const char* v : {"adaln", "sequence_rope"}) {
    auto g = load<double>(v);
    MatmulCtx mm;
    const auto grad = backward_all(mm, g);
    golden_expect_close(std::string(v) + " d cost / d actions", grad.data(), g.grad, 1e-10);
  }
}

TEST(Unroll, GradientMatchesFiniteDifferencesInDouble) {
  auto g = load<double>("adaln");
  MatmulCtx mm;
  const auto grad = backward_all(mm, g);
  const int64_t A = g.c.action_dim, F = g.L + 1;
  auto acts = predictor_acts_make<double>(g.c, 1, g.W, false);
  UnrollScratch<double> scr;
  auto cost_of = [&](const std::vector<double>& a) {
    std::vector<double> sv, sp;
    init_seq(mm, g, sv, sp, 1);
    predictor_unroll_forward(mm, acts, g.w, sv.data(), sp.data(), a.data(), 1, g.L, g.W, scr);
    double c = 0;
    for (int64_t i = 0; i < g.L * g.V; ++i) c += g.cv[std::size_t(i)] * sv[std::size_t(g.V + i)];
    for (int64_t i = 0; i < g.L * g.Pq; ++i) c += g.cp[std::size_t(i)] * sp[std::size_t(g.Pq + i)];
    return c;
  };
  (void)F;
  std::vector<double> a(g.actions.begin(), g.actions.begin() + g.L * A);  // candidate 0
  for (int64_t i = 0; i < g.L * A; ++i) {
    const double h = 1e-6, x0 = a[std::size_t(i)];
    a[std::size_t(i)] = x0 + h;
    const double up = cost_of(a);
    a[std::size_t(i)] = x0 - h;
    const double dn = cost_of(a);
    a[std::size_t(i)] = x0;
    const double fd = (up - dn) / (2 * h);
    EXPECT_NEAR(grad[std::size_t(i)], fd, 1e-6 * (1 + std::fabs(fd))) << "action entry " << i;
  }
}

TEST(PredictorModel, ChunkedCandidatesEqualOneBatchAndWindowIsValidated) {
  auto g = load<float>("adaln");
  NormStats st = norm_stats_identity(int(g.c.action_dim), int(g.c.proprio_dim));
  // a pyramid encoder with the golden's 2×3 grid does not exist; use grid/width from the config via a 1-token check
  PyramidConfig pc;
  pc.grid = 2;
  PredictorConfig c = g.c;
  c.grid_h = c.grid_w = 2, c.encoder_dim = 12;  // the 2×2 pyramid: 12 channels (4 scales × RGB)
  predictor_config_finalize(c);
  auto mk = [&](double mem_mb, int64_t window) {
    PredictorModelOptions o;
    o.frameskip = 1, o.window = window, o.memory_mb = mem_mb, o.train_frames = 3, o.max_candidates = 4, o.horizon = 3;
    return predictor_model_make(predictor_weights_make<float>(c, false, 3), pyramid_encoder_make(pc), st, o);
  };
  // room for one candidate's activations (and not two) → chunks of one; below one → an error naming the budget
  const double one_mb = double(predictor_acts_make<float>(c, 1, 2, false, false).floats) * 4.0 / (1024.0 * 1024.0);
  auto big = mk(1024, 2), tiny = mk(1.5 * one_mb, 2);
  EXPECT_EQ(plan_chunk_choose(c, 300, 2, 1.5 * one_mb), 1);
  EXPECT_EQ(plan_chunk_choose(c, 300, 2, 1024), 300);  // the cache rule allows all 300 at this width
  EXPECT_NE(error_of([&] { plan_chunk_choose(c, 300, 2, 0.5 * one_mb); }).find("below one candidate"),
            std::string::npos);
  EXPECT_NE(error_of([&] { mk(0.5 * one_mb, 2); }).find("eval.memory_mb"), std::string::npos);
  WmFrame ctx;
  ctx.vis.assign(4 * 12, 0.3f);
  ctx.prop.assign(std::size_t(big->dims().Pq), 0.1f);
  const int64_t S = 5, L = 3, A = g.c.action_dim;  // S > max_candidates: batches of 4, each chunked
  std::vector<float> a(static_cast<std::size_t>(S * L * A));
  for (std::size_t i = 0; i < a.size(); ++i) a[i] = float(std::sin(0.37 * double(i)));
  const int64_t V = 4 * 12, Pq = big->dims().Pq;
  std::vector<float> v1(static_cast<std::size_t>(S * L * V)), p1(static_cast<std::size_t>(S * L * Pq)), v2(v1.size()), p2(p1.size());
  big->unroll(ctx, a.data(), S, L, false, v1.data(), p1.data());
  tiny->unroll(ctx, a.data(), S, L, false, v2.data(), p2.data());
  for (std::size_t i = 0; i < v1.size(); ++i) ASSERT_NEAR(v1[i], v2[i], 1e-5f * (1 + std::fabs(v1[i]))) << i;
  // last_only gives the last frame of the full unroll
  std::vector<float> vl(static_cast<std::size_t>(S * V)), pl(static_cast<std::size_t>(S * Pq));
  big->unroll(ctx, a.data(), S, L, true, vl.data(), pl.data());
  for (int64_t s = 0; s < S; ++s)
    for (int64_t i = 0; i < V; ++i) ASSERT_EQ(vl[std::size_t(s * V + i)], v1[std::size_t((s * L + L - 1) * V + i)]);
  // W^p ≤ W = train_frames − 1: the last position of a training window was never trained
  EXPECT_NE(error_of([&] { mk(1024, 3); }).find("planning window W^p = 3: expected 1..2"), std::string::npos);
  EXPECT_NE(error_of([&] { mk(1024, 4); }).find("planning window W^p = 4"), std::string::npos);
}

// With feature statistics the predictor sees standardized context features and the caller (the objective) sees raw
// predictions: unroll = unapply(unroll of the same weights on the standardized context), and unroll_grad's
// action gradient is the derivative of that raw-space cost (directional finite differences through unroll()).
TEST(PredictorModel, FeatureStatisticsStandardizeTheContextAndUnstandardizePredictions) {
  auto g = load<float>("adaln");
  PredictorConfig c = g.c;
  c.grid_h = c.grid_w = 2, c.encoder_dim = 12;
  predictor_config_finalize(c);
  const int64_t V = 4 * 12, S = 3, L = 3, A = c.action_dim;
  NormStats raw = norm_stats_identity(int(c.action_dim), int(c.proprio_dim)), st = raw;
  for (int64_t d = 0; d < V; ++d)
    st.feature_mean.push_back(float(0.1 * double(d % 7))), st.feature_std.push_back(float(0.2 + 0.05 * double(d % 5)));
  PyramidConfig pc;
  pc.grid = 2;
  auto mk = [&](const NormStats& s, bool grads) {
    PredictorModelOptions o;
    o.frameskip = 1, o.window = 2, o.train_frames = 3, o.gradients = grads;
    auto w = predictor_weights_make<float>(c, grads, 3);
    // the init zeroes the AdaLN modulation (actions barely matter); perturb every weight so they do
    for (std::size_t i = 0; i < w.params.size(); ++i) w.params[i] += 0.05f * float(std::sin(0.91 * double(i)));
    return predictor_model_make(std::move(w), pyramid_encoder_make(pc), s, o);
  };
  auto with = mk(st, true), without = mk(raw, false);
  WmFrame ctx, ctx_std;
  for (int64_t d = 0; d < V; ++d) ctx.vis.push_back(float(0.5 + 0.3 * std::sin(0.7 * double(d))));
  ctx.prop.assign(std::size_t(with->dims().Pq), 0.1f);
  ctx_std = ctx;
  feature_stats_apply(st, ctx_std.vis.data(), 1);
  std::vector<float> a(static_cast<std::size_t>(S * L * A));
  for (std::size_t i = 0; i < a.size(); ++i) a[i] = float(std::sin(0.37 * double(i)));
  const int64_t Pq = with->dims().Pq;
  std::vector<float> v1(static_cast<std::size_t>(S * L * V)), p1(static_cast<std::size_t>(S * L * Pq)), v2(v1.size()),
      p2(p1.size());
  with->unroll(ctx, a.data(), S, L, false, v1.data(), p1.data());
  without->unroll(ctx_std, a.data(), S, L, false, v2.data(), p2.data());
  feature_stats_unapply(st, v2.data(), S * L);
  for (std::size_t i = 0; i < v1.size(); ++i) ASSERT_NEAR(v1[i], v2[i], 1e-5f * (1 + std::fabs(v1[i]))) << i;
  EXPECT_EQ(p1, p2);
  // the raw-space cost Σ_t Σ_i (v − goal_i)², its gradient by unroll_grad vs a directional central difference
  std::vector<float> goal(static_cast<std::size_t>(V));
  for (int64_t d = 0; d < V; ++d) goal[std::size_t(d)] = float(std::cos(0.3 * double(d)));
  WmObjectiveGrad obj = [&](const float* vis, const float*, int64_t Lo, float* dvis, float*) {
    double cost = 0;
    for (int64_t t = 0; t < Lo; ++t)
      for (int64_t d = 0; d < V; ++d) {
        const double r = double(vis[t * V + d]) - goal[std::size_t(d)];
        cost += r * r;
        dvis[t * V + d] += float(2 * r);
      }
    return cost;
  };
  auto cost_of = [&](const std::vector<float>& act) {
    std::vector<float> v(static_cast<std::size_t>(L * V)), p(static_cast<std::size_t>(L * Pq)), dv(v.size()), dp(p.size());
    with->unroll(ctx, act.data(), 1, L, false, v.data(), p.data());
    return obj(v.data(), p.data(), L, dv.data(), dp.data());
  };
  std::vector<float> a0(a.begin(), a.begin() + L * A), grad(static_cast<std::size_t>(L * A), 0.f), dir(grad.size());
  const double c0 = with->unroll_grad(ctx, a0.data(), L, obj, grad.data());
  EXPECT_NEAR(c0, cost_of(a0), 1e-4 * c0);
  double gd = 0;
  for (std::size_t i = 0; i < dir.size(); ++i) dir[i] = float(std::cos(1.3 * double(i))), gd += double(grad[i]) * dir[i];
  const float h = 1e-2f;
  std::vector<float> up = a0, dn = a0;
  for (std::size_t i = 0; i < dir.size(); ++i) up[i] += h * dir[i], dn[i] -= h * dir[i];
  const double fd = (cost_of(up) - cost_of(dn)) / (2.0 * h);
  EXPECT_NEAR(gd, fd, 2e-2 * (std::fabs(fd) + 1e-3)) << "directional derivative";
  // without the σ chain factor the derivative is off (the test can fail)
  ASSERT_GT(std::fabs(gd), 1e-3);
}
