// readout.h — the state probes' readouts: from one frame's features (all tokens flattened, D = N·E) to K state
// targets. Ridge regression solved with Eigen, and a one-hidden-layer GELU MLP built from the project's layers
// (model/layers.h) and its Adam update (base/adam.h); both standardize inputs and targets with the statistics of
// the rows they are fit on, and choose their one free setting on an inner validation split (rows the caller marks).
// defines: ProbeScaler, probe_scaler_fit, kProbeLambdas, RidgeReadout, probe_ridge_fit, probe_ridge_predict,
//          MlpOptions, MlpReadout, probe_mlp_fit, probe_mlp_predict, ProbeScore, probe_score
#pragma once
#include <cstdint>
#include <vector>

namespace jwm {

// Per-column mean and floored population std of a (n, D) matrix: std = sqrt(var + floor²), floor = 0.1 · the rms of
// the columns' std (as data/norm_stats.h standardizes features), so a column that is constant on the fit rows
// standardizes to 0 there and a nearly constant one is not blown up; all columns constant: std 1.
struct ProbeScaler {
  std::vector<double> mean, std;  // (D)
};
template <class T>
ProbeScaler probe_scaler_fit(const T* x, int64_t n, int64_t D);

// The fixed λ grid of the ridge readout, for the standardized problem min (1/n)·‖X·w − y‖² + λ·‖w‖² (inputs and
// target standardized, so one grid fits every task and target).
inline constexpr double kProbeLambdas[] = {1e-6, 1e-5, 1e-4, 1e-3, 1e-2, 1e-1, 1, 10, 100};

struct RidgeReadout {
  int64_t D = 0, K = 0;
  ProbeScaler xs, ys;              // of the fit rows: inputs (D), targets (K)
  std::vector<double> w;           // (D, K) standardized inputs → standardized targets
  std::vector<double> lambda;      // (K) the grid value chosen for each target
  std::vector<double> inner_mse;   // (K) its inner-validation MSE (standardized target units)
};

// x (n, D) features, y (n, K) targets, inner_val (n): 1 marks a row of the inner validation split (whole
// episodes, chosen by the caller), 0 one of the inner training split; both must be non-empty. For each target the
// λ of kProbeLambdas with the least inner-validation MSE (fit on the inner training rows) is chosen, then the readout
// is refit on all n rows with it. Solved by Eigen::LDLT of the normal equations (X'X + nλI)·W = X'Y, or of their
// dual (XX' + nλI)·α = Y, W = X'α, when D > n: the same solution with the smaller system.
RidgeReadout probe_ridge_fit(const float* x, const double* y, const std::vector<uint8_t>& inner_val, int64_t n,
                             int64_t D, int64_t K);
// y (n, K) ← the readout of x (n, D), in the targets' units.
void probe_ridge_predict(double* y, const RidgeReadout& r, const float* x, int64_t n);

struct MlpOptions {
  int64_t hidden = 256;       // H
  int64_t epochs = 60;        // passes over the inner training rows; the epoch of least inner-validation MSE is kept
  int64_t batch = 256;        // rows per Adam step
  double lr = 1e-3;
  double weight_decay = 1e-4; // decoupled (AdamW), on the two weight matrices only
  uint64_t seed = 1;          // init and batch order: the fit is a function of (data, options, thread count)
};

struct MlpReadout {
  int64_t D = 0, K = 0, H = 0;
  ProbeScaler xs, ys;
  std::vector<float> params;  // arena: w1 (H, D), b1 (H), w2 (K, H), b2 (K)
  int64_t epoch = 0;          // the kept epoch (1-based)
  double inner_mse = 0;       // its inner-validation MSE (standardized target units, mean over targets)
};

// x (n, D), y (n, K), inner_val (n) as probe_ridge_fit: trained on the inner training rows, early-stopped on the
// inner validation rows. y = W2·GELU(W1·x + b1) + b2 on standardized x and y, MSE loss, AdamW.
MlpReadout probe_mlp_fit(const float* x, const double* y, const std::vector<uint8_t>& inner_val, int64_t n, int64_t D,
                         int64_t K, const MlpOptions& o);
void probe_mlp_predict(double* y, const MlpReadout& m, const float* x, int64_t n);

struct ProbeScore {
  double r2 = 0, rmse = 0;  // R² = 1 − Σ(ŷ − y)² / Σ(y − ȳ)², ȳ the mean of these rows (NaN if y is constant)
  int64_t n = 0;
};
// One score per target of yhat, y (n, K).
std::vector<ProbeScore> probe_score(const double* yhat, const double* y, int64_t n, int64_t K);

}  // namespace jwm
