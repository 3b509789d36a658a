// test_readout.cpp — the probes' readouts on synthetic data whose answer is known: ridge recovers the analytic R² of
// a linear map of the state plus noise, neither readout finds state in features independent of it, the MLP beats
// ridge on a nonlinear map and is deterministic for a seed; R²/RMSE on hand-computed cases.
#include <gtest/gtest.h>

#include <cmath>
#include <cstdio>
#include <vector>

#include "base/rng.h"
#include "eval/probe/readout.h"
#include "tests/test_util.h"

using namespace jwm;

namespace {

// Rows i % 5 == 0 form the inner validation split (rows are i.i.d. here, so any fixed fifth will do).
std::vector<uint8_t> every_fifth(int64_t n) {
  std::vector<uint8_t> m(static_cast<std::size_t>(n));
  for (int64_t i = 0; i < n; ++i) m[std::size_t(i)] = i % 5 == 0;
  return m;
}

struct Synthetic {
  std::vector<float> x;   // (n, D)
  std::vector<double> y;  // (n, K)
};

// State s ~ N(0, I_2); features x = Q·diag(c)·s + ε with Q (D, 2) orthonormal columns (a random rotation, so every
// feature mixes both) and ε ~ N(0, σ²·I_D); targets y = s. Along Q's column j the features hold c_j·s_j + noise of
// variance σ², and the other D − 2 directions are noise only, so the best linear readout of s_j has
// R² = c_j² / (c_j² + σ²) = var(signal) / (var(signal) + var(noise)).
Synthetic linear_of_state(int64_t n, int64_t D, const double* c, double sigma, uint64_t seed,
                          const std::vector<double>& Q) {
  Synthetic s{std::vector<float>(std::size_t(n * D)), std::vector<double>(std::size_t(n * 2))};
  uint64_t st = seed;
  for (int64_t i = 0; i < n; ++i) {
    const double s0 = rng_normal(st), s1 = rng_normal(st);
    s.y[std::size_t(i * 2)] = s0, s.y[std::size_t(i * 2 + 1)] = s1;
    for (int64_t d = 0; d < D; ++d)
      s.x[std::size_t(i * D + d)] =
          float(Q[std::size_t(d * 2)] * c[0] * s0 + Q[std::size_t(d * 2 + 1)] * c[1] * s1 + sigma * rng_normal(st));
  }
  return s;
}

// Two orthonormal columns (D, 2) by Gram–Schmidt of random normal vectors.
std::vector<double> random_orthonormal(int64_t D, uint64_t seed) {
  std::vector<double> q(std::size_t(D * 2));
  uint64_t st = seed;
  for (auto& v : q) v = rng_normal(st);
  for (int j = 0; j < 2; ++j) {
    if (j == 1) {
      double dot = 0;
      for (int64_t d = 0; d < D; ++d) dot += q[std::size_t(d * 2)] * q[std::size_t(d * 2 + 1)];
      for (int64_t d = 0; d < D; ++d) q[std::size_t(d * 2 + 1)] -= dot * q[std::size_t(d * 2)];
    }
    double nrm = 0;
    for (int64_t d = 0; d < D; ++d) nrm += q[std::size_t(d * 2 + j)] * q[std::size_t(d * 2 + j)];
    for (int64_t d = 0; d < D; ++d) q[std::size_t(d * 2 + j)] /= std::sqrt(nrm);
  }
  return q;
}

}  // namespace

TEST(ProbeReadout, RidgeRecoversTheAnalyticR2OfALinearMapPlusNoise) {
  const int64_t D = 16, n_train = 20000, n_test = 20000;
  const double c[2] = {1.0, 0.5}, sigma = 0.5;  // analytic R²: 1/(1 + 0.25) = 0.8 and 0.25/(0.25 + 0.25) = 0.5
  const std::vector<double> Q = random_orthonormal(D, 7);
  const Synthetic tr = linear_of_state(n_train, D, c, sigma, 11, Q), te = linear_of_state(n_test, D, c, sigma, 12, Q);
  const RidgeReadout r = probe_ridge_fit(tr.x.data(), tr.y.data(), every_fifth(n_train), n_train, D, 2);
  std::vector<double> yhat(std::size_t(n_test * 2));
  probe_ridge_predict(yhat.data(), r, te.x.data(), n_test);
  const std::vector<ProbeScore> s = probe_score(yhat.data(), te.y.data(), n_test, 2);
  for (int j = 0; j < 2; ++j) {
    const double analytic = c[j] * c[j] / (c[j] * c[j] + sigma * sigma);
    std::printf("target %d: held-out R² %.4f, analytic %.4f, lambda %g\n", j, s[std::size_t(j)].r2, analytic,
                r.lambda[std::size_t(j)]);
    EXPECT_NEAR(s[std::size_t(j)].r2, analytic, 0.01) << "target " << j << " lambda " << r.lambda[std::size_t(j)];
    // the residual is the noise along Q's column scaled back to s_j: var = 1 − R² (s_j has unit variance)
    EXPECT_NEAR(s[std::size_t(j)].rmse, std::sqrt(1 - analytic), 0.01);
    EXPECT_EQ(s[std::size_t(j)].n, n_test);
  }
}

