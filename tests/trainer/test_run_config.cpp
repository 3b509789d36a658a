// test_run_config.cpp — the typed run config: defaults = paper Wall run, unknown keys named with the closest
// valid key, --set overrides through the same checks, JSON round trip, hash.
#include <gtest/gtest.h>

#include "tests/test_util.h"
#include "trainer/run_config.h"

using namespace jwm;
using jwm::test::error_of;

namespace {

const char* kMin = "predictor: {variant: adaln, frames: 4}\n";

RunConfig parse(const std::string& y) { return run_config_from_yaml(YAML::Load(y), "run.yaml"); }

TEST(RunConfig, DefaultsAreThePaperWallRun) {
  const RunConfig c = parse(kMin);
  EXPECT_EQ(c.optim.lr, 5e-4);
  EXPECT_EQ(c.optim.weight_decay, 1e-7);
  EXPECT_EQ(c.optim.final_weight_decay, 1e-6);
  EXPECT_EQ(c.optim.clip_grad, 1.0);
  EXPECT_EQ(c.optim.global_batch, 128);
  EXPECT_EQ(c.training.rollout_steps, 2);
  EXPECT_EQ(c.training.rollout_window, 3);
  EXPECT_EQ(c.data.train.frames, 4);  // = predictor.frames
  EXPECT_EQ(c.data.train.frameskip, 5);
  EXPECT_EQ(c.training.val_every, 200);
  // the LR schedule: start = ref = final, no warmup (a constant LR, as every paper sim config)
  EXPECT_EQ(c.optim.start_lr, 5e-4);
  EXPECT_EQ(c.optim.final_lr, 5e-4);
  EXPECT_EQ(c.optim.warmup, 0);
}

TEST(RunConfig, LrScheduleKeysFollowLrUnlessSetAndAreChecked) {
  const RunConfig c = parse(std::string(kMin) + "optimization: {lr: 2.0e-4, final_lr: 1.0e-6, epochs: 10}\n");
  EXPECT_EQ(c.optim.start_lr, 2e-4);  // unset: = lr
  EXPECT_EQ(c.optim.final_lr, 1e-6);
  const RunConfig z = parse(std::string(kMin) + "optimization: {final_lr: 0, start_lr: 0, warmup: 1.5}\n");
  EXPECT_EQ(z.optim.final_lr, 0);  // decay to zero is allowed
  EXPECT_EQ(z.optim.warmup, 1.5);
  EXPECT_NE(error_of([] { parse(std::string(kMin) + "optimization: {final_lr: -1.0e-6}\n"); })
                .find("'optimization.final_lr' = -1e-06: expected a finite value ≥ 0"),
            std::string::npos);
  // NaN is the "unset" marker inside, so an explicit one must not pass as unset
  EXPECT_NE(error_of([] { parse(std::string(kMin) + "optimization: {start_lr: .nan}\n"); })
                .find("key 'optimization.start_lr' = .nan: expected a finite number"),
            std::string::npos);
  EXPECT_NE(error_of([] { parse(std::string(kMin) + "optimization: {warmup: 10, epochs: 10}\n"); })
                .find("'optimization.warmup' = 10: expected epochs in [0, optimization.epochs = 10)"),
            std::string::npos);
  // the resolved values travel with the run (config.json), so a resume uses the same schedule
  const RunConfig back = run_config_from_json(run_config_to_json(c), "config.json");
  EXPECT_EQ(back.optim.start_lr, 2e-4);
  EXPECT_EQ(back.optim.final_lr, 1e-6);
}

TEST(RunConfig, UnknownKeysNameTheClosestValidOne) {
  EXPECT_NE(error_of([] { parse(std::string(kMin) + "optimization: {learning_rate: 1}\n"); })
                .find("run.yaml: unknown key 'optimization.learning_rate'"),
            std::string::npos);
  EXPECT_NE(error_of([] { parse(std::string(kMin) + "training: {rollout_step: 2}\n"); })
                .find("closest valid key: 'training.rollout_steps'"),
            std::string::npos);
  EXPECT_NE(error_of([] { parse(std::string(kMin) + "trainig: {}\n"); }).find("closest valid section: 'training'"),
            std::string::npos);
  EXPECT_NE(error_of([] { parse("predictor: {variant: adaln, dpeth: 2}\n"); }).find("closest valid key: 'depth'"),
            std::string::npos);
  // keys that are not plain strings, as a section and inside one (found by tests/fuzz)
  EXPECT_NE(error_of([] { parse(std::string(kMin) + "[training]: {}\n"); }).find("expected a plain string key"),
            std::string::npos);
  EXPECT_NE(error_of([] { parse(std::string(kMin) + "training: {? [seed] : 1}\n"); })
                .find("run.yaml: training: key '[seed]': expected a plain string key"),
            std::string::npos);
}

TEST(RunConfig, BadValuesNameKeyAndExpectation) {
  EXPECT_NE(error_of([] { parse(std::string(kMin) + "optimization: {lr: -1}\n"); }).find("'optimization.lr' = -1"),
            std::string::npos);
  EXPECT_NE(error_of([] { parse(std::string(kMin) + "optimization: {lr: .nan}\n"); }).find("finite"),
            std::string::npos);
  EXPECT_NE(error_of([] { parse(std::string(kMin) + "training: {rollout_steps: 4}\n"); }).find("1..data.frames−1 (3)"),
            std::string::npos);
  EXPECT_NE(error_of([] { parse(std::string(kMin) + "optimization: {global_batch: 2.5}\n"); }).find("expected an integer"),
            std::string::npos);
  EXPECT_NE(error_of([] { parse(std::string(kMin) + "data: {frames: 5}\n"); }).find("'data.frames' = 5"),
            std::string::npos);
  EXPECT_NE(error_of([] { parse(std::string(kMin) + "training: {precision: fp16}\n"); }).find("fp32 or bf16"),
            std::string::npos);
  EXPECT_NE(error_of([] { parse("data: {}\n"); }).find("missing section 'predictor'"), std::string::npos);
}

TEST(RunConfig, SetOverridesGoThroughTheSameChecks) {
  const std::string path = ::testing::TempDir() + "/run_config_test.yaml";
  {
    FILE* f = std::fopen(path.c_str(), "w");
    std::fputs(kMin, f);
    std::fclose(f);
  }
  const RunConfig c = run_config_load(path, {"optimization.lr=1e-3", "training.rollout_steps=1", "predictor.depth=2"});
  EXPECT_EQ(c.optim.lr, 1e-3);
  EXPECT_EQ(c.training.rollout_steps, 1);
  EXPECT_EQ(c.predictor.depth, 2);
  EXPECT_NE(error_of([&] { run_config_load(path, {"optimization.lrr=1"}); }).find("closest valid key: 'optimization.lr'"),
            std::string::npos);
  EXPECT_NE(error_of([&] { run_config_load(path, {"lr=1"}); }).find("expected section.key=value"), std::string::npos);
  EXPECT_NE(error_of([&] { run_config_load(path + ".missing"); }).find("cannot open config file"), std::string::npos);
}

TEST(RunConfig, RolloutPrefixesRandomFirstOrAll) {
  for (const char* v : {"random", "first", "all"})
    EXPECT_EQ(parse(std::string(kMin) + "training: {rollout_prefixes: " + v + "}\n").training.rollout_prefixes, v);
  const std::string e = error_of([&] { parse(std::string(kMin) + "training: {rollout_prefixes: every}\n"); });
  EXPECT_NE(e.find("training.rollout_prefixes"), std::string::npos) << e;
  EXPECT_NE(e.find("random, first or all"), std::string::npos) << e;
}

TEST(RunConfig, JsonRoundTripAndHash) {
  RunConfig c = parse(std::string(kMin) + "data: {cache: /x/c.h5, mode: droid_random, shuffle: false}\n"
                                          "training: {seed: 7, rollout_prefixes: first}\n");
  const auto j = run_config_to_json(c);
  const RunConfig d = run_config_from_json(j, "config.json");
  EXPECT_EQ(run_config_to_json(d), j);
  EXPECT_EQ(d.data.mode, SliceMode::droid_random);
  EXPECT_EQ(d.cache, "/x/c.h5");
  EXPECT_EQ(run_config_hash(c), run_config_hash(d));
  c.optim.lr *= 2;
  EXPECT_NE(run_config_hash(c), run_config_hash(d));
}

}  // namespace
