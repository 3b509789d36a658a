// objective.cpp — L2/L1 + α·proprio planning costs and their gradients.
#include "eval/plan/objective.h"

#include <cctype>
#include <cmath>

#include "base/check.h"

namespace jwm {

ObjectiveKind objective_kind_parse(const std::string& s) {
  std::string u;
  for (char ch : s) u += char(std::toupper(static_cast<unsigned char>(ch)));
  if (u == "L2") return ObjectiveKind::l2;
  if (u == "L1") return ObjectiveKind::l1;
  JWM_FAIL("unknown objective '{}': expected L2 or L1", s);
}

const char* objective_kind_name(ObjectiveKind k) { return k == ObjectiveKind::l2 ? "L2" : "L1"; }

namespace {
// mean_i d(x_i − g_i), and += scale·∂/∂x into dx.
double dist_mean(ObjectiveKind k, const float* x, const float* g, int64_t n, float* dx, double scale) {
  double s = 0;
  for (int64_t i = 0; i < n; ++i) {
    const double e = double(x[i]) - double(g[i]);
    s += k == ObjectiveKind::l2 ? e * e : std::fabs(e);
    if (dx) dx[i] += float(scale * (k == ObjectiveKind::l2 ? 2 * e : (e > 0 ? 1.0 : e < 0 ? -1.0 : 0.0)) / double(n));
  }
  return s / double(n);
}
}  // namespace

double objective_cost(const ObjectiveConfig& c, const float* vis, const float* prop, const float* goal_vis,
                      const float* goal_prop, int64_t Lo, int64_t V, int64_t Pq, float* dvis, float* dprop) {
  JWM_CHECK(Lo >= 1 && V >= 1, "objective: Lo={} V={}: expected >= 1", Lo, V);
  const bool use_prop = Pq > 0 && c.alpha != 0;
  double total = 0;
  for (int64_t t = c.sum_all ? 0 : Lo - 1; t < Lo; ++t) {
    total += dist_mean(c.kind, vis + t * V, goal_vis, V, dvis ? dvis + t * V : nullptr, 1.0);
    if (use_prop)
      total += c.alpha * dist_mean(c.kind, prop + t * Pq, goal_prop, Pq, dprop ? dprop + t * Pq : nullptr, c.alpha);
  }
  return total;
}

}  // namespace jwm
