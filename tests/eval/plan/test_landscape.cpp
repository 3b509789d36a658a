// test_landscape.cpp — the Wall energy landscape (eval/plan/landscape.h): on the oracle (true frames, built-in
// pyramid encoder, the planning objective L2 + 0.1 × proprio) the cost is smallest at the goal and ranks positions
// as the true distance around the wall does (Spearman ρ ≥ 0.9, issue 23's bound); the learned panel's one-step
// prediction is taken with the env's zero action; the lattice, CSV and PNG; bad input.
#include <gtest/gtest.h>

#include <cmath>
#include <opencv2/imgcodecs.hpp>
#include <sstream>

#include "base/check.h"
#include "eval/plan/episode.h"
#include "eval/plan/landscape.h"
#include "eval/plan/oracle_model.h"
#include "eval/plan/plan_cli.h"
#include "model/encoder_pyramid.h"

using namespace jwm;

namespace {

Landscape oracle_landscape(WallPos goal, double step, const ObjectiveConfig& o) {
  Landscape L = landscape_lattice(step, goal);
  const NormStats st = plan_reference_stats("wall");
  auto wm = oracle_model_make("wall", pyramid_encoder_make(PyramidConfig{}), st, 5, -1);
  landscape_costs(&L.oracle, nullptr, *wm, st, L, o, kWallImg);
  return L;
}

// A world model whose embedding is the agent's position (proprio) and whose one-step prediction moves it by the
// denormalized action's sum over the frameskip slots: the prediction equals the embedding only for the env's zero
// action, not for a normalized zero (stats with μ ≠ 0).
class ShiftModel final : public WorldModel {
 public:
  explicit ShiftModel(NormStats st) : st_(std::move(st)) {}
  WmDims dims() const override {
    WmDims d;
    d.N = 1, d.E = 2, d.Pq = 0, d.A = 2 * 5, d.frameskip = 5;
    return d;
  }
  std::string describe() const override { return "shift"; }
  WmFrame encode(const uint8_t*, int, int, std::span<const double> q) override {
    return {{float(q[0]), float(q[1])}, {}};
  }
  void unroll(const WmFrame& ctx, const float* a, int64_t S, int64_t L, bool, float* vis, float*) override {
    ASSERT_EQ(S, 1);
    ASSERT_EQ(L, 1);
    vis[0] = ctx.vis[0], vis[1] = ctx.vis[1];
    for (int k = 0; k < 5; ++k)
      for (int j = 0; j < 2; ++j) vis[j] += float(a[2 * k + j] * st_.action_std[j] + st_.action_mean[j]);
  }

 private:
  NormStats st_;
};

}  // namespace

TEST(Landscape, LatticeFreeCellsAndGeodesic) {
  const Landscape L = landscape_lattice(1, {48, 20});
  ASSERT_EQ(L.xs.size(), 55u);  // 5, 6, ..., 59
  EXPECT_EQ(L.xs.front(), 5.0);
  EXPECT_EQ(L.xs.back(), 59.0);
  int64_t solid = 0;
  for (std::size_t c = 0; c < L.free.size(); ++c) {
    const double x = L.xs[c % 55], y = L.ys[c / 55];
    EXPECT_EQ(bool(L.free[c]), !wall_in_solid(x, y));
    solid += !L.free[c];
    if (L.free[c]) EXPECT_DOUBLE_EQ(L.geodesic[c], wall_geodesic({x, y}, {48, 20}));
    else EXPECT_TRUE(std::isnan(L.geodesic[c]));
  }
  EXPECT_EQ(solid, 5 * (55 - 9));  // x = 30..34 outside the door's 9 rows y = 26..34
  EXPECT_EQ(L.geodesic[std::size_t(20 - 5) * 55 + (48 - 5)], 0.0);
}

