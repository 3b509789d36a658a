// test_planner.cpp — planners on analytic objectives: CEM's exact update rule, CEM and CMA-ES minimizing a shifted
// quadratic and Rosenbrock, GD/Adam on convex objectives, Adam against torch.optim.Adam, the reference-quirk flag.
#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <fstream>
#include <nlohmann/json.hpp>

#include "base/rng.h"
#include "eval/plan/planner.h"
#include "tests/test_util.h"

using namespace jwm;

namespace {

const float kTarget[6] = {0.7f, -1.2f, 0.3f, 2.0f, -0.8f, 0.1f};  // (L=3, A=2)

PlanBatchCost quadratic_batch(int64_t n, std::vector<std::vector<float>>* seen = nullptr) {
  return [n, seen](const float* a, int64_t S, float* cost) {
    if (seen) seen->emplace_back(a, a + S * n);
    for (int64_t s = 0; s < S; ++s) {
      double f = 0;
      for (int64_t i = 0; i < n; ++i) f += std::pow(double(a[s * n + i]) - kTarget[i % 6], 2);
      cost[s] = float(f);
    }
  };
}

double rosenbrock(const float* x, int64_t n) {
  double f = 0;
  for (int64_t i = 0; i + 1 < n; ++i)
    f += 100 * std::pow(double(x[i + 1]) - double(x[i]) * x[i], 2) + std::pow(1 - double(x[i]), 2);
  return f;
}

}  // namespace

TEST(Cem, MinimizesShiftedQuadraticAtPaperBudget) {
  PlannerConfig c;  // 300 samples, 10 elites, 30 iterations, σ0 = 1
  const PlanResult r = plan_cem(c, 3, 2, quadratic_batch(6), 7);
  ASSERT_EQ(r.actions.size(), 6u);
  for (int i = 0; i < 6; ++i) EXPECT_NEAR(r.actions[i], kTarget[i], 1e-2) << i;
  EXPECT_EQ(r.evaluations, 300 * 30);
  ASSERT_EQ(r.cost_per_iter.size(), 30u);
  EXPECT_LT(r.cost_per_iter.back(), 1e-3);
  EXPECT_LT(r.cost_per_iter.back(), r.cost_per_iter.front());
}

// The exact rule of the reference's CEMPlanner: sample 0 is the mean, the new mean is the mean of the K lowest,
// the new σ their unbiased std. Reconstructs iteration 2's batch from iteration 1's using the planner's stream.
TEST(Cem, UpdateRuleIsElitesMeanAndUnbiasedStd) {
  PlannerConfig c;
  c.samples = 20, c.elites = 4, c.iterations = 2, c.var_scale = 0.5;
  const int64_t n = 6;
  std::vector<std::vector<float>> seen;
  plan_cem(c, 3, 2, quadratic_batch(n, &seen), 11);
  ASSERT_EQ(seen.size(), 2u);
  for (int64_t i = 0; i < n; ++i) EXPECT_EQ(seen[0][i], 0.0f);  // μ0 = 0 inserted as sample 0
  std::vector<float> cost(20);
  quadratic_batch(n)(seen[0].data(), 20, cost.data());
  std::vector<int> idx(20);
  for (int i = 0; i < 20; ++i) idx[i] = i;
  std::stable_sort(idx.begin(), idx.end(), [&](int x, int y) { return cost[x] < cost[y]; });
  std::vector<double> mu(n), sd(n);
  for (int64_t i = 0; i < n; ++i) {
    for (int e = 0; e < 4; ++e) mu[i] += seen[0][idx[e] * n + i] / 4.0;
    for (int e = 0; e < 4; ++e) sd[i] += std::pow(seen[0][idx[e] * n + i] - mu[i], 2);
    sd[i] = std::sqrt(sd[i] / 3.0);
  }
  uint64_t rng = rng_key(11, 0x43454d);
  for (int64_t k = 0; k < 20 * n; ++k) rng_normal(rng);  // iteration 1's draws
  for (int64_t s = 0; s < 20; ++s)
    for (int64_t i = 0; i < n; ++i) {
      const double e = rng_normal(rng);
      const double want = s == 0 ? mu[i] : mu[i] + sd[i] * e;
      EXPECT_NEAR(seen[1][s * n + i], want, 1e-5) << s << "," << i;
    }
}

