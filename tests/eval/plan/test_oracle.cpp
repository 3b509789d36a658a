// test_oracle.cpp — the planning stack against the oracle world model (true Wall dynamics, rendered and encoded
// by the built-in pyramid encoder): CEM at the paper's Wall budget must solve ≥ 90% of the 96 evaluation episodes.
#include <gtest/gtest.h>

#include <cstdio>
#include <filesystem>

#include "comm/comm.h"
#include "eval/plan/evaluate.h"
#include "eval/plan/oracle_model.h"
#include "model/encoder_pyramid.h"
#include "tests/test_util.h"

JWM_TEST_MPI_ENVIRONMENT()

using namespace jwm;

namespace {
// The reference's Wall DATA_STATS (environments.md table), the units the planner's actions are in.
NormStats wall_stats() {
  NormStats s;
  s.action_mean = {-0.005565f, 0.013198f}, s.action_std = {0.752333f, 0.746690f};
  s.proprio_mean = {31.89451f, 31.81402f}, s.proprio_std = {17.66352f, 17.27517f};
  return s;
}
std::string tmpdir(const char* name) {
  const auto p = std::filesystem::temp_directory_path() / fmt::format("jwm_{}_{}", name, getpid());
  std::filesystem::remove_all(p);
  return p.string();
}
}  // namespace

TEST(Oracle, EpisodeSeedIsTheReferenceRankZeroFormula) {
  // (s² + ep·s) mod (2³² − 2), s = meta.seed = 1 → 1 + ep
  EXPECT_EQ(eval_episode_seed(1, 0), 1u);
  EXPECT_EQ(eval_episode_seed(1, 95), 96u);
  EXPECT_EQ(eval_episode_seed(7, 3), 49u + 21u);
  EXPECT_EQ(eval_episode_seed(100000, 5), uint32_t((100000ull * 100000ull + 500000ull) % 4294967294ull));
}

TEST(Oracle, CemSolvesWallAtThePaperBudget) {
  const NormStats st = wall_stats();
  auto wm = oracle_model_make("wall", pyramid_encoder_make(PyramidConfig{}), st, 5, -1);
  EvalConfig c = eval_config_defaults("wall");  // N 300, K 10, J 30, H 6, m 6, 30 steps, L2, α 0.1, 96 episodes
  ASSERT_EQ(c.episodes, 96);
  ASSERT_EQ(c.planner.samples, 300);
  ASSERT_EQ(c.planner.iterations, 30);
  Comm comm;
  EvalRunOptions o;
  o.out_dir = tmpdir("oracle_wall");
  o.model = wm->describe();
  const EvalSummary s = eval_run(comm, c, *wm, st, o);
  std::printf("oracle Wall CEM: success %.3f ± %.3f over %lld episodes, mean end distance %.2f px, %.2f s plan/episode\n",
              s.success, s.success_se, (long long)s.episodes, s.end_dist, s.plan_seconds);
  EXPECT_EQ(s.episodes, 96);
  EXPECT_GE(s.success, 0.90);
  // the table agrees with the records, and the records with the environment's rule
  const auto recs = eval_read_records(o.out_dir);
  ASSERT_EQ(recs.size(), 96u);
  int wins = 0;
  for (const auto& r : recs) {
    EXPECT_EQ(r.success, r.final_dist < 4.5) << r.episode;
    EXPECT_EQ(r.costs.size(), 1u);  // one plan per 30-step episode (H = m = 6, f = 5)
    wins += r.success;
    // start and goal lie in opposite rooms
    EXPECT_TRUE((r.init_state[0] < 32) != (r.goal_state[0] < 32)) << r.episode;
  }
  EXPECT_DOUBLE_EQ(s.success, wins / 96.0);
  std::filesystem::remove_all(o.out_dir);
}

TEST(Oracle, InterruptedEvaluationResumesToTheSameTable) {
  const NormStats st = wall_stats();
  auto wm = oracle_model_make("wall", pyramid_encoder_make(PyramidConfig{}), st, 5, -1);
  EvalConfig c = eval_config_defaults("wall");
  c.episodes = 6, c.planner.samples = 40, c.planner.elites = 5, c.planner.iterations = 4;
  Comm comm;
  EvalRunOptions full, part;
  full.out_dir = tmpdir("oracle_full"), part.out_dir = tmpdir("oracle_part");
  full.model = part.model = wm->describe();
  const EvalSummary a = eval_run(comm, c, *wm, st, full);
  part.stop_after = 2;
  const EvalSummary p = eval_run(comm, c, *wm, st, part);
  EXPECT_EQ(p.episodes, 2);
  // tear the last record as a kill during the write would
  const auto f = std::filesystem::path(part.out_dir) / "episodes.r0000.jsonl";
  std::FILE* h = std::fopen(f.c_str(), "ab");
  std::fputs("{\"episode\": 5, \"seed\"", h);
  std::fclose(h);
  part.stop_after = -1;
  const EvalSummary b = eval_run(comm, c, *wm, st, part);
  EXPECT_EQ(b.episodes, 6);
  EXPECT_EQ(a.success, b.success);
  EXPECT_EQ(a.end_dist, b.end_dist);
  const auto ra = eval_read_records(full.out_dir), rb = eval_read_records(part.out_dir);
  ASSERT_EQ(ra.size(), rb.size());
  for (std::size_t i = 0; i < ra.size(); ++i) {
    EXPECT_EQ(ra[i].final_state, rb[i].final_state);
    EXPECT_EQ(ra[i].costs, rb[i].costs);
  }
  // a different config may not resume into the same directory
  c.planner.iterations = 5;
  EXPECT_NE(test::error_of([&] { eval_run(comm, c, *wm, st, part); }).find("another evaluation"), std::string::npos);
  std::filesystem::remove_all(full.out_dir);
  std::filesystem::remove_all(part.out_dir);
}