TEST(Landscape, OracleCostIsMinimalAtTheGoalAndRanksLikeTheGeodesic) {
  // The first four evaluation episodes' goals (eval seed 1), and one in the door: the cost of `jwm eval --oracle`.
  // The bound does not hold for every goal: over the 96 evaluation goals ρ has median 0.949 and minimum 0.741, 21
  // below 0.9 (goals far above or below the door). There the oracle's cost ranks like the straight-line distance
  // (ρ ≥ 0.9997: frames know nothing of the wall), which itself reaches only 0.75–0.90 against the geodesic
  // (docs/planning.md "Pictures").
  const EvalConfig cfg = eval_config_defaults("wall");
  std::vector<WallPos> goals;
  for (int64_t e = 0; e < 4; ++e) goals.push_back(wall_sample_init_goal(eval_episode_seed(cfg.seed, e)).goal);
  goals.push_back({32, 30});
  for (const WallPos g : goals) {
    const Landscape L = oracle_landscape(g, 1, cfg.objective);
    const WallPos a = landscape_argmin(L, L.oracle);
    const double rho = landscape_spearman(L, L.oracle);
    std::printf("goal (%.2f, %.2f): minimum at (%g, %g), Spearman vs geodesic %.4f\n", g.x, g.y, a.x, a.y, rho);
    EXPECT_LE(std::abs(a.x - g.x), 1.0) << g.x << "," << g.y;  // within one lattice cell of the goal
    EXPECT_LE(std::abs(a.y - g.y), 1.0) << g.x << "," << g.y;
    EXPECT_GE(rho, 0.9) << "goal " << g.x << "," << g.y;
  }
}

TEST(Landscape, LearnedPanelPredictsWithTheEnvZeroAction) {
  NormStats st = norm_stats_identity(2, 2);
  st.action_mean = {0.5f, -0.25f}, st.action_std = {2.0f, 0.5f};
  ShiftModel wm(st);
  Landscape L = landscape_lattice(4, {48, 20});
  ObjectiveConfig o;
  o.alpha = 0;
  landscape_costs(&L.model_embed, &L.model, wm, st, L, o, kWallImg);
  for (std::size_t c = 0; c < L.free.size(); ++c) {
    if (!L.free[c]) continue;
    const double dx = L.xs[c % L.xs.size()] - 48, dy = L.ys[c / L.xs.size()] - 20;
    EXPECT_NEAR(L.model_embed[c], (dx * dx + dy * dy) / 2, 1e-3);  // L2: the mean of the squared differences
    EXPECT_NEAR(L.model[c], L.model_embed[c], 1e-3);
  }
}

TEST(Landscape, CsvAndPng) {
  Landscape L = oracle_landscape({49, 21}, 4, ObjectiveConfig{});  // on the lattice 5, 9, ..., 57
  L.start = WallPos{10, 40};
  L.objective = "L2 + 0.1 x proprio";
  const std::string csv = landscape_csv(L);
  std::istringstream in(csv);
  std::string line;
  std::getline(in, line);
  EXPECT_EQ(line, "x,y,free,geodesic,oracle_cost,model_cost,model_embed_cost");
  int64_t rows = 0;
  while (std::getline(in, line)) ++rows;
  EXPECT_EQ(rows, int64_t(L.free.size()));
  EXPECT_NE(csv.find("\n49,21,1,0,"), std::string::npos);  // the goal's cell: distance 0
  const std::string two = landscape_png(L);
  L.model = L.oracle;  // a third panel
  const std::string three = landscape_png(L);
  const cv::Mat a = cv::imdecode(std::vector<uint8_t>(two.begin(), two.end()), cv::IMREAD_COLOR);
  const cv::Mat b = cv::imdecode(std::vector<uint8_t>(three.begin(), three.end()), cv::IMREAD_COLOR);
  ASSERT_FALSE(a.empty());
  ASSERT_FALSE(b.empty());
  EXPECT_EQ(a.rows, b.rows);
  EXPECT_GT(b.cols, a.cols + 300);  // panels side by side, ~330 px each
}

TEST(Landscape, BadInput) {
  EXPECT_THROW(landscape_lattice(0.1, {48, 20}), Error);
  EXPECT_THROW(landscape_lattice(NAN, {48, 20}), Error);
  EXPECT_THROW(landscape_lattice(1, {32, 10}), Error);  // inside the wall
  EXPECT_THROW(landscape_lattice(1, {2, 20}), Error);   // beyond the border
  try {
    landscape_lattice(1, {32, 10});
  } catch (const Error& e) {
    EXPECT_NE(std::string(e.what()).find("(32, 10)"), std::string::npos) << e.what();
  }
}
