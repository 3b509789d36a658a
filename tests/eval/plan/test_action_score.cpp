// test_action_score.cpp — the DROID-style action error and score on hand-computed cases, and the protocol's
// defaults (jepa-wms-code.md §4.10).
#include <gtest/gtest.h>

#include "eval/plan/action_score.h"

using namespace jwm;

TEST(ActionScore, ErrorsSumOverStepsThenAbsolutePerDim) {
  // H = 3 steps of 7-d actions
  const float planned[21] = {0.01f, 0.02f, 0, 0.1f, 0, 0, 0.5f,  //
                             0.01f, -0.02f, 0, 0.1f, 0, 0, 0,    //
                             0.01f, 0.00f, 0.03f, 0, 0.2f, 0, 0};
  const float expert[21] = {0.02f, 0, 0, 0, 0, 0, 1,  //
                            0.02f, 0, 0, 0, 0, 0, 0,  //
                            0.02f, 0.05f, -0.03f, 0, 0, -0.1f, 0};
  // Σ planned: x 0.03, y 0, z 0.03, rx 0.2, ry 0.2, rz 0, g 0.5; Σ expert: x 0.06, y 0.05, z −0.03, rz −0.1, g 1
  // Δ: x 0.03, y 0.05, z 0.06 → xyz 0.14; rot 0.2 + 0.2 + 0.1 = 0.5; closure 0.5; total 1.14
  const auto e = action_errors(planned, expert, 3);
  EXPECT_NEAR(e[0], 0.14, 1e-6);
  EXPECT_NEAR(e[1], 0.5, 1e-6);
  EXPECT_NEAR(e[2], 0.5, 1e-6);
  EXPECT_NEAR(e[3], 1.14, 1e-6);
  // opposite errors within a step sequence cancel in the sum (the protocol compares displacements)
  const float a[14] = {0.05f, 0, 0, 0, 0, 0, 0, -0.05f, 0, 0, 0, 0, 0, 0}, z[14] = {};
  EXPECT_NEAR(action_errors(a, z, 2)[0], 0.0, 1e-7);
}

TEST(ActionScore, ScoreIsClippedLinearInTheMeanXyzError) {
  EXPECT_DOUBLE_EQ(action_score_from_error(0.0), 80.0);  // the maximum
  EXPECT_NEAR(action_score_from_error(0.05), 40.0, 1e-12);
  EXPECT_NEAR(action_score_from_error(0.0875), 10.0, 1e-12);
  EXPECT_DOUBLE_EQ(action_score_from_error(0.1), 0.0);
  EXPECT_DOUBLE_EQ(action_score_from_error(0.3), 0.0);  // clipped at 0, never negative
}

TEST(ActionScore, DefaultsAreThePaperProtocol) {
  const ActionScoreConfig c = action_score_defaults();
  EXPECT_EQ(c.episodes, 64);
  EXPECT_EQ(c.horizon, 3);
  EXPECT_EQ(c.planner.kind, PlannerKind::cem);
  EXPECT_EQ(c.planner.iterations, 15);
  EXPECT_EQ(c.planner.samples, 300);
  EXPECT_EQ(c.planner.elites, 10);
  EXPECT_DOUBLE_EQ(c.planner.var_scale, 0.1);
  EXPECT_EQ(c.planner.max_norms, (std::vector<double>{0.1, 0.1, 0.1, 0.1, 0.1, 0.1, 0.75}));
  EXPECT_DOUBLE_EQ(c.objective.alpha, 0.0);
}
