// readout.cpp — ridge (Eigen LDLT) and MLP (model/layers.h + base/adam.h) readouts, and their scores.
#include "eval/probe/readout.h"

#include <Eigen/Dense>

#include <algorithm>
#include <cmath>
#include <cstring>
#include <limits>

#include "base/adam.h"
#include "base/check.h"
#include "base/rng.h"
#include "model/layers.h"
#include "model/matmul.h"

namespace jwm {

template <class T>
ProbeScaler probe_scaler_fit(const T* x, int64_t n, int64_t D) {
  JWM_CHECK(n >= 1 && D >= 1, "probe: cannot standardize {} rows of {} columns", n, D);
  ProbeScaler s;
  s.mean.assign(std::size_t(D), 0.0);
  s.std.assign(std::size_t(D), 0.0);
  for (int64_t i = 0; i < n; ++i)
    for (int64_t d = 0; d < D; ++d) s.mean[std::size_t(d)] += double(x[i * D + d]);
  for (double& m : s.mean) m /= double(n);
  for (int64_t i = 0; i < n; ++i)  // two passes: the spread of a feature can be 1e-4 of its mean
    for (int64_t d = 0; d < D; ++d) {
      const double e = double(x[i * D + d]) - s.mean[std::size_t(d)];
      s.std[std::size_t(d)] += e * e;
    }
  // std_eff = sqrt(var + floor²), floor = 10 % of the rms std over the columns (the rule of the features' own
  // standardization, data/norm_stats.h, with a higher floor). A column that barely moves on the fit rows (a cell the
  // agent seldom visits) would otherwise be scaled up by 1/std and turn a small change on a held-out episode into a
  // huge input: on 24 Wall episodes at grid 8 (7 held out, 8 splits) the worst y R² of ridge was 0.57 with a 1 %
  // floor, 0.81 with 10 %, 0.85 with 100 %; medians 0.92-0.94 for all three.
  double ms = 0;
  for (double& v : s.std) v /= double(n), ms += v;
  const double floor2 = 1e-2 * ms / double(D);
  for (double& v : s.std) v = floor2 > 0 ? std::sqrt(v + floor2) : 1.0;
  return s;
}
template ProbeScaler probe_scaler_fit<float>(const float*, int64_t, int64_t);
template ProbeScaler probe_scaler_fit<double>(const double*, int64_t, int64_t);

namespace {

using MatD = Eigen::MatrixXd;

// (n, D) → standardized copy, float (the features' own precision; the solver accumulates in double).
std::vector<float> standardize(const float* x, const ProbeScaler& s, int64_t n, int64_t D) {
  std::vector<float> out(std::size_t(n * D));
  for (int64_t i = 0; i < n; ++i)
    for (int64_t d = 0; d < D; ++d)
      out[std::size_t(i * D + d)] = float((double(x[i * D + d]) - s.mean[std::size_t(d)]) / s.std[std::size_t(d)]);
  return out;
}

std::vector<double> standardize(const double* y, const ProbeScaler& s, int64_t n, int64_t K) {
  std::vector<double> out(std::size_t(n * K));
  for (int64_t i = 0; i < n; ++i)
    for (int64_t k = 0; k < K; ++k) out[std::size_t(i * K + k)] = (y[i * K + k] - s.mean[std::size_t(k)]) / s.std[std::size_t(k)];
  return out;
}

// Rows rows[r0, r0+nr) and columns [c0, c0+nc) of the row-major (·, D) matrix xs, as a double block.
MatD gather(const float* xs, int64_t D, const std::vector<int64_t>& rows, int64_t r0, int64_t nr, int64_t c0, int64_t nc) {
  MatD b(nr, nc);
  for (int64_t i = 0; i < nr; ++i) {
    const float* p = xs + rows[std::size_t(r0 + i)] * D + c0;
    for (int64_t j = 0; j < nc; ++j) b(i, j) = double(p[j]);
  }
  return b;
}

constexpr int64_t kBlock = 512;  // rows (or columns) per Gram update: bounds the double copy, not the result

// The ridge system of one set of rows: primal (D ≤ m) keeps X'X (D, D) and X'Y (D, K); dual (D > m) keeps XX' (m, m)
// and Y (m, K), and forms W = X'α after the solve.
struct RidgeSystem {
  const float* xs = nullptr;  // standardized (·, D)
  int64_t D = 0, K = 0;
  std::vector<int64_t> rows;
  bool dual = false;
  MatD G, R;

