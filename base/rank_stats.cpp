// rank_stats.cpp — average ranks and Spearman's ρ.
#include "base/rank_stats.h"

#include <algorithm>
#include <cmath>
#include <numeric>

#include "base/check.h"

namespace jwm {

std::vector<double> stats_ranks(const std::vector<double>& v) {
  // a NaN would break the sort's ordering and rank arbitrarily
  for (size_t i = 0; i < v.size(); ++i)
    JWM_CHECK(!std::isnan(v[i]), "stats_ranks: value {} is NaN: expected numbers", i);
  std::vector<size_t> idx(v.size());
  std::iota(idx.begin(), idx.end(), 0);
  std::sort(idx.begin(), idx.end(), [&](size_t a, size_t b) { return v[a] < v[b]; });
  std::vector<double> r(v.size());
  for (size_t i = 0; i < idx.size();) {
    size_t j = i;
    while (j + 1 < idx.size() && v[idx[j + 1]] == v[idx[i]]) ++j;
    for (size_t k = i; k <= j; ++k) r[idx[k]] = 0.5 * double(i + j);  // ties share the average rank
    i = j + 1;
  }
  return r;
}

double stats_spearman(const std::vector<double>& a, const std::vector<double>& b) {
  JWM_CHECK(a.size() == b.size(), "stats_spearman: {} values against {}: expected equal lengths", a.size(), b.size());
  if (a.empty()) return 0.0;
  const std::vector<double> ra = stats_ranks(a), rb = stats_ranks(b);
  const double n = static_cast<double>(a.size());
  const double ma = std::accumulate(ra.begin(), ra.end(), 0.0) / n, mb = std::accumulate(rb.begin(), rb.end(), 0.0) / n;
  double sab = 0, saa = 0, sbb = 0;
  for (size_t i = 0; i < ra.size(); ++i) {
    sab += (ra[i] - ma) * (rb[i] - mb);
    saa += (ra[i] - ma) * (ra[i] - ma);
    sbb += (rb[i] - mb) * (rb[i] - mb);
  }
  return saa > 0 && sbb > 0 ? sab / std::sqrt(saa * sbb) : 0.0;
}

}  // namespace jwm