TEST(ProbeReadout, RidgeWithMoreFeaturesThanRowsUsesTheDualAndAgrees) {
  // D > n takes the dual system (XX' + nλI)α = Y; the same data with D ≤ n rows takes the primal one. A 20-row
  // fit on 40 features must give what the primal formula gives: w = (X'X + nλI)⁻¹X'y at the chosen λ.
  const int64_t D = 40, n = 20;
  std::vector<float> x(std::size_t(n * D));
  std::vector<double> y(static_cast<std::size_t>(n));
  uint64_t st = 3;
  for (auto& v : x) v = float(rng_normal(st));
  for (int64_t i = 0; i < n; ++i) y[std::size_t(i)] = x[std::size_t(i * D)] + 0.1 * rng_normal(st);
  const RidgeReadout r = probe_ridge_fit(x.data(), y.data(), every_fifth(n), n, D, 1);
  // primal by hand on the standardized data (Gauss–Jordan in double)
  std::vector<double> xs(std::size_t(n * D)), ys(static_cast<std::size_t>(n));
  for (int64_t i = 0; i < n; ++i) {
    for (int64_t d = 0; d < D; ++d)
      xs[std::size_t(i * D + d)] = (double(float((double(x[std::size_t(i * D + d)]) - r.xs.mean[std::size_t(d)]) /
                                                 r.xs.std[std::size_t(d)])));
    ys[std::size_t(i)] = (y[std::size_t(i)] - r.ys.mean[0]) / r.ys.std[0];
  }
  std::vector<double> A(std::size_t(D * (D + 1)), 0.0);  // [X'X + nλI | X'y]
  for (int64_t a = 0; a < D; ++a) {
    for (int64_t b = 0; b < D; ++b)
      for (int64_t i = 0; i < n; ++i) A[std::size_t(a * (D + 1) + b)] += xs[std::size_t(i * D + a)] * xs[std::size_t(i * D + b)];
    A[std::size_t(a * (D + 1) + a)] += double(n) * r.lambda[0];
    for (int64_t i = 0; i < n; ++i) A[std::size_t(a * (D + 1) + D)] += xs[std::size_t(i * D + a)] * ys[std::size_t(i)];
  }
  for (int64_t p = 0; p < D; ++p) {
    const double piv = A[std::size_t(p * (D + 1) + p)];
    for (int64_t j = 0; j <= D; ++j) A[std::size_t(p * (D + 1) + j)] /= piv;
    for (int64_t a = 0; a < D; ++a) {
      if (a == p) continue;
      const double f = A[std::size_t(a * (D + 1) + p)];
      for (int64_t j = 0; j <= D; ++j) A[std::size_t(a * (D + 1) + j)] -= f * A[std::size_t(p * (D + 1) + j)];
    }
  }
  for (int64_t d = 0; d < D; ++d) EXPECT_NEAR(r.w[std::size_t(d)], A[std::size_t(d * (D + 1) + D)], 1e-8) << d;
}

TEST(ProbeReadout, FeaturesIndependentOfTheStateGiveNoHeldOutR2) {
  const int64_t D = 64, n = 3000;
  auto make = [&](uint64_t seed) {
    Synthetic s{std::vector<float>(std::size_t(n * D)), std::vector<double>(std::size_t(n * 2))};
    uint64_t st = seed;
    for (auto& v : s.x) v = float(rng_normal(st));
    for (auto& v : s.y) v = rng_normal(st);
    return s;
  };
  const Synthetic tr = make(21), te = make(22);
  const RidgeReadout r = probe_ridge_fit(tr.x.data(), tr.y.data(), every_fifth(n), n, D, 2);
  MlpOptions mo;
  mo.hidden = 64, mo.epochs = 20;
  const MlpReadout m = probe_mlp_fit(tr.x.data(), tr.y.data(), every_fifth(n), n, D, 2, mo);
  std::vector<double> yhat(std::size_t(n * 2));
  probe_ridge_predict(yhat.data(), r, te.x.data(), n);
  for (const ProbeScore& s : probe_score(yhat.data(), te.y.data(), n, 2)) {
    std::printf("ridge R² %.4f (lambda %g)\n", s.r2, r.lambda[0]);
    EXPECT_LE(s.r2, 0.05) << "ridge";
  }
  probe_mlp_predict(yhat.data(), m, te.x.data(), n);
  for (const ProbeScore& s : probe_score(yhat.data(), te.y.data(), n, 2)) {
    std::printf("mlp R² %.4f (epoch %lld)\n", s.r2, (long long)m.epoch);
    EXPECT_LE(s.r2, 0.05) << "mlp";
  }
}