  RidgeSystem(const float* x, const double* ys, int64_t D_, int64_t K_, std::vector<int64_t> rows_)
      : xs(x), D(D_), K(K_), rows(std::move(rows_)) {
    const int64_t m = int64_t(rows.size());
    dual = D > m;
    if (!dual) {
      G = MatD::Zero(D, D), R = MatD::Zero(D, K);
      for (int64_t r0 = 0; r0 < m; r0 += kBlock) {
        const int64_t nr = std::min(kBlock, m - r0);
        const MatD b = gather(xs, D, rows, r0, nr, 0, D);
        G.selfadjointView<Eigen::Lower>().rankUpdate(b.transpose());
        MatD yb(nr, K);
        for (int64_t i = 0; i < nr; ++i)
          for (int64_t k = 0; k < K; ++k) yb(i, k) = ys[rows[std::size_t(r0 + i)] * K + k];
        R.noalias() += b.transpose() * yb;
      }
      G.triangularView<Eigen::StrictlyUpper>() = G.transpose();
    } else {
      G = MatD::Zero(m, m), R = MatD(m, K);
      for (int64_t c0 = 0; c0 < D; c0 += kBlock) {
        const MatD b = gather(xs, D, rows, 0, m, c0, std::min(kBlock, D - c0));
        G.selfadjointView<Eigen::Lower>().rankUpdate(b);
      }
      G.triangularView<Eigen::StrictlyUpper>() = G.transpose();
      for (int64_t i = 0; i < m; ++i)
        for (int64_t k = 0; k < K; ++k) R(i, k) = ys[rows[std::size_t(i)] * K + k];
    }
  }

