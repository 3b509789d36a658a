// rank_stats.h — rank statistics: average ranks with ties and Spearman's rank correlation. Used where a cost is
// judged by its ordering rather than its scale (`jwm bench encoder-monotonicity`, the Wall energy landscape).
// defines: stats_ranks, stats_spearman
#pragma once
#include <vector>

namespace jwm {

// Rank of each value (0-based, ascending); tied values share the average of their ranks. A NaN is an error.
std::vector<double> stats_ranks(const std::vector<double>& v);

// Spearman's ρ: the Pearson correlation of the two rank vectors (ties averaged). a and b have equal lengths;
// 0 when either is constant (no ordering to correlate).
double stats_spearman(const std::vector<double>& a, const std::vector<double>& b);

}  // namespace jwm