TEST(ProbeReadout, MlpBeatsRidgeOnANonlinearMapAndIsDeterministic) {
  // target = sin(2·x0), x uniform in [−π, π)^4: its best linear fit explains ~15 % of the variance
  // (corr(x, sin 2x)² = 0.25 / (π²/3 · 0.5)); one hidden GELU layer represents it closely.
  const int64_t D = 4, n = 4000;
  auto make = [&](uint64_t seed) {
    Synthetic s{std::vector<float>(std::size_t(n * D)), std::vector<double>(std::size_t(n))};
    uint64_t st = seed;
    for (auto& v : s.x) v = float((2 * rng_uniform(st) - 1) * 3.14159265358979);
    for (int64_t i = 0; i < n; ++i) s.y[std::size_t(i)] = std::sin(2.0 * s.x[std::size_t(i * D)]);
    return s;
  };
  const Synthetic tr = make(31), te = make(32);
  const RidgeReadout r = probe_ridge_fit(tr.x.data(), tr.y.data(), every_fifth(n), n, D, 1);
  MlpOptions mo;
  mo.hidden = 64, mo.epochs = 80, mo.batch = 64, mo.lr = 3e-3;
  const MlpReadout m = probe_mlp_fit(tr.x.data(), tr.y.data(), every_fifth(n), n, D, 1, mo);
  std::vector<double> yr(static_cast<std::size_t>(n)), ym(static_cast<std::size_t>(n));
  probe_ridge_predict(yr.data(), r, te.x.data(), n);
  probe_mlp_predict(ym.data(), m, te.x.data(), n);
  const double r2_ridge = probe_score(yr.data(), te.y.data(), n, 1)[0].r2, r2_mlp = probe_score(ym.data(), te.y.data(), n, 1)[0].r2;
  std::printf("sin(2 x0): ridge R² %.4f, mlp R² %.4f (epoch %lld)\n", r2_ridge, r2_mlp, (long long)m.epoch);
  EXPECT_LT(r2_ridge, 0.25);
  EXPECT_GT(r2_mlp, 0.9);
  EXPECT_GT(r2_mlp, r2_ridge + 0.5);
  EXPECT_GE(m.epoch, 1);
  EXPECT_LE(m.epoch, mo.epochs);
  // the same seed gives the same readout, bit for bit; another seed another one
  const MlpReadout m2 = probe_mlp_fit(tr.x.data(), tr.y.data(), every_fifth(n), n, D, 1, mo);
  EXPECT_EQ(m2.params, m.params);
  EXPECT_EQ(m2.epoch, m.epoch);
  mo.seed = 2;
  EXPECT_NE(probe_mlp_fit(tr.x.data(), tr.y.data(), every_fifth(n), n, D, 1, mo).params, m.params);
}

TEST(ProbeReadout, ScoreIsRSquaredAndRmseOfTheRows) {
  // y = (1, 2, 3, 4), ŷ = (1, 2, 3, 6): SSE 4, SST 5 → R² 0.2, RMSE √(4/4) = 1; a second target predicted exactly
  const std::vector<double> y = {1, 10, 2, 20, 3, 30, 4, 40}, yhat = {1, 10, 2, 20, 3, 30, 6, 40};
  const std::vector<ProbeScore> s = probe_score(yhat.data(), y.data(), 4, 2);
  EXPECT_NEAR(s[0].r2, 0.2, 1e-12);
  EXPECT_NEAR(s[0].rmse, 1.0, 1e-12);
  EXPECT_NEAR(s[1].r2, 1.0, 1e-12);
  EXPECT_NEAR(s[1].rmse, 0.0, 1e-12);
  const std::vector<double> c = {5, 5}, ch = {5, 6};  // a constant target has no R²
  EXPECT_TRUE(std::isnan(probe_score(ch.data(), c.data(), 2, 1)[0].r2));
}

TEST(ProbeReadout, InnerSplitMustHaveBothSides) {
  const std::vector<float> x = {1, 2, 3, 4};
  const std::vector<double> y = {1, 2, 3, 4};
  const std::string e = test::error_of([&] { probe_ridge_fit(x.data(), y.data(), {0, 0, 0, 0}, 4, 1, 1); });
  EXPECT_NE(e.find("4 training and 0 validation rows"), std::string::npos) << e;
}
