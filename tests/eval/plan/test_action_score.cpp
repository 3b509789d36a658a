// test_action_score.cpp — the DROID-style action error and score on hand-computed cases, the protocol's defaults
// (jepa-wms-code.md §4.10), and the whole protocol with a stub world model whose cost is minimal exactly at the
// expert chunk, under a non-identity action normalization: the score must be ≈ 80.
#include <gtest/gtest.h>

#include <unistd.h>

#include <filesystem>

#include "comm/comm.h"
#include "data/trajectory.h"
#include "eval/plan/action_score.h"
#include "tests/test_util.h"

JWM_TEST_MPI_ENVIRONMENT()

using namespace jwm;

TEST(ActionScore, ErrorsSumOverStepsThenAbsolutePerDim) {
  // H = 3 steps of 7-d actions
  const float planned[21] = {0.01f, 0.02f, 0, 0.1f, 0, 0, 0.5f,  //
                             0.01f, -0.02f, 0, 0.1f, 0, 0, 0,    //
                             0.01f, 0.00f, 0.03f, 0, 0.2f, 0, 0};
  const float expert[21] = {0.02f, 0, 0, 0, 0, 0, 1,  //
                            0.02f, 0, 0, 0, 0, 0, 0,  //
                            0.02f, 0.05f, -0.03f, 0, 0, -0.1f, 0};
  // Σ planned: x 0.03, y 0, z 0.03, rx 0.2, ry 0.2, rz 0, g 0.5; Σ expert: x 0.06, y 0.05, z −0.03, rz −0.1, g 1
  // Δ: x 0.03, y 0.05, z 0.06 → xyz 0.14; rot 0.2 + 0.2 + 0.1 = 0.5; closure 0.5; total 1.14
  const auto e = action_errors(planned, expert, 3);
  EXPECT_NEAR(e[0], 0.14, 1e-6);
  EXPECT_NEAR(e[1], 0.5, 1e-6);
  EXPECT_NEAR(e[2], 0.5, 1e-6);
  EXPECT_NEAR(e[3], 1.14, 1e-6);
  // opposite errors within a step sequence cancel in the sum (the protocol compares displacements)
  const float a[14] = {0.05f, 0, 0, 0, 0, 0, 0, -0.05f, 0, 0, 0, 0, 0, 0}, z[14] = {};
  EXPECT_NEAR(action_errors(a, z, 2)[0], 0.0, 1e-7);
}

TEST(ActionScore, ScoreIsClippedLinearInTheMeanXyzError) {
  EXPECT_DOUBLE_EQ(action_score_from_error(0.0), 80.0);  // the maximum
  EXPECT_NEAR(action_score_from_error(0.05), 40.0, 1e-12);
  EXPECT_NEAR(action_score_from_error(0.0875), 10.0, 1e-12);
  EXPECT_DOUBLE_EQ(action_score_from_error(0.1), 0.0);
  EXPECT_DOUBLE_EQ(action_score_from_error(0.3), 0.0);  // clipped at 0, never negative
}

TEST(ActionScore, DefaultsAreThePaperProtocol) {
  const ActionScoreConfig c = action_score_defaults();
  EXPECT_EQ(c.episodes, 64);
  EXPECT_EQ(c.horizon, 3);
  EXPECT_EQ(c.planner.kind, PlannerKind::cem);
  EXPECT_EQ(c.planner.iterations, 15);
  EXPECT_EQ(c.planner.samples, 300);
  EXPECT_EQ(c.planner.elites, 10);
  EXPECT_DOUBLE_EQ(c.planner.var_scale, 0.1);
  EXPECT_EQ(c.planner.max_norms, (std::vector<double>{0.1, 0.1, 0.1, 0.1, 0.1, 0.1, 0.75}));
  EXPECT_DOUBLE_EQ(c.objective.alpha, 0.0);
}

namespace {

// The pose as the "embedding" (N = 1, E = 7, no proprio tokens) and pose + Σ_t (a_t·σ + μ) as the prediction: the
// model's actions are normalized, as a trained predictor's are. On a dataset whose poses integrate its actions
// (p_{t+1} = p_t + a_t), the L2 cost to the goal frame s0 + H is minimal exactly where the denormalized plan sums
// to the expert actions a_{s0} .. a_{s0+H−1}.
class PoseIntegrator : public WorldModel {
 public:
  explicit PoseIntegrator(NormStats s) : s_(std::move(s)) {}
  WmDims dims() const override { return {1, 7, 0, 7, 1, 1}; }
  std::string describe() const override { return "pose integrator"; }
  WmFrame encode(const uint8_t*, int, int, std::span<const double> q) override {
    return {std::vector<float>(q.begin(), q.end()), {}};
  }
  void unroll(const WmFrame& ctx, const float* a, int64_t S, int64_t L, bool last_only, float* vis, float*) override {
    for (int64_t s = 0; s < S; ++s) {
      std::vector<double> p(ctx.vis.begin(), ctx.vis.end());
      for (int64_t t = 0; t < L; ++t) {
        for (int d = 0; d < 7; ++d) p[std::size_t(d)] += double(a[(s * L + t) * 7 + d]) * s_.action_std[d] + s_.action_mean[d];
        if (!last_only || t == L - 1) {
          float* out = vis + (s * (last_only ? 1 : L) + (last_only ? 0 : t)) * 7;
          for (int d = 0; d < 7; ++d) out[d] = float(p[std::size_t(d)]);
        }
      }
    }
  }