TEST(Cem, ClipsEverySampleToMaxNorms) {
  PlannerConfig c;
  c.iterations = 10;
  c.max_norms = {0.5, 0.1};  // targets lie outside on several dims
  std::vector<std::vector<float>> seen;
  const PlanResult r = plan_cem(c, 3, 2, quadratic_batch(6, &seen), 3);
  for (const auto& b : seen)
    for (std::size_t i = 0; i < b.size(); ++i) ASSERT_LE(std::fabs(b[i]), i % 2 ? 0.1f : 0.5f);
  EXPECT_NEAR(r.actions[1], -0.1f, 1e-3);  // target −1.2 clipped
  EXPECT_NEAR(r.actions[3], 0.1f, 1e-3);   // target 2.0
  EXPECT_NEAR(r.actions[0], 0.5f, 1e-3);   // target 0.7 clipped at 0.5
}

TEST(Cem, DeterministicInSeedAndMomentumSlowsTheMean) {
  PlannerConfig c;
  c.iterations = 3;
  const PlanResult a = plan_cem(c, 3, 2, quadratic_batch(6), 5), b = plan_cem(c, 3, 2, quadratic_batch(6), 5);
  EXPECT_EQ(a.actions, b.actions);
  const PlanResult d = plan_cem(c, 3, 2, quadratic_batch(6), 6);
  EXPECT_NE(a.actions, d.actions);
  c.momentum_mu = 0.9;
  const PlanResult m = plan_cem(c, 3, 2, quadratic_batch(6), 5);
  double ea = 0, em = 0;
  for (int i = 0; i < 6; ++i) ea += std::fabs(a.actions[i] - kTarget[i]), em += std::fabs(m.actions[i] - kTarget[i]);
  EXPECT_GT(em, ea);
}

TEST(Cmaes, MinimizesShiftedQuadraticAtPaperBudget) {
  PlannerConfig c;
  c.kind = PlannerKind::cmaes;
  const PlanResult r = plan_cmaes(c, 3, 2, quadratic_batch(6), 1);
  for (int i = 0; i < 6; ++i) EXPECT_NEAR(r.actions[i], kTarget[i], 1e-2) << i;
  EXPECT_EQ(r.evaluations, 300 * 30);
}

TEST(Cmaes, MinimizesRosenbrock) {
  PlannerConfig c;
  c.kind = PlannerKind::cmaes;
  // the separable variant cannot learn the curved, non-separable valley's orientation, so it converges linearly
  // (Ros & Hansen 2008): 6000 generations of 16 reach ~1e-8
  c.samples = 16, c.iterations = 6000, c.var_scale = 0.5;
  const int64_t n = 6;
  auto cost = [&](const float* a, int64_t S, float* out) {
    for (int64_t s = 0; s < S; ++s) out[s] = float(rosenbrock(a + s * n, n));
  };
  const PlanResult r = plan_cmaes(c, 3, 2, cost, 2);
  for (int i = 0; i < n; ++i) EXPECT_NEAR(r.actions[i], 1.0f, 1e-3) << i;
  EXPECT_LT(rosenbrock(r.actions.data(), n), 1e-6);
  EXPECT_LT(r.cost_per_iter.back(), 1e-6 * r.cost_per_iter.front());
}

