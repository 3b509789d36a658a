// test_norm_stats.cpp — z-score statistics on the train split (hand-computed), JSON storage, bad files.
#include <gtest/gtest.h>

#include <cmath>
#include <filesystem>
#include <fstream>
#include <random>
#include <unistd.h>

#include "base/check.h"
#include "data/norm_stats.h"
#include "data/slices.h"

using namespace jwm;
namespace fs = std::filesystem;

namespace {
MemorySliceSource::Ep ep_of(std::vector<float> actions, std::vector<float> proprio, int A, int Q) {
  MemorySliceSource::Ep e;
  e.T = static_cast<int64_t>(proprio.size()) / Q;
  e.actions = std::move(actions);
  e.proprio = std::move(proprio);
  e.z.assign(static_cast<size_t>(e.T) * 1 * 1, 0.0f);
  (void)A;
  return e;
}
std::string tmp_path(const std::string& name) {
  return (fs::temp_directory_path() / ("jwm_test_norm_stats_" + std::to_string(::getpid()) + "_" + name)).string();
}
}  // namespace

TEST(NormStats, HandComputedTrainOnlyAndPaddingRowExcluded) {
  MemorySliceSource src(1, 1, 2, 1);
  // Episode 0: T = 3, actions rows (1,2), (3,4) and the padding row (100,100).
  src.add(ep_of({1, 2, 3, 4, 100, 100}, {0, 1, 2}, 2, 1));
  // Episode 1: T = 2, actions (5,6) + padding (−50,−50); proprio 3, 4.
  src.add(ep_of({5, 6, -50, -50}, {3, 4}, 2, 1));
  // Episode 2: not in train, wild values that must not leak in.
  src.add(ep_of({1e6, 1e6, 0, 0}, {1e6, 1e6}, 2, 1));
  const NormStats s = norm_stats_compute(src, {0, 1});
  // actions dim 0: {1,3,5} → mean 3, unbiased var (4+0+4)/2 = 4 → std 2; dim 1: {2,4,6} → 4, 2.
  ASSERT_EQ(s.action_mean.size(), 2u);
  EXPECT_FLOAT_EQ(s.action_mean[0], 3.0f);
  EXPECT_FLOAT_EQ(s.action_mean[1], 4.0f);
  EXPECT_FLOAT_EQ(s.action_std[0], 2.0f);
  EXPECT_FLOAT_EQ(s.action_std[1], 2.0f);
  EXPECT_EQ(s.action_rows, 3);
  // proprio {0,1,2,3,4}: mean 2, var (4+1+0+1+4)/4 = 2.5.
  EXPECT_FLOAT_EQ(s.proprio_mean[0], 2.0f);
  EXPECT_FLOAT_EQ(s.proprio_std[0], static_cast<float>(std::sqrt(2.5)));
  EXPECT_EQ(s.proprio_rows, 5);
}

TEST(NormStats, ConstantDimensionGetsUnitStd) {
  MemorySliceSource src(1, 1, 1, 2);
  src.add(ep_of({7, 7, 7, 0}, {5, 1, 5, 2, 5, 3, 5, 4}, 1, 2));
  const NormStats s = norm_stats_compute(src, {0});
  EXPECT_FLOAT_EQ(s.action_mean[0], 7.0f);
  EXPECT_FLOAT_EQ(s.action_std[0], 1.0f);
  EXPECT_FLOAT_EQ(s.proprio_mean[0], 5.0f);
  EXPECT_FLOAT_EQ(s.proprio_std[0], 1.0f);
  EXPECT_FLOAT_EQ(s.proprio_mean[1], 2.5f);
  EXPECT_NEAR(s.proprio_std[1], std::sqrt(5.0 / 3.0), 1e-6);
}

TEST(NormStats, MatchesWelfordOnRandomData) {
  // Independent one-pass (Welford) reference over the same rows, large offset to stress cancellation.
  std::mt19937 gen(3);
  std::normal_distribution<float> nd(1000.0f, 0.5f);
  MemorySliceSource src(1, 1, 3, 2);
  double m[2] = {0, 0}, M2[2] = {0, 0};
  int64_t cnt = 0;
  for (int e = 0; e < 5; ++e) {
    const int T = 20 + 3 * e;
    std::vector<float> a(T * 3), q(T * 2);
    for (auto& x : a) x = nd(gen);
    for (auto& x : q) x = nd(gen);
    for (int t = 0; t < T; ++t) {
      ++cnt;
      for (int d = 0; d < 2; ++d) {
        const double x = q[t * 2 + d], delta = x - m[d];
        m[d] += delta / cnt;
        M2[d] += delta * (x - m[d]);
      }
    }
    src.add(ep_of(a, q, 3, 2));
  }
  const NormStats s = norm_stats_compute(src, {0, 1, 2, 3, 4});
  for (int d = 0; d < 2; ++d) {
    EXPECT_NEAR(s.proprio_mean[d], m[d], 1e-4);
    EXPECT_NEAR(s.proprio_std[d], std::sqrt(M2[d] / (cnt - 1)), 1e-5);
  }
}