 private:
  NormStats s_;
};

// Raw DROID-style action of trajectory j at step t, dim d: xyz alternate +0.025 / −0.0125 (scaled per trajectory),
// so the sum over steps s0..s0+2 differs by ≥ 0.0375 per xyz dim from the sum over s0+1..s0+3 (one step late).
float expert_action(int64_t j, int64_t t, int d) {
  const double sign = t % 2 == 0 ? 1.0 : -0.5;
  if (d < 3) return float(0.025 * sign * (1 + 0.1 * double(j)) + 0.002 * d);
  if (d < 6) return float(0.01 * sign);
  return t % 2 == 0 ? 0.3f : 0.0f;  // gripper
}

}  // namespace

TEST(ActionScore, StubModelAtTheExpertChunkScoresEighty) {
  const auto root = std::filesystem::temp_directory_path() / fmt::format("jwm_ascore_stub_{}", getpid());
  std::filesystem::remove_all(root);
  std::filesystem::create_directories(root);
  const std::string data = (root / "droid.h5").string();
  const int64_t T = 6, n_traj = 3;
  {
    TrajectoryInfo info;
    info.env = "droid", info.control_hz = 4, info.n_episodes = n_traj, info.action_dim = 7, info.proprio_dim = 7;
    info.state_dim = 7, info.height = info.width = 4;
    TrajectoryWriter w(data, info);
    for (int64_t j = 0; j < n_traj; ++j) {
      Episode ep;
      ep.T = T;
      ep.frames.assign(std::size_t(T * 4 * 4 * 3), uint8_t(j));
      ep.actions.resize(std::size_t(T * 7)), ep.proprio.resize(std::size_t(T * 7));
      std::vector<double> p = {0.5, -0.2, 0.3, 0.1, 0, -0.1, 0};
      for (int64_t t = 0; t < T; ++t)
        for (int d = 0; d < 7; ++d) {
          ep.proprio[std::size_t(t * 7 + d)] = float(p[std::size_t(d)]);
          ep.actions[std::size_t(t * 7 + d)] = expert_action(j, t, d);
          p[std::size_t(d)] += double(expert_action(j, t, d));  // the pose integrates the actions
        }
      ep.state = ep.proprio;
      w.write_episode(j, ep);
    }
    w.finalize();
  }
  // σ far from 1 and μ ≠ 0: comparing normalized plans with raw expert actions is off by ~0.1 in xyz. The expert
  // actions normalized stay inside the planner's max_norms (0.1 on dims 0–5, 0.75 on the gripper).
  NormStats st = norm_stats_identity(7, 7);
  st.action_mean = {0.01f, -0.01f, 0.005f, 0, 0, 0, 0.2f};
  st.action_std = {0.5f, 0.5f, 0.5f, 0.3f, 0.3f, 0.3f, 2.0f};
  PoseIntegrator wm(st);
  ActionScoreConfig ac = action_score_defaults();  // the paper's CEM: 300 samples, 10 elites, 15 iterations
  ac.episodes = 6;
  Comm comm;
  TrajectoryReader val(data);
  const ActionScoreResult r = action_score_run(comm, wm, st, val, ac, "");
  ASSERT_EQ(r.episodes.size(), 6u);
  for (const auto& e : r.episodes) {
    ASSERT_GE(e.start, 0);
    ASSERT_LE(e.start, T - 4);
    // the would-be error of a plan that reached the expert chunk one step late: ≥ 3 × 0.0375
    double late = 0;
    for (int d = 0; d < 3; ++d) {
      double now = 0, next = 0;
      for (int64_t t = 0; t < 3; ++t) now += expert_action(e.traj, e.start + t, d), next += expert_action(e.traj, e.start + 1 + t, d);
      late += std::fabs(now - next);
    }
    ASSERT_GT(late, 0.11);
    EXPECT_LT(e.err[0], 0.01) << "episode " << e.episode << " (traj " << e.traj << ", start " << e.start << ")";
    EXPECT_LT(e.err[1], 0.01) << "episode " << e.episode;
    EXPECT_LT(e.err[2], 0.05) << "episode " << e.episode;
  }
  EXPECT_GT(r.score, 78.0) << "mean xyz error " << r.mean_err_xyz;
  EXPECT_LE(r.score, 80.0);
  // the stats must match the protocol's 7 action dims
  EXPECT_NE(test::error_of([&] { action_score_run(comm, wm, norm_stats_identity(2, 7), val, ac, ""); })
                .find("normalization has 2 / 2 action dims: expected 7"),
            std::string::npos);
  std::filesystem::remove_all(root);
}