// The first generations of separable CMA-ES against the numpy transcription of Hansen's tutorial and Ros & Hansen
// 2008 (tests/reference/cmaes_ref.py, tests/golden/cmaes_sep.json), fed the same normal draws: every candidate
// (which pins σ·√C of the previous update), every generation's lowest cost and the mean after each generation.
// Two cases: Rosenbrock from σ 0.5, and a far sphere from σ 0.05, where h_σ turns 0 (the stalled p_c update and
// its C correction). Tolerance: the two compute the same double expressions in another association, and the
// candidates and the returned mean are float32: 1e-6 relative (a few ulps; a wrong constant is off by percents).
TEST(Cmaes, FirstGenerationsMatchTheReference) {
  std::ifstream f(std::string(JWM_SOURCE_DIR) + "/tests/golden/cmaes_sep.json");
  ASSERT_TRUE(f) << "tests/golden/cmaes_sep.json missing: run /usr/bin/python3 tests/reference/cmaes_ref.py";
  const auto golden = nlohmann::json::parse(f);
  ASSERT_EQ(golden["cases"].size(), 2u);
  for (const auto& j : golden["cases"]) {
    const std::string obj = j["objective"];
    const int64_t L = j["L"], A = j["A"], n = L * A;
    PlannerConfig c;
    c.kind = PlannerKind::cmaes;
    c.samples = j["samples"], c.var_scale = j["var_scale"];
    const uint64_t seed = j["seed"];
    const auto& gens = j["generations"];
    auto cost_fn = [&](std::vector<std::vector<float>>* seen) -> PlanBatchCost {
      return [&, seen](const float* a, int64_t S, float* out) {
        if (seen) seen->emplace_back(a, a + S * n);
        for (int64_t s = 0; s < S; ++s) {
          double v = 0;
          if (obj == "rosenbrock") {
            v = rosenbrock(a + s * n, n);
          } else {
            for (int64_t i = 0; i < n; ++i) v += std::pow(double(a[s * n + i]) - 3.0, 2);
          }
          out[s] = float(v);
        }
      };
    };
    std::vector<std::vector<float>> seen;
    c.iterations = int64_t(gens.size());
    const PlanResult all = plan_cmaes(c, L, A, cost_fn(&seen), seed);
    ASSERT_EQ(seen.size(), gens.size());
    for (std::size_t g = 0; g < gens.size(); ++g) {
      const auto want = gens[g]["candidates"].get<std::vector<double>>();
      ASSERT_EQ(seen[g].size(), want.size());
      for (std::size_t k = 0; k < want.size(); ++k)
        ASSERT_NEAR(seen[g][k], want[k], 1e-6 * (1 + std::fabs(want[k]))) << obj << " generation " << g << " value " << k;
      const auto costs = gens[g]["costs"].get<std::vector<double>>();
      EXPECT_NEAR(all.cost_per_iter[g], *std::min_element(costs.begin(), costs.end()), 1e-5 * (1 + costs[0]))
          << obj << " generation " << g;
      // the mean after generation g is the result of a run of g + 1 generations (same draws)
      c.iterations = int64_t(g + 1);
      const PlanResult r = plan_cmaes(c, L, A, cost_fn(nullptr), seed);
      const auto mean = gens[g]["mean"].get<std::vector<double>>();
      for (int64_t i = 0; i < n; ++i)
        EXPECT_NEAR(r.actions[std::size_t(i)], mean[std::size_t(i)], 1e-6 * (1 + std::fabs(mean[std::size_t(i)])))
            << obj << " generation " << g << " dim " << i;
    }
  }
}

namespace {
// f(a) = Σ w (a − c)² + 0.1 Σ a⁴ (tests/reference/adam_ref.py), float32 like torch.
PlanGradCost convex_grad(const std::vector<float>& w, const std::vector<float>& c) {
  return [w, c](const float* a, float* g) {
    float f = 0;
    for (std::size_t i = 0; i < w.size(); ++i) {
      const float d = a[i] - c[i];
      f += w[i] * d * d + 0.1f * a[i] * a[i] * a[i] * a[i];
      g[i] += 2 * w[i] * d + 0.4f * a[i] * a[i] * a[i];
    }
    return double(f);
  };
}
}  // namespace

