// norm_stats.cpp — two-pass (mean, then centred sum of squares) statistics in double, JSON storage.
#include "data/norm_stats.h"

#include <cmath>
#include <cstdio>
#include <nlohmann/json.hpp>

#include "base/check.h"
#include "base/file_atomic.h"
#include "base/file_identity.h"
#include "data/slices.h"

namespace jwm {

namespace {

constexpr const char* kFormat = "jwm-norm-stats";
constexpr int kVersion = 1;

// Per-dim mean and unbiased std of the rows [0, rows_of(T)) of every episode's (T, dim) array.
template <class ReadFn, class RowsFn>
void stats_two_pass(std::vector<float>& mean_out, std::vector<float>& std_out, int64_t& rows_out,
                    const SliceSource& src, const std::vector<int64_t>& eps, int dim, ReadFn read, RowsFn rows_of) {
  // The rows are small (T, dim) arrays: read every episode once and keep them, then take both passes in memory.
  std::vector<double> sum(dim, 0.0), ssq(dim, 0.0);
  std::vector<float> rows;  // (n, dim)
  std::vector<float> buf;   // (T, dim)
  for (int64_t ep : eps) {
    const int64_t T = src.length(ep);
    buf.resize(static_cast<size_t>(T) * dim);
    read(buf.data(), ep);
    rows.insert(rows.end(), buf.begin(), buf.begin() + std::max<int64_t>(0, rows_of(T)) * dim);
  }
  const int64_t n = static_cast<int64_t>(rows.size()) / dim;
  for (int64_t t = 0; t < n; ++t)
    for (int d = 0; d < dim; ++d) sum[d] += rows[t * dim + d];
  JWM_CHECK(n >= 2, "normalization statistics need at least 2 rows over the train split, got {}", n);
  std::vector<double> mean(dim);
  for (int d = 0; d < dim; ++d) mean[d] = sum[d] / static_cast<double>(n);
  for (int64_t t = 0; t < n; ++t)
    for (int d = 0; d < dim; ++d) {
      const double c = rows[t * dim + d] - mean[d];
      ssq[d] += c * c;
    }
  mean_out.resize(dim);
  std_out.resize(dim);
  for (int d = 0; d < dim; ++d) {
    mean_out[d] = static_cast<float>(mean[d]);
    const double sd = std::sqrt(ssq[d] / static_cast<double>(n - 1));
    std_out[d] = sd > 0.0 ? static_cast<float>(sd) : 1.0f;
  }
  rows_out = n;
}

std::vector<float> json_floats(const nlohmann::json& j, const std::string& path, const char* key) {
  JWM_CHECK(j.contains(key), "{}: missing key '{}' (expected an array of numbers)", path, key);
  const auto& v = j.at(key);
  JWM_CHECK(v.is_array(), "{}: key '{}' is {}, expected an array of numbers", path, key, v.type_name());
  std::vector<float> out;
  for (const auto& x : v) {
    JWM_CHECK(x.is_number(), "{}: key '{}' has a non-number element ({}), expected numbers", path, key, x.dump());
    out.push_back(x.get<float>());
  }
  return out;
}

}  // namespace

NormStats norm_stats_compute(const SliceSource& src, const std::vector<int64_t>& train_episodes) {
  NormStats s;
  stats_two_pass(
      s.action_mean, s.action_std, s.action_rows, src, train_episodes, src.action_dim(),
      [&](float* o, int64_t ep) { src.read_actions(o, ep); }, [](int64_t T) { return T > 0 ? T - 1 : 0; });
  stats_two_pass(
      s.proprio_mean, s.proprio_std, s.proprio_rows, src, train_episodes, src.proprio_dim(),
      [&](float* o, int64_t ep) { src.read_proprio(o, ep); }, [](int64_t T) { return T; });
  return s;
}

void feature_stats_compute(NormStats& s, const SliceSource& src, const std::vector<int64_t>& train_episodes) {
  const int64_t D = int64_t(src.tokens()) * src.width();
  std::vector<double> sum(std::size_t(D), 0.0), ssq(std::size_t(D), 0.0);
  std::vector<float> z;      // (T, N·E) one episode
  std::vector<int64_t> fr;   // (T)
  auto read_ep = [&](int64_t ep) {
    const int64_t T = src.length(ep);
    fr.resize(std::size_t(T));
    for (int64_t t = 0; t < T; ++t) fr[std::size_t(t)] = t;
    z.resize(std::size_t(T * D));
    src.read_features(z.data(), ep, fr.data(), int(T));
    return T;
  };
  int64_t n = 0;
  for (int64_t ep : train_episodes) {
    const int64_t T = read_ep(ep);
    for (int64_t t = 0; t < T; ++t)
      for (int64_t d = 0; d < D; ++d) sum[std::size_t(d)] += z[std::size_t(t * D + d)];
    n += T;
  }
  JWM_CHECK(n >= 2, "feature statistics need at least 2 frames over the train split, got {}", n);
  std::vector<double> mean(static_cast<std::size_t>(D));
  for (int64_t d = 0; d < D; ++d) mean[std::size_t(d)] = sum[std::size_t(d)] / double(n);
  for (int64_t ep : train_episodes) {  // second pass: centred squares (no cancellation on large static means)
    const int64_t T = read_ep(ep);
    for (int64_t t = 0; t < T; ++t)
      for (int64_t d = 0; d < D; ++d) {
        const double c = z[std::size_t(t * D + d)] - mean[std::size_t(d)];
        ssq[std::size_t(d)] += c * c;
      }
  }
  double var_sum = 0;
  for (int64_t d = 0; d < D; ++d) var_sum += ssq[std::size_t(d)] / double(n - 1);
  const double floor2 = 1e-4 * var_sum / double(D);  // (0.01 · rms std)²
  JWM_CHECK(floor2 > 0, "feature statistics: every feature is constant over the train split ({} frames)", n);
  s.feature_mean.resize(std::size_t(D));
  s.feature_std.resize(std::size_t(D));
  for (int64_t d = 0; d < D; ++d) {
    s.feature_mean[std::size_t(d)] = float(mean[std::size_t(d)]);
    s.feature_std[std::size_t(d)] = float(std::sqrt(ssq[std::size_t(d)] / double(n - 1) + floor2));
  }
  s.feature_rows = n;
}

void feature_stats_apply(const NormStats& s, float* z, int64_t frames) {
  if (s.feature_mean.empty()) return;
  norm_stats_apply(z, s.feature_mean, s.feature_std, frames, int64_t(s.feature_mean.size()));
}

void feature_stats_unapply(const NormStats& s, float* z, int64_t frames) {
  if (s.feature_mean.empty()) return;
  const int64_t D = int64_t(s.feature_mean.size());
  const float* m = s.feature_mean.data();
  const float* sd = s.feature_std.data();
  for (int64_t f = 0; f < frames; ++f)
    for (int64_t d = 0; d < D; ++d) z[f * D + d] = z[f * D + d] * sd[d] + m[d];
}

NormStats norm_stats_identity(int action_dim, int proprio_dim) {
  NormStats s;
  s.action_mean.assign(action_dim, 0.0f);
  s.action_std.assign(action_dim, 1.0f);
  s.proprio_mean.assign(proprio_dim, 0.0f);
  s.proprio_std.assign(proprio_dim, 1.0f);
  s.note = "identity (not normalized)";
  return s;
}

void norm_stats_write(const std::string& path, const NormStats& s) {
  nlohmann::json j;
  j["format"] = kFormat;
  j["version"] = kVersion;
  j["action_mean"] = s.action_mean;
  j["action_std"] = s.action_std;
  j["proprio_mean"] = s.proprio_mean;
  j["proprio_std"] = s.proprio_std;
  if (!s.feature_mean.empty()) {
    j["feature_mean"] = s.feature_mean;
    j["feature_std"] = s.feature_std;
    j["feature_rows"] = s.feature_rows;
  }
  j["action_rows"] = s.action_rows;
  j["proprio_rows"] = s.proprio_rows;
  j["note"] = s.note;
  // max_digits10 via nlohmann's shortest round-trip float printing: read back bit-exactly.
  file_write_atomic(path, j.dump(2) + "\n");
}

NormStats norm_stats_read(const std::string& path) {
  const std::string text = file_read_all("normalization statistics file", path);
  nlohmann::json j;
  try {
    j = nlohmann::json::parse(text);
  } catch (const nlohmann::json::exception& e) {
    JWM_FAIL("{}: not valid JSON ({})", path, e.what());
  }
  JWM_CHECK(j.is_object(), "{}: expected a JSON object", path);
  JWM_CHECK(j.value("format", std::string()) == kFormat, "{}: key 'format' is not '{}'", path, kFormat);
  JWM_CHECK(j.value("version", 0) == kVersion, "{}: key 'version' is not {}", path, kVersion);
  NormStats s;
  s.action_mean = json_floats(j, path, "action_mean");
  s.action_std = json_floats(j, path, "action_std");
  s.proprio_mean = json_floats(j, path, "proprio_mean");
  s.proprio_std = json_floats(j, path, "proprio_std");
  JWM_CHECK(s.action_mean.size() == s.action_std.size(), "{}: 'action_mean' has {} entries but 'action_std' {}", path,
            s.action_mean.size(), s.action_std.size());
  JWM_CHECK(s.proprio_mean.size() == s.proprio_std.size(), "{}: 'proprio_mean' has {} entries but 'proprio_std' {}",
            path, s.proprio_mean.size(), s.proprio_std.size());
  for (float v : s.action_std) JWM_CHECK(v > 0, "{}: 'action_std' has a non-positive entry {}", path, v);
  for (float v : s.proprio_std) JWM_CHECK(v > 0, "{}: 'proprio_std' has a non-positive entry {}", path, v);
  JWM_CHECK(j.contains("feature_mean") == j.contains("feature_std"),
            "{}: has '{}' without '{}' (feature statistics need both)", path,
            j.contains("feature_mean") ? "feature_mean" : "feature_std",
            j.contains("feature_mean") ? "feature_std" : "feature_mean");
  if (j.contains("feature_mean")) {
    s.feature_mean = json_floats(j, path, "feature_mean");
    s.feature_std = json_floats(j, path, "feature_std");
    JWM_CHECK(!s.feature_mean.empty() && s.feature_mean.size() == s.feature_std.size(),
              "{}: 'feature_mean' has {} entries but 'feature_std' {} (expected equal, non-zero)", path,
              s.feature_mean.size(), s.feature_std.size());
    for (float v : s.feature_mean) JWM_CHECK(std::isfinite(v), "{}: 'feature_mean' has a non-finite entry", path);
    for (float v : s.feature_std)
      JWM_CHECK(std::isfinite(v) && v > 0, "{}: 'feature_std' has an entry {} (expected finite and > 0)", path, v);
    s.feature_rows = j.value("feature_rows", int64_t{0});
  }
  s.action_rows = j.value("action_rows", int64_t{0});
  s.proprio_rows = j.value("proprio_rows", int64_t{0});
  s.note = j.value("note", std::string());
  return s;
}

void norm_stats_apply(float* x, const std::vector<float>& mean, const std::vector<float>& std, int64_t rows,
                      int64_t dim) {
  JWM_CHECK(static_cast<int64_t>(mean.size()) == dim && static_cast<int64_t>(std.size()) == dim,
            "normalization: statistics have {} / {} dims, data has {}", mean.size(), std.size(), dim);
  for (int64_t r = 0; r < rows; ++r)
    for (int64_t d = 0; d < dim; ++d) x[r * dim + d] = (x[r * dim + d] - mean[d]) / std[d];
}

}  // namespace jwm
