// test_objective.cpp — L2/L1 + α·proprio planning costs on hand-computed cases, and their gradients by finite
// differences.
#include <gtest/gtest.h>

#include <cmath>
#include <vector>

#include "eval/plan/objective.h"
#include "tests/test_util.h"

using namespace jwm;

TEST(Objective, HandComputedL2AndL1LastStep) {
  // 2 predicted frames, V = 4 visual floats, Pq = 2
  const std::vector<float> vis = {9, 9, 9, 9, /* last */ 1, 2, 3, 4}, prop = {5, 5, /* last */ 1, -1};
  const std::vector<float> gv = {0, 2, 3, 6}, gp = {0, 1};
  ObjectiveConfig c;  // L2, α 0.1, last step
  // visual MSE (1 + 0 + 0 + 4)/4 = 1.25; proprio MSE (1 + 4)/2 = 2.5 → 1.25 + 0.25
  EXPECT_NEAR(objective_cost(c, vis.data(), prop.data(), gv.data(), gp.data(), 2, 4, 2, nullptr, nullptr), 1.5, 1e-12);
  c.kind = ObjectiveKind::l1;  // (1 + 0 + 0 + 2)/4 = 0.75; (1 + 2)/2 = 1.5 → 0.75 + 0.15
  EXPECT_NEAR(objective_cost(c, vis.data(), prop.data(), gv.data(), gp.data(), 2, 4, 2, nullptr, nullptr), 0.9, 1e-12);
  c.alpha = 0;
  EXPECT_NEAR(objective_cost(c, vis.data(), prop.data(), gv.data(), gp.data(), 2, 4, 2, nullptr, nullptr), 0.75, 1e-12);
  c.sum_all = true;  // + frame 0: (9+7+6+3)/4 = 6.25
  EXPECT_NEAR(objective_cost(c, vis.data(), prop.data(), gv.data(), gp.data(), 2, 4, 2, nullptr, nullptr), 7.0, 1e-12);
  EXPECT_EQ(objective_kind_parse("l1"), ObjectiveKind::l1);
  EXPECT_NE(test::error_of([] { objective_kind_parse("cos"); }).find("expected L2 or L1"), std::string::npos);
}

TEST(Objective, GradientMatchesFiniteDifferences) {
  const int64_t Lo = 3, V = 5, Pq = 3;
  std::vector<float> vis(Lo * V), prop(Lo * Pq), gv(V), gp(Pq);
  for (std::size_t i = 0; i < vis.size(); ++i) vis[i] = float(std::sin(1.3 * i + 0.2));
  for (std::size_t i = 0; i < prop.size(); ++i) prop[i] = float(std::cos(0.7 * i));
  for (std::size_t i = 0; i < gv.size(); ++i) gv[i] = float(0.3 * i - 0.5);
  for (std::size_t i = 0; i < gp.size(); ++i) gp[i] = float(-0.2 * i);
  for (auto kind : {ObjectiveKind::l2, ObjectiveKind::l1})
    for (bool sum : {false, true}) {
      ObjectiveConfig c{kind, 0.3, sum};
      std::vector<float> dv(vis.size(), 0.f), dp(prop.size(), 0.f);
      objective_cost(c, vis.data(), prop.data(), gv.data(), gp.data(), Lo, V, Pq, dv.data(), dp.data());
      auto fd = [&](std::vector<float>& x, std::size_t i) {
        const float h = 1e-3f, x0 = x[i];
        x[i] = x0 + h;
        const double up = objective_cost(c, vis.data(), prop.data(), gv.data(), gp.data(), Lo, V, Pq, nullptr, nullptr);
        x[i] = x0 - h;
        const double dn = objective_cost(c, vis.data(), prop.data(), gv.data(), gp.data(), Lo, V, Pq, nullptr, nullptr);
        x[i] = x0;
        return (up - dn) / (2 * h);
      };
      for (std::size_t i = 0; i < vis.size(); ++i) EXPECT_NEAR(dv[i], fd(vis, i), 2e-3) << "vis " << i;
      for (std::size_t i = 0; i < prop.size(); ++i) EXPECT_NEAR(dp[i], fd(prop, i), 2e-3) << "prop " << i;
      if (!sum)  // only the last frame carries gradient
        for (int64_t i = 0; i < (Lo - 1) * V; ++i) EXPECT_EQ(dv[i], 0.f);
    }
}