  // W (D, K) for one λ.
  MatD solve(double lambda) const {
    const int64_t m = int64_t(rows.size());
    MatD A = G;
    A.diagonal().array() += double(m) * lambda;
    const Eigen::LDLT<MatD> ldlt(A);
    JWM_CHECK(ldlt.info() == Eigen::Success, "probe: ridge normal equations (lambda {}) could not be factored", lambda);
    const MatD s = ldlt.solve(R);
    if (!dual) return s;
    MatD W(D, K);
    for (int64_t c0 = 0; c0 < D; c0 += kBlock) {
      const int64_t nc = std::min(kBlock, D - c0);
      W.middleRows(c0, nc).noalias() = gather(xs, D, rows, 0, m, c0, nc).transpose() * s;
    }
    return W;
  }
};

// Σ over rows of (X·W − Y)² per target, standardized units.
std::vector<double> ridge_sse(const float* xs, const double* ys, int64_t D, int64_t K, const std::vector<int64_t>& rows,
                              const MatD& W) {
  std::vector<double> sse(std::size_t(K), 0.0);
  const int64_t m = int64_t(rows.size());
  for (int64_t r0 = 0; r0 < m; r0 += kBlock) {
    const int64_t nr = std::min(kBlock, m - r0);
    const MatD p = gather(xs, D, rows, r0, nr, 0, D) * W;
    for (int64_t i = 0; i < nr; ++i)
      for (int64_t k = 0; k < K; ++k) {
        const double e = p(i, k) - ys[rows[std::size_t(r0 + i)] * K + k];
        sse[std::size_t(k)] += e * e;
      }
  }
  return sse;
}

void split_rows(const std::vector<uint8_t>& inner_val, int64_t n, std::vector<int64_t>& fit, std::vector<int64_t>& val) {
  JWM_CHECK(int64_t(inner_val.size()) == n, "probe: inner split marks {} rows, expected {}", inner_val.size(), n);
  for (int64_t i = 0; i < n; ++i) (inner_val[std::size_t(i)] ? val : fit).push_back(i);
  JWM_CHECK(!fit.empty() && !val.empty(),
            "probe: the inner split has {} training and {} validation rows: expected both non-empty (more training "
            "episodes)", fit.size(), val.size());
}

}  // namespace

RidgeReadout probe_ridge_fit(const float* x, const double* y, const std::vector<uint8_t>& inner_val, int64_t n,
                             int64_t D, int64_t K) {
  JWM_CHECK(K >= 1, "probe: no targets");
  std::vector<int64_t> fit, val;
  split_rows(inner_val, n, fit, val);
  RidgeReadout r;
  r.D = D, r.K = K;
  r.xs = probe_scaler_fit(x, n, D), r.ys = probe_scaler_fit(y, n, K);
  const std::vector<float> xs = standardize(x, r.xs, n, D);
  const std::vector<double> ys = standardize(y, r.ys, n, K);
  r.lambda.assign(std::size_t(K), 0.0);
  r.inner_mse.assign(std::size_t(K), std::numeric_limits<double>::infinity());
  {
    const RidgeSystem inner(xs.data(), ys.data(), D, K, fit);
    for (double lam : kProbeLambdas) {
      const std::vector<double> sse = ridge_sse(xs.data(), ys.data(), D, K, val, inner.solve(lam));
      for (int64_t k = 0; k < K; ++k) {
        const double mse = sse[std::size_t(k)] / double(val.size());
        if (mse < r.inner_mse[std::size_t(k)]) r.inner_mse[std::size_t(k)] = mse, r.lambda[std::size_t(k)] = lam;
      }
    }
  }
  std::vector<int64_t> all(static_cast<std::size_t>(n));
  for (int64_t i = 0; i < n; ++i) all[std::size_t(i)] = i;
  const RidgeSystem full(xs.data(), ys.data(), D, K, std::move(all));
  r.w.assign(std::size_t(D * K), 0.0);
  for (double lam : kProbeLambdas) {  // one solve per λ some target chose
    if (std::find(r.lambda.begin(), r.lambda.end(), lam) == r.lambda.end()) continue;
    const MatD W = full.solve(lam);
    for (int64_t k = 0; k < K; ++k)
      if (r.lambda[std::size_t(k)] == lam)
        for (int64_t d = 0; d < D; ++d) r.w[std::size_t(d * K + k)] = W(d, k);
  }
  return r;
}

void probe_ridge_predict(double* y, const RidgeReadout& r, const float* x, int64_t n) {
  const int64_t D = r.D, K = r.K;
  std::vector<double> z(static_cast<std::size_t>(D));
  for (int64_t i = 0; i < n; ++i) {
    for (int64_t d = 0; d < D; ++d) z[std::size_t(d)] = (double(x[i * D + d]) - r.xs.mean[std::size_t(d)]) / r.xs.std[std::size_t(d)];
    for (int64_t k = 0; k < K; ++k) {
      double s = 0;
      for (int64_t d = 0; d < D; ++d) s += z[std::size_t(d)] * r.w[std::size_t(d * K + k)];
      y[i * K + k] = s * r.ys.std[std::size_t(k)] + r.ys.mean[std::size_t(k)];
    }
  }
}

// ---- MLP ----------------------------------------------------------------------------------------------------------

namespace {

struct MlpView {  // the arena of MlpReadout::params (or its gradients / moments), pointed into
  float *w1, *b1, *w2, *b2;
};
MlpView mlp_point(float* a, int64_t D, int64_t H, int64_t K) {
  return {a, a + H * D, a + H * D + H, a + H * D + H + K * H};
}
int64_t mlp_size(int64_t D, int64_t H, int64_t K) { return H * D + H + K * H + K; }

// Activations of one batch of up to B rows.
struct MlpActs {
  std::vector<float> x, pre, h, out;  // (B, D), (B, H), (B, H), (B, K)
  MlpActs(int64_t B, int64_t D, int64_t H, int64_t K)
      : x(std::size_t(B * D)), pre(std::size_t(B * H)), h(std::size_t(B * H)), out(std::size_t(B * K)) {}
};

void mlp_forward(MatmulCtx& mm, MlpActs& a, const MlpView& p, int64_t M, int64_t D, int64_t H, int64_t K) {
  linear_forward(mm, a.pre.data(), a.x.data(), p.w1, p.b1, M, D, H);
  gelu_forward(a.h.data(), a.pre.data(), M * H);
  linear_forward(mm, a.out.data(), a.h.data(), p.w2, p.b2, M, H, K);
}

// a.x ← standardized rows rows[r0, r0+M) of the standardized matrix xs (·, D).
void mlp_load_rows(MlpActs& a, const float* xs, int64_t D, const int64_t* rows, int64_t M) {
  for (int64_t i = 0; i < M; ++i) std::memcpy(a.x.data() + i * D, xs + rows[i] * D, sizeof(float) * std::size_t(D));
}

// Mean over rows and targets of (out − y)², standardized units.
double mlp_mse(MatmulCtx& mm, MlpActs& a, const MlpView& p, const float* xs, const double* ys,
               const std::vector<int64_t>& rows, int64_t B, int64_t D, int64_t H, int64_t K) {
  double sse = 0;
  const int64_t m = int64_t(rows.size());
  for (int64_t r0 = 0; r0 < m; r0 += B) {
    const int64_t M = std::min(B, m - r0);
    mlp_load_rows(a, xs, D, rows.data() + r0, M);
    mlp_forward(mm, a, p, M, D, H, K);
    for (int64_t i = 0; i < M; ++i)
      for (int64_t k = 0; k < K; ++k) {
        const double e = double(a.out[std::size_t(i * K + k)]) - ys[rows[std::size_t(r0 + i)] * K + k];
        sse += e * e;
      }
  }
  return sse / double(m * K);
}

}  // namespace

MlpReadout probe_mlp_fit(const float* x, const double* y, const std::vector<uint8_t>& inner_val, int64_t n, int64_t D,
                         int64_t K, const MlpOptions& o) {
  JWM_CHECK(K >= 1, "probe: no targets");
  JWM_CHECK(o.hidden >= 1 && o.epochs >= 1 && o.batch >= 1 && std::isfinite(o.lr) && o.lr > 0 &&
                std::isfinite(o.weight_decay) && o.weight_decay >= 0,
            "probe: MLP options hidden {}, epochs {}, batch {}, lr {}, weight decay {}: expected positive sizes, a "
            "finite lr > 0 and a finite weight decay >= 0", o.hidden, o.epochs, o.batch, o.lr, o.weight_decay);
  std::vector<int64_t> fit, val;
  split_rows(inner_val, n, fit, val);
  const int64_t H = o.hidden, B = o.batch, P = mlp_size(D, H, K);
  MlpReadout m;
  m.D = D, m.K = K, m.H = H;
  m.xs = probe_scaler_fit(x, n, D), m.ys = probe_scaler_fit(y, n, K);
  const std::vector<float> xs = standardize(x, m.xs, n, D);
  const std::vector<double> ys = standardize(y, m.ys, n, K);

  // torch.nn.Linear's default init: weights and biases U(−1/√fan_in, 1/√fan_in)
  const std::size_t Pn = static_cast<std::size_t>(P);
  std::vector<float> p(Pn), g(Pn), mom1(Pn, 0.f), mom2(Pn, 0.f);
  const MlpView pv = mlp_point(p.data(), D, H, K), gv = mlp_point(g.data(), D, H, K);
  uint64_t st = rng_key(o.seed, 0x4d4c50);  // "MLP"
  auto fill = [&](float* w, int64_t count, int64_t fan_in) {
    const double b = 1.0 / std::sqrt(double(fan_in));
    for (int64_t i = 0; i < count; ++i) w[i] = float((2 * rng_uniform(st) - 1) * b);
  };
  fill(pv.w1, H * D, D), fill(pv.b1, H, D), fill(pv.w2, K * H, H), fill(pv.b2, K, H);

  MatmulCtx mm;
  MlpActs acts(B, D, H, K);
  std::vector<float> dout(static_cast<std::size_t>(B * K)), dh(static_cast<std::size_t>(B * H)),
      dpre(static_cast<std::size_t>(B * H));
    std::vector<int64_t> perm, order(fit.size());
  m.inner_mse = std::numeric_limits<double>::infinity();
  int64_t t = 0;
  for (int64_t epoch = 1; epoch <= o.epochs; ++epoch) {
    rng_permutation(perm, int64_t(fit.size()), rng_key(o.seed, uint64_t(epoch), 0x4f52444552));  // "ORDER"
    for (std::size_t i = 0; i < fit.size(); ++i) order[i] = fit[std::size_t(perm[i])];
    for (int64_t r0 = 0; r0 < int64_t(order.size()); r0 += B) {
      const int64_t M = std::min<int64_t>(B, int64_t(order.size()) - r0);
      mlp_load_rows(acts, xs.data(), D, order.data() + r0, M);
      mlp_forward(mm, acts, pv, M, D, H, K);
      for (int64_t i = 0; i < M; ++i)  // d/dout of the mean over (M, K) of (out − y)²
        for (int64_t k = 0; k < K; ++k)
          dout[std::size_t(i * K + k)] =
              float(2.0 * (double(acts.out[std::size_t(i * K + k)]) - ys[order[std::size_t(r0 + i)] * K + k]) / double(M * K));
      std::fill(g.begin(), g.end(), 0.f);
      std::fill(dh.begin(), dh.begin() + M * H, 0.f);
      std::fill(dpre.begin(), dpre.begin() + M * H, 0.f);
      linear_backward(mm, dh.data(), gv.w2, gv.b2, dout.data(), acts.h.data(), pv.w2, M, H, K);
      gelu_backward(dpre.data(), dh.data(), acts.pre.data(), M * H);
      linear_backward(mm, static_cast<float*>(nullptr), gv.w1, gv.b1, dpre.data(), acts.x.data(), pv.w1, M, D, H);
      ++t;
      const float decay = float(1.0 - o.lr * o.weight_decay);
      const int64_t off_b1 = H * D, off_w2 = off_b1 + H, off_b2 = off_w2 + K * H;
      adam_update(p.data(), g.data(), mom1.data(), mom2.data(), off_b1, t, o.lr, 0.9, 0.999, 1e-8, decay);  // w1
      adam_update(p.data() + off_b1, g.data() + off_b1, mom1.data() + off_b1, mom2.data() + off_b1, H, t, o.lr, 0.9,
                  0.999, 1e-8, 1.0f);  // b1
      adam_update(p.data() + off_w2, g.data() + off_w2, mom1.data() + off_w2, mom2.data() + off_w2, K * H, t, o.lr, 0.9,
                  0.999, 1e-8, decay);  // w2
      adam_update(p.data() + off_b2, g.data() + off_b2, mom1.data() + off_b2, mom2.data() + off_b2, K, t, o.lr, 0.9,
                  0.999, 1e-8, 1.0f);  // b2
    }
    const double mse = mlp_mse(mm, acts, pv, xs.data(), ys.data(), val, B, D, H, K);
    JWM_CHECK(std::isfinite(mse), "probe: the MLP readout diverged at epoch {} (inner-validation MSE {}): expected a "
              "smaller --mlp-lr than {}", epoch, mse, o.lr);
    if (mse < m.inner_mse) m.inner_mse = mse, m.epoch = epoch, m.params = p;
  }
  return m;
}

void probe_mlp_predict(double* y, const MlpReadout& m, const float* x, int64_t n) {
  const int64_t D = m.D, H = m.H, K = m.K, B = 256;
  std::vector<float> params = m.params;
  const MlpView pv = mlp_point(params.data(), D, H, K);
  MatmulCtx mm;
  MlpActs a(B, D, H, K);
  for (int64_t r0 = 0; r0 < n; r0 += B) {
    const int64_t M = std::min(B, n - r0);
    for (int64_t i = 0; i < M; ++i)
      for (int64_t d = 0; d < D; ++d)
        a.x[std::size_t(i * D + d)] =
            float((double(x[(r0 + i) * D + d]) - m.xs.mean[std::size_t(d)]) / m.xs.std[std::size_t(d)]);
    mlp_forward(mm, a, pv, M, D, H, K);
    for (int64_t i = 0; i < M; ++i)
      for (int64_t k = 0; k < K; ++k)
        y[(r0 + i) * K + k] = double(a.out[std::size_t(i * K + k)]) * m.ys.std[std::size_t(k)] + m.ys.mean[std::size_t(k)];
  }
}

std::vector<ProbeScore> probe_score(const double* yhat, const double* y, int64_t n, int64_t K) {
  JWM_CHECK(n >= 1, "probe: no rows to score");
  std::vector<ProbeScore> s(static_cast<std::size_t>(K));
  for (int64_t k = 0; k < K; ++k) {
    double mean = 0;
    for (int64_t i = 0; i < n; ++i) mean += y[i * K + k];
    mean /= double(n);
    double sse = 0, sst = 0;
    for (int64_t i = 0; i < n; ++i) {
      const double e = yhat[i * K + k] - y[i * K + k], d = y[i * K + k] - mean;
      sse += e * e, sst += d * d;
    }
    s[std::size_t(k)] = {sst > 0 ? 1.0 - sse / sst : std::numeric_limits<double>::quiet_NaN(),
                         std::sqrt(sse / double(n)), n};
  }
  return s;
}

}  // namespace jwm
