// test_rank_stats.cpp — average ranks with ties and Spearman's ρ against hand-computed values.
#include <gtest/gtest.h>

#include <cmath>
#include <vector>

#include "base/check.h"
#include "base/rank_stats.h"

using namespace jwm;

TEST(RankStats, TiesShareTheAverageRank) {
  EXPECT_EQ(stats_ranks({3.0, 1.0, 2.0}), (std::vector<double>{2, 0, 1}));
  EXPECT_EQ(stats_ranks({5.0, 1.0, 5.0, 0.0}), (std::vector<double>{2.5, 1, 2.5, 0}));
  EXPECT_THROW(stats_ranks({1.0, NAN}), Error);
}

TEST(RankStats, SpearmanHandComputed) {
  // monotone but not linear: ρ = 1; reversed: −1
  EXPECT_DOUBLE_EQ(stats_spearman({1, 2, 3, 4}, {1, 8, 27, 64}), 1.0);
  EXPECT_DOUBLE_EQ(stats_spearman({1, 2, 3, 4}, {4, 3, 2, 1}), -1.0);
  // ranks (0,1,2,3) against (0,2,1,3): Σd² = 2, n = 4 → 1 − 6·2/(4·15) = 0.8
  EXPECT_NEAR(stats_spearman({10, 20, 30, 40}, {1, 3, 2, 4}), 0.8, 1e-12);
  // a constant has no ordering
  EXPECT_EQ(stats_spearman({1, 2, 3}, {7, 7, 7}), 0.0);
  EXPECT_THROW(stats_spearman({1, 2}, {1, 2, 3}), Error);
}
