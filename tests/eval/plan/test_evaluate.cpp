// test_evaluate.cpp — eval_summarize against values computed by hand: the means, the standard errors of the mean
// with the sample standard deviation (÷ (n − 1), not ÷ n), the success-by-distance fraction at the env's threshold,
// and the eval.csv row they are printed as.
#include <gtest/gtest.h>

#include <cmath>
#include <vector>

#include "eval/plan/evaluate.h"

using namespace jwm;

namespace {
EpisodeRecord record(int64_t ep, bool success, double dist, double plan_s, double ep_s) {
  EpisodeRecord r;
  r.episode = ep, r.success = success, r.final_dist = dist, r.plan_seconds = plan_s, r.episode_seconds = ep_s;
  return r;
}
}  // namespace

TEST(EvalSummarize, HandComputedMeansAndStandardErrors) {
  // success 1, 0, 1, 1: mean 3/4; sample variance (3·(1/4)² + (3/4)²) / 3 = 1/4; SE = √(1/4 / 4) = 1/4
  //   (÷ n would give √(3/16 / 4) = 0.2165).
  // end distance 1, 2, 3, 6: mean 3; squared deviations 4 + 1 + 0 + 9 = 14; SE = √(14/3 / 4) = √(7/6)
  //   (÷ n: √(14/4 / 4) = 0.9354).
  // Wall's success threshold is 4.5: 3 of 4 end distances are below it.
  const std::vector<EpisodeRecord> recs = {record(0, true, 1, 0.5, 1.0), record(1, false, 2, 1.5, 2.0),
                                           record(2, true, 3, 2.5, 3.0), record(3, true, 6, 3.5, 6.0)};
  const EvalSummary s = eval_summarize(recs, "wall");
  EXPECT_EQ(s.episodes, 4);
  EXPECT_DOUBLE_EQ(s.success, 0.75);
  EXPECT_NEAR(s.success_se, 0.25, 1e-12);
  EXPECT_DOUBLE_EQ(s.end_dist, 3.0);
  EXPECT_NEAR(s.end_dist_se, std::sqrt(7.0 / 6.0), 1e-12);
  EXPECT_DOUBLE_EQ(s.succ_dist, 0.75);
  EXPECT_DOUBLE_EQ(s.plan_seconds, 2.0);
  EXPECT_DOUBLE_EQ(s.episode_seconds, 3.0);
  EXPECT_EQ(eval_summary_csv_row(s), "4,0.750000,0.250000,0,3.000000,1.080123,0.750000,3.000,2.000");
}

TEST(EvalSummarize, TwoEpisodesAndOne) {
  // n = 2, success 1, 0: sample variance 1/2, SE = √(1/2 / 2) = 1/2 (÷ n: 0.3536);
  // end distance 0.25, 0.75 (PointMaze threshold 0.5: one below): SE = √(0.125 / 2) = 0.25.
  const EvalSummary s = eval_summarize({record(0, true, 0.25, 0, 0), record(1, false, 0.75, 0, 0)}, "pointmaze");
  EXPECT_DOUBLE_EQ(s.success, 0.5);
  EXPECT_NEAR(s.success_se, 0.5, 1e-12);
  EXPECT_NEAR(s.end_dist_se, 0.25, 1e-12);
  EXPECT_DOUBLE_EQ(s.succ_dist, 0.5);
  // a single episode has no spread to estimate: the standard errors are 0, not NaN
  const EvalSummary one = eval_summarize({record(0, true, 2, 0, 0)}, "wall");
  EXPECT_EQ(one.episodes, 1);
  EXPECT_EQ(one.success_se, 0.0);
  EXPECT_EQ(one.end_dist_se, 0.0);
  EXPECT_EQ(eval_summarize({}, "wall").episodes, 0);
}