TEST(GradientPlanners, GdAndAdamReachTheMinimumOfAConvexObjective) {
  const std::vector<float> w = {1, 0.5, 2, 0.25, 1.5, 3}, c0(kTarget, kTarget + 6);
  PlannerConfig c;
  c.kind = PlannerKind::gd;
  c.lr = 0.05, c.action_noise = 0, c.gd_iterations = 2000;
  const PlanResult gd = plan_gradient(c, 3, 2, convex_grad(w, c0), 4);
  c.kind = PlannerKind::adam;
  c.lr = 0.01;
  const PlanResult ad = plan_gradient(c, 3, 2, convex_grad(w, c0), 4);
  // minimum: 2w(a − c) + 0.4a³ = 0 per coordinate (Newton in double)
  for (int i = 0; i < 6; ++i) {
    double x = c0[i];
    for (int k = 0; k < 50; ++k) x -= (2 * w[i] * (x - c0[i]) + 0.4 * x * x * x) / (2 * w[i] + 1.2 * x * x);
    EXPECT_NEAR(gd.actions[i], x, 1e-4) << i;
    EXPECT_NEAR(ad.actions[i], x, 2e-3) << i;
  }
  EXPECT_LT(gd.cost_per_iter.back(), gd.cost_per_iter.front());
}

TEST(GradientPlanners, AdamMatchesTorchOptimAdam) {
  std::ifstream f(std::string(JWM_SOURCE_DIR) + "/tests/golden/adam_planner.json");
  ASSERT_TRUE(f) << "tests/golden/adam_planner.json missing: run /usr/bin/python3 tests/reference/adam_ref.py";
  const auto j = nlohmann::json::parse(f);
  const std::vector<float> w = j["w"].get<std::vector<float>>(), c0 = j["c"].get<std::vector<float>>();
  const auto iterates = j["iterates"].get<std::vector<std::vector<double>>>();
  const auto losses = j["losses"].get<std::vector<double>>();
  PlannerConfig c;
  c.kind = PlannerKind::adam;
  c.lr = j["lr"].get<double>(), c.adam_beta1 = j["betas"][0], c.adam_beta2 = j["betas"][1], c.adam_eps = j["eps"];
  c.action_noise = 0, c.init_zeros = true;
  for (std::size_t k = 1; k <= iterates.size(); k += 13) {
    c.gd_iterations = int64_t(k);
    const PlanResult r = plan_gradient(c, 3, 2, convex_grad(w, c0), 0);
    for (int i = 0; i < 6; ++i) EXPECT_NEAR(r.actions[i], iterates[k - 1][i], 2e-6) << "step " << k << " dim " << i;
    for (std::size_t s = 0; s < k; ++s) EXPECT_NEAR(r.cost_per_iter[s], losses[s], 1e-5 * (1 + losses[s]));
  }
}

TEST(GradientPlanners, ReferenceQuirkMakesAdamTheGdUpdate) {
  const std::vector<float> w = {1, 0.5, 2, 0.25, 1.5, 3}, c0(kTarget, kTarget + 6);
  PlannerConfig c;
  c.lr = 0.05, c.gd_iterations = 30;  // action noise 0.003 on: same stream for both
  c.kind = PlannerKind::gd;
  const PlanResult gd = plan_gradient(c, 3, 2, convex_grad(w, c0), 9);
  c.kind = PlannerKind::adam;
  c.adam_reference_quirk = true;
  const PlanResult quirk = plan_gradient(c, 3, 2, convex_grad(w, c0), 9);
  EXPECT_EQ(gd.actions, quirk.actions);
  c.adam_reference_quirk = false;
  const PlanResult real = plan_gradient(c, 3, 2, convex_grad(w, c0), 9);
  EXPECT_NE(gd.actions, real.actions);
}

TEST(Planners, BadConfigIsANamedError) {
  PlannerConfig c;
  c.elites = 400;
  EXPECT_NE(test::error_of([&] { plan_cem(c, 3, 2, quadratic_batch(6), 0); }).find("elites = 400"), std::string::npos);
  c = PlannerConfig{};
  c.var_scale = std::nan("");
  EXPECT_NE(test::error_of([&] { plan_cem(c, 3, 2, quadratic_batch(6), 0); }).find("var_scale"), std::string::npos);
  EXPECT_EQ(test::error_of([] { planner_kind_parse("ngopt"); }).find("unknown planner 'ngopt'") != std::string::npos, true);
  c = PlannerConfig{};
  c.kind = PlannerKind::gd;
  EXPECT_NE(test::error_of([&] { plan_run(c, 3, 2, quadratic_batch(6), {}, 0); }).find("no gradients"), std::string::npos);
}
