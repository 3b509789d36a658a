// test_eval_ranks.cpp — the evaluation-rank options of `jwm train`: K's range, the eval section's defaults (the
// cache's task, 8 episodes), its checks (unknown key, a W^p wider than the training window, a cache of no
// evaluation task), and that the run config ignores the section (same config and hash with or without it).
// The MPI protocol itself runs end to end in tests/cli/test_train_eval_ranks.sh.
#include <gtest/gtest.h>

#include "tests/test_util.h"
#include "trainer/eval_ranks.h"
#include "trainer/run_config.h"

using namespace jwm;
using jwm::test::error_of;

namespace {

RunConfig parse(const std::string& y) { return run_config_from_yaml(YAML::Load(y), "run.yaml"); }
const char* kMin = "predictor: {variant: adaln, frames: 4}\n";

TEST(EvalRanks, RankCountRange) {
  EXPECT_NO_THROW(eval_ranks_check(0, 1));
  EXPECT_NO_THROW(eval_ranks_check(2, 3));
  EXPECT_NE(error_of([] { eval_ranks_check(3, 3); }).find("--eval-ranks 3: expected 0..2 (fewer than the job's 3 rank(s)"),
            std::string::npos);
  EXPECT_NE(error_of([] { eval_ranks_check(-1, 2); }).find("--eval-ranks -1: expected 0..1"), std::string::npos);
  EXPECT_NE(error_of([] { eval_ranks_check(1, 1); }).find("expected 0..0"), std::string::npos);
}

TEST(EvalRanks, ConfigDefaultsToTheCacheTaskAndEightEpisodes) {
  const RunConfig rc = parse(kMin);
  const EvalConfig w = eval_ranks_config(YAML::Node(), "wall", rc, "run.yaml");
  EXPECT_EQ(w.env, "wall");
  EXPECT_EQ(w.episodes, 8);
  EXPECT_EQ(w.planner.samples, eval_config_defaults("wall").planner.samples);  // otherwise the paper's defaults
  const EvalConfig t = eval_ranks_config(YAML::Load("{episodes: 3}"), "tabletop", rc, "run.yaml");
  EXPECT_EQ(t.env, "tabletop-reach");
  EXPECT_EQ(t.episodes, 3);
  const EvalConfig p = eval_ranks_config(YAML::Load("{env: pointmaze, samples: 20}"), "wall", rc, "run.yaml");
  EXPECT_EQ(p.env, "pointmaze");  // an explicit env wins over the cache's
  EXPECT_EQ(p.planner.samples, 20);
}

TEST(EvalRanks, ConfigErrorsNameTheKey) {
  const RunConfig rc = parse(kMin);  // data.frames = 4: W = 3
  EXPECT_NE(error_of([&] { eval_ranks_config(YAML::Load("{window: 4}"), "wall", rc, "run.yaml"); })
                .find("run.yaml: eval.window = 4: expected 1..3 (the training slices have data.frames = 4 frames)"),
            std::string::npos);
  EXPECT_NO_THROW(eval_ranks_config(YAML::Load("{window: 3}"), "wall", rc, "run.yaml"));
  EXPECT_NE(error_of([&] { eval_ranks_config(YAML::Load("{planer: cem}"), "wall", rc, "run.yaml"); })
                .find("run.yaml: eval: unknown key 'planer'"),
            std::string::npos);
  EXPECT_NE(error_of([&] { eval_ranks_config(YAML::Load("{planer: cem}"), "wall", rc, "run.yaml"); })
                .find("closest valid key: 'planner'"),
            std::string::npos);
  EXPECT_NE(error_of([&] { eval_ranks_config(YAML::Load("{[window]: 2}"), "wall", rc, "run.yaml"); })
                .find("expected a plain string key"),
            std::string::npos);
  EXPECT_NE(error_of([&] { eval_ranks_config(YAML::Load("{env: [wall]}"), "wall", rc, "run.yaml"); })
                .find("key 'env'"),
            std::string::npos);
  EXPECT_NE(error_of([&] { eval_ranks_config(YAML::Node(), "droid", rc, "run.yaml"); })
                .find("eval.env not given and the cache's environment 'droid' is not an evaluation task"),
            std::string::npos);
  EXPECT_NE(error_of([&] { eval_ranks_config(YAML::Load("[1, 2]"), "wall", rc, "run.yaml"); }).find("expected a mapping"),
            std::string::npos);
}

TEST(EvalRanks, RunConfigIgnoresTheEvalSection) {
  const RunConfig a = parse(kMin), b = parse(std::string(kMin) + "eval: {env: wall, episodes: 4}\n");
  EXPECT_EQ(run_config_hash(a), run_config_hash(b));
  EXPECT_FALSE(run_config_to_json(b).contains("eval"));
}

}  // namespace