TEST(NormStats, ApplyIsZScore) {
  std::vector<float> x = {1, 10, 3, 20};  // (2, 2)
  norm_stats_apply(x.data(), {1, 10}, {2, 5}, 2, 2);
  EXPECT_FLOAT_EQ(x[0], 0.0f);
  EXPECT_FLOAT_EQ(x[1], 0.0f);
  EXPECT_FLOAT_EQ(x[2], 1.0f);
  EXPECT_FLOAT_EQ(x[3], 2.0f);
  EXPECT_THROW(norm_stats_apply(x.data(), {1}, {2}, 2, 2), Error);
}

TEST(NormStats, JsonRoundTripIsExactAndAtomic) {
  NormStats s;
  s.action_mean = {-0.0056f, 0.0132f, 1.0f / 3.0f};
  s.action_std = {0.752f, 0.747f, 3.14159265f};
  s.proprio_mean = {31.89f, 31.81f};
  s.proprio_std = {17.66f, 17.28f};
  s.action_rows = 123;
  s.proprio_rows = 456;
  s.note = "split seed 234";
  const std::string p = tmp_path("rt.json");
  norm_stats_write(p, s);
  EXPECT_FALSE(fs::exists(p + ".partial"));
  const NormStats r = norm_stats_read(p);
  EXPECT_EQ(r.action_mean, s.action_mean);  // bitwise
  EXPECT_EQ(r.action_std, s.action_std);
  EXPECT_EQ(r.proprio_mean, s.proprio_mean);
  EXPECT_EQ(r.proprio_std, s.proprio_std);
  EXPECT_EQ(r.action_rows, 123);
  EXPECT_EQ(r.note, s.note);
  fs::remove(p);
}

TEST(NormStats, BadFilesNameFileAndKey) {
  const std::string missing = tmp_path("does_not_exist.json");
  try {
    norm_stats_read(missing);
    FAIL();
  } catch (const Error& e) {
    EXPECT_NE(std::string(e.what()).find(missing), std::string::npos) << e.what();
  }
  const std::string p = tmp_path("bad.json");
  {
    std::ofstream(p) << R"({"format":"jwm-norm-stats","version":1,"action_mean":[0],"action_std":[1],"proprio_mean":[0]})";
  }
  try {
    norm_stats_read(p);
    FAIL();
  } catch (const Error& e) {
    EXPECT_NE(std::string(e.what()).find("proprio_std"), std::string::npos) << e.what();
  }
  {
    std::ofstream(p) << R"({"format":"jwm-norm-stats","version":1,"action_mean":"x","action_std":[1],)"
                        R"("proprio_mean":[0],"proprio_std":[1]})";
  }
  try {
    norm_stats_read(p);
    FAIL();
  } catch (const Error& e) {
    EXPECT_NE(std::string(e.what()).find("action_mean"), std::string::npos) << e.what();
  }
  { std::ofstream(p) << R"({"format":"jwm-norm-stats","version":1,"action_mean":[0)"; }  // truncated
  EXPECT_THROW(norm_stats_read(p), Error);
  fs::remove(p);
}

namespace {
// N = 2 tokens, E = 1: token 0 takes the values v, token 1 is constant 9.
MemorySliceSource feature_source(const std::vector<std::vector<float>>& eps) {
  MemorySliceSource src(2, 1, 1, 1);
  for (const auto& v : eps) {
    MemorySliceSource::Ep e;
    e.T = int64_t(v.size());
    for (float x : v) e.z.push_back(x), e.z.push_back(9.0f), e.actions.push_back(0), e.proprio.push_back(0);
    src.add(std::move(e));
  }
  return src;
}
}  // namespace

