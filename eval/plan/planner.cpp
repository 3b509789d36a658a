// planner.cpp — CEM, diagonal CMA-ES and the gradient planners (docs/planning.md "Planners").
#include "eval/plan/planner.h"

#include <algorithm>
#include <cmath>
#include <limits>
#include <numeric>

#include "base/adam.h"
#include "base/rng.h"
#include "base/check.h"

namespace jwm {

PlannerKind planner_kind_parse(const std::string& s) {
  if (s == "cem") return PlannerKind::cem;
  if (s == "cmaes") return PlannerKind::cmaes;
  if (s == "gd") return PlannerKind::gd;
  if (s == "adam") return PlannerKind::adam;
  JWM_FAIL("unknown planner '{}': expected cem, cmaes, gd or adam", s);
}

const char* planner_kind_name(PlannerKind k) {
  switch (k) {
    case PlannerKind::cem: return "cem";
    case PlannerKind::cmaes: return "cmaes";
    case PlannerKind::gd: return "gd";
    case PlannerKind::adam: return "adam";
  }
  return "?";
}

void planner_config_check(const PlannerConfig& c, const std::string& where) {
  auto finite_pos = [](double v) { return std::isfinite(v) && v > 0; };
  JWM_CHECK(c.samples >= 2 && c.samples <= (1 << 20), "{}: samples = {}: expected 2..2^20", where, c.samples);
  JWM_CHECK(c.iterations >= 1 && c.iterations <= 1000000, "{}: iterations = {}: expected 1..10^6", where, c.iterations);
  if (c.kind == PlannerKind::cem)
    JWM_CHECK(c.elites >= 2 && c.elites <= c.samples, "{}: elites = {}: expected 2..samples ({})", where, c.elites,
              c.samples);
  JWM_CHECK(finite_pos(c.var_scale), "{}: var_scale = {}: expected a finite value > 0", where, c.var_scale);
  JWM_CHECK(c.momentum_mu >= 0 && c.momentum_mu < 1, "{}: momentum_mu = {}: expected [0, 1)", where, c.momentum_mu);
  JWM_CHECK(c.momentum_sigma >= 0 && c.momentum_sigma < 1, "{}: momentum_sigma = {}: expected [0, 1)", where,
            c.momentum_sigma);
  for (double m : c.max_norms) JWM_CHECK(finite_pos(m), "{}: max_norms value {}: expected finite > 0", where, m);
  JWM_CHECK(c.gd_iterations >= 1 && c.gd_iterations <= 1000000, "{}: gd_iterations = {}: expected 1..10^6", where,
            c.gd_iterations);
  JWM_CHECK(finite_pos(c.lr), "{}: lr = {}: expected a finite value > 0", where, c.lr);
  JWM_CHECK(std::isfinite(c.action_noise) && c.action_noise >= 0, "{}: action_noise = {}: expected finite >= 0", where,
            c.action_noise);
  JWM_CHECK(c.adam_beta1 >= 0 && c.adam_beta1 < 1 && c.adam_beta2 >= 0 && c.adam_beta2 < 1,
            "{}: adam betas ({}, {}): expected [0, 1)", where, c.adam_beta1, c.adam_beta2);
  JWM_CHECK(finite_pos(c.adam_eps), "{}: adam_eps = {}: expected finite > 0", where, c.adam_eps);
}

namespace {

void clip_actions(float* a, int64_t rows, int64_t A, const std::vector<double>& max_norms) {
  if (max_norms.empty()) return;
  JWM_CHECK(int64_t(max_norms.size()) == A, "planner: max_norms has {} values, expected one per action dim ({})",
            max_norms.size(), A);
  for (int64_t r = 0; r < rows; ++r)
    for (int64_t d = 0; d < A; ++d) {
      const float m = float(max_norms[std::size_t(d)]);
      a[r * A + d] = std::clamp(a[r * A + d], -m, m);
    }
}

// Indices of costs in ascending order; NaN ranks last, ties keep the lower index (deterministic).
std::vector<int64_t> rank_costs(const std::vector<float>& cost) {
  std::vector<int64_t> idx(cost.size());
  std::iota(idx.begin(), idx.end(), 0);
  auto key = [&](int64_t i) {
    const float v = cost[std::size_t(i)];
    return std::isnan(v) ? std::numeric_limits<float>::infinity() : v;
  };
  std::stable_sort(idx.begin(), idx.end(), [&](int64_t x, int64_t y) { return key(x) < key(y); });
  return idx;
}

double finite_min(const std::vector<float>& cost) {
  double m = std::numeric_limits<double>::infinity();
  for (float v : cost)
    if (!std::isnan(v)) m = std::min(m, double(v));
  return m;
}

}  // namespace

PlanResult plan_cem(const PlannerConfig& c, int64_t L, int64_t A, const PlanBatchCost& cost, uint64_t seed) {
  planner_config_check(c, "cem");
  const int64_t n = L * A, S = c.samples, k = c.elites;
  std::vector<double> mu(static_cast<std::size_t>(n), 0.0), sigma(static_cast<std::size_t>(n), c.var_scale);
  std::vector<float> act(static_cast<std::size_t>(S * n));  // (S, L, A)
  std::vector<float> costs(static_cast<std::size_t>(S));
  uint64_t rng = rng_key(seed, 0x43454d);  // "CEM"
  PlanResult r;
  for (int64_t it = 0; it < c.iterations; ++it) {
    for (int64_t s = 0; s < S; ++s)
      for (int64_t i = 0; i < n; ++i) {
        const double e = rng_normal(rng);  // drawn for s = 0 too, so the stream does not depend on mean inclusion
        act[std::size_t(s * n + i)] = float(s == 0 ? mu[std::size_t(i)] : mu[std::size_t(i)] + sigma[std::size_t(i)] * e);
      }
    clip_actions(act.data(), S * L, A, c.max_norms);
    cost(act.data(), S, costs.data());
    r.evaluations += S;
    r.cost_per_iter.push_back(finite_min(costs));
    const std::vector<int64_t> order = rank_costs(costs);
    for (int64_t i = 0; i < n; ++i) {
      double m = 0;
      for (int64_t e = 0; e < k; ++e) m += double(act[std::size_t(order[std::size_t(e)] * n + i)]);
      m /= double(k);
      double v = 0;
      for (int64_t e = 0; e < k; ++e) {
        const double d = double(act[std::size_t(order[std::size_t(e)] * n + i)]) - m;
        v += d * d;
      }
      const double sd = std::sqrt(v / double(k - 1));  // torch.std: unbiased
      mu[std::size_t(i)] = (1 - c.momentum_mu) * m + c.momentum_mu * mu[std::size_t(i)];
      sigma[std::size_t(i)] = (1 - c.momentum_sigma) * sd + c.momentum_sigma * sigma[std::size_t(i)];
    }
  }
  r.actions.assign(mu.begin(), mu.end());
  return r;
}

// Separable CMA-ES (Ros & Hansen 2008, "A simple modification in CMA-ES achieving linear time and space
// complexity"): the covariance is diagonal and its learning rates are scaled by (n+2)/3. Default strategy
// parameters of Hansen's tutorial with λ = samples, μ = λ/2, c_m = 1. This is the member NGOpt resolves to
// for this budget (jepa-wms-code.md §4.5, docs/planning.md); we return the distribution mean, as pycma's xfavorite.
PlanResult plan_cmaes(const PlannerConfig& c, int64_t L, int64_t A, const PlanBatchCost& cost, uint64_t seed) {
  planner_config_check(c, "cmaes");
  const int64_t n = L * A, lam = c.samples, mu_n = lam / 2;
  const double dn = double(n);
  std::vector<double> w(static_cast<std::size_t>(mu_n));
  double wsum = 0;
  for (int64_t i = 0; i < mu_n; ++i) wsum += (w[std::size_t(i)] = std::log(double(mu_n) + 0.5) - std::log(double(i + 1)));
  double w2 = 0;
  for (auto& x : w) w2 += (x /= wsum) * x;
  const double mueff = 1.0 / w2;
  const double cs = (mueff + 2) / (dn + mueff + 5);
  const double ds = 1 + 2 * std::max(0.0, std::sqrt((mueff - 1) / (dn + 1)) - 1) + cs;
  const double cc = (4 + mueff / dn) / (dn + 4 + 2 * mueff / dn);
  const double c1_full = 2 / ((dn + 1.3) * (dn + 1.3) + mueff);
  const double cmu_full = std::min(1 - c1_full, 2 * (mueff - 2 + 1 / mueff) / ((dn + 2) * (dn + 2) + mueff));
  const double c1 = std::min(1.0, c1_full * (dn + 2) / 3);
  const double cmu = std::min(1 - c1, cmu_full * (dn + 2) / 3);
  const double chin = std::sqrt(dn) * (1 - 1 / (4 * dn) + 1 / (21 * dn * dn));

  std::vector<double> m(static_cast<std::size_t>(n), 0.0), C(static_cast<std::size_t>(n), 1.0), ps(static_cast<std::size_t>(n), 0.0), pc(static_cast<std::size_t>(n), 0.0);
  double sigma = c.var_scale;
  std::vector<double> z(static_cast<std::size_t>(lam * n));
  std::vector<float> x(static_cast<std::size_t>(lam * n)), costs(static_cast<std::size_t>(lam));
  uint64_t rng = rng_key(seed, 0x434d41);  // "CMA"
  PlanResult r;
  for (int64_t g = 0; g < c.iterations; ++g) {
    for (int64_t s = 0; s < lam; ++s)
      for (int64_t i = 0; i < n; ++i) {
        const double zi = rng_normal(rng);
        z[std::size_t(s * n + i)] = zi;
        x[std::size_t(s * n + i)] = float(m[std::size_t(i)] + sigma * std::sqrt(C[std::size_t(i)]) * zi);
      }
    clip_actions(x.data(), lam * L, A, c.max_norms);  // bounds: evaluate the clipped point, adapt on the sample
    cost(x.data(), lam, costs.data());
    r.evaluations += lam;
    r.cost_per_iter.push_back(finite_min(costs));
    const std::vector<int64_t> order = rank_costs(costs);
    std::vector<double> zw(static_cast<std::size_t>(n), 0.0);
    for (int64_t e = 0; e < mu_n; ++e)
      for (int64_t i = 0; i < n; ++i) zw[std::size_t(i)] += w[std::size_t(e)] * z[std::size_t(order[std::size_t(e)] * n + i)];
    double psn = 0;
    for (int64_t i = 0; i < n; ++i) {
      const double sd = std::sqrt(C[std::size_t(i)]);
      m[std::size_t(i)] += sigma * sd * zw[std::size_t(i)];
      ps[std::size_t(i)] = (1 - cs) * ps[std::size_t(i)] + std::sqrt(cs * (2 - cs) * mueff) * zw[std::size_t(i)];
      psn += ps[std::size_t(i)] * ps[std::size_t(i)];
    }
    psn = std::sqrt(psn);
    const double hs_lhs = psn / std::sqrt(1 - std::pow(1 - cs, 2.0 * double(g + 1)));
    const double hs = hs_lhs < (1.4 + 2 / (dn + 1)) * chin ? 1.0 : 0.0;
    for (int64_t i = 0; i < n; ++i) {
      const double sd = std::sqrt(C[std::size_t(i)]);
      pc[std::size_t(i)] = (1 - cc) * pc[std::size_t(i)] + hs * std::sqrt(cc * (2 - cc) * mueff) * sd * zw[std::size_t(i)];
      double rank_mu = 0;
      for (int64_t e = 0; e < mu_n; ++e) {
        const double y = sd * z[std::size_t(order[std::size_t(e)] * n + i)];
        rank_mu += w[std::size_t(e)] * y * y;
      }
      C[std::size_t(i)] = (1 - c1 - cmu + (1 - hs) * c1 * cc * (2 - cc)) * C[std::size_t(i)] +
                          c1 * pc[std::size_t(i)] * pc[std::size_t(i)] + cmu * rank_mu;
    }
    sigma *= std::exp((cs / ds) * (psn / chin - 1));
  }
  r.actions.assign(m.begin(), m.end());
  clip_actions(r.actions.data(), L, A, c.max_norms);
  return r;
}

PlanResult plan_gradient(const PlannerConfig& c, int64_t L, int64_t A, const PlanGradCost& cost, uint64_t seed) {
  planner_config_check(c, planner_kind_name(c.kind));
  JWM_CHECK(c.kind == PlannerKind::gd || c.kind == PlannerKind::adam, "plan_gradient: planner {} is not gradient-based",
            planner_kind_name(c.kind));
  const int64_t n = L * A;
  uint64_t rng = rng_key(seed, 0x4744);  // "GD"
  std::vector<float> a(static_cast<std::size_t>(n), 0.0f), g(static_cast<std::size_t>(n));
  if (!c.init_zeros)
    for (auto& v : a) v = float(rng_normal(rng) * c.var_scale);
  const bool real_adam = c.kind == PlannerKind::adam && !c.adam_reference_quirk;
  // torch.optim.Adam (weight decay 0) over the actions: the trainer's AdamW update without decay
  std::vector<float> m1(static_cast<std::size_t>(n), 0.0f), m2(static_cast<std::size_t>(n), 0.0f);
  int64_t adam_t = 0;
  PlanResult r;
  for (int64_t it = 0; it < c.gd_iterations; ++it) {
    std::fill(g.begin(), g.end(), 0.0f);
    r.cost_per_iter.push_back(cost(a.data(), g.data()));
    r.evaluations += 1;
    if (real_adam) {
      adam_update(a.data(), g.data(), m1.data(), m2.data(), n, ++adam_t, c.lr, c.adam_beta1, c.adam_beta2,
                  c.adam_eps, 1.0f);
    } else {
      for (int64_t i = 0; i < n; ++i) a[std::size_t(i)] -= float(c.lr) * g[std::size_t(i)];
    }
    if (c.action_noise > 0)
      for (auto& v : a) v += float(rng_normal(rng) * c.action_noise);
    clip_actions(a.data(), L, A, c.max_norms);
  }
  r.actions = std::move(a);
  return r;
}

PlanResult plan_run(const PlannerConfig& c, int64_t L, int64_t A, const PlanBatchCost& batch, const PlanGradCost& grad,
                    uint64_t seed) {
  switch (c.kind) {
    case PlannerKind::cem: return plan_cem(c, L, A, batch, seed);
    case PlannerKind::cmaes: return plan_cmaes(c, L, A, batch, seed);
    case PlannerKind::gd:
    case PlannerKind::adam:
      JWM_CHECK(bool(grad), "planner {}: this world model offers no gradients (use cem or cmaes)", planner_kind_name(c.kind));
      return plan_gradient(c, L, A, grad, seed);
  }
  JWM_FAIL("planner: unknown kind");
}

}  // namespace jwm