TEST(FeatureStats, HandComputedOverEveryTrainFrameWithFloor) {
  // train episodes 0 and 2: token 0 over {1, 3, 5, 7} → mean 4, unbiased var 20/3; episode 1 must not leak in.
  MemorySliceSource src = feature_source({{1, 3}, {1e6f, -1e6f, 5}, {5, 7}});
  NormStats s = norm_stats_compute(src, {0, 2});
  EXPECT_TRUE(s.feature_mean.empty());  // only on request
  feature_stats_compute(s, src, {0, 2});
  ASSERT_EQ(s.feature_mean.size(), 2u);
  EXPECT_EQ(s.feature_rows, 4);
  EXPECT_FLOAT_EQ(s.feature_mean[0], 4.0f);
  EXPECT_FLOAT_EQ(s.feature_mean[1], 9.0f);
  // floor² = 1e-4 · mean over (token, channel) of the variance = 1e-4 · (20/3 + 0) / 2
  const double floor2 = 1e-4 * (20.0 / 3.0) / 2.0;
  EXPECT_FLOAT_EQ(s.feature_std[0], float(std::sqrt(20.0 / 3.0 + floor2)));
  EXPECT_FLOAT_EQ(s.feature_std[1], float(std::sqrt(floor2)));  // constant token: the floor, not a division by 0
  // every feature constant: no scale to standardize by
  MemorySliceSource flat = feature_source({{2, 2, 2}});
  NormStats f = norm_stats_compute(flat, {0});
  EXPECT_THROW(feature_stats_compute(f, flat, {0}), Error);
}

TEST(FeatureStats, ApplyThenUnapplyRestoresAndNoStatsIsANoOp) {
  NormStats s;
  s.feature_mean = {1.0f, -2.0f, 50.0f};
  s.feature_std = {0.5f, 4.0f, 0.01f};
  std::vector<float> z = {2.0f, 2.0f, 50.02f, 1.0f, -2.0f, 49.99f}, z0 = z;  // 2 frames of 3
  feature_stats_apply(s, z.data(), 2);
  EXPECT_FLOAT_EQ(z[0], 2.0f);
  EXPECT_FLOAT_EQ(z[1], 1.0f);
  EXPECT_NEAR(z[2], 2.0f, 1e-3);
  EXPECT_FLOAT_EQ(z[4], 0.0f);
  feature_stats_unapply(s, z.data(), 2);
  for (std::size_t i = 0; i < z.size(); ++i) EXPECT_NEAR(z[i], z0[i], 1e-5f * std::fabs(z0[i])) << i;
  NormStats none;
  feature_stats_apply(none, z.data(), 2);
  feature_stats_unapply(none, z.data(), 2);
  for (std::size_t i = 0; i < z.size(); ++i) EXPECT_NEAR(z[i], z0[i], 1e-5f * std::fabs(z0[i])) << i;
}

TEST(FeatureStats, JsonRoundTripAndHalfAPairIsAnError) {
  NormStats s = norm_stats_identity(2, 1);
  s.feature_mean = {0.1f, 1.0f / 3.0f};
  s.feature_std = {2.5f, 1e-3f};
  s.feature_rows = 77;
  const std::string p = tmp_path("feat.json");
  norm_stats_write(p, s);
  NormStats r = norm_stats_read(p);
  EXPECT_EQ(r.feature_mean, s.feature_mean);  // bitwise
  EXPECT_EQ(r.feature_std, s.feature_std);
  EXPECT_EQ(r.feature_rows, 77);
  norm_stats_write(p, norm_stats_identity(2, 1));
  EXPECT_TRUE(norm_stats_read(p).feature_mean.empty());
  {
    std::ofstream(p) << R"({"format":"jwm-norm-stats","version":1,"action_mean":[0],"action_std":[1],)"
                        R"("proprio_mean":[0],"proprio_std":[1],"feature_mean":[0,1]})";
  }
  try {
    norm_stats_read(p);
    FAIL();
  } catch (const Error& e) {
    EXPECT_NE(std::string(e.what()).find("feature_std"), std::string::npos) << e.what();
  }
  {
    std::ofstream(p) << R"({"format":"jwm-norm-stats","version":1,"action_mean":[0],"action_std":[1],)"
                        R"("proprio_mean":[0],"proprio_std":[1],"feature_mean":[0,1],"feature_std":[1,0]})";
  }
  try {
    norm_stats_read(p);
    FAIL();
  } catch (const Error& e) {
    EXPECT_NE(std::string(e.what()).find("'feature_std' has an entry 0"), std::string::npos) << e.what();
  }
  fs::remove(p);
}
