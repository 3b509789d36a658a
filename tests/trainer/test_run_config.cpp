// test_run_config.cpp — the typed run config: defaults = paper Wall run, unknown keys named with the closest
// valid key, --set overrides through the same checks, JSON round trip, hash.
#include <gtest/gtest.h>
#include <stdlib.h>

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
    EXPECT_STREQ(rollout_prefixes_name(
                     parse(std::string(kMin) + "training: {rollout_prefixes: " + v + "}\n").training.rollout_prefixes),
                 v);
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

TEST(RunConfig, EpochsErrorsNameEpochs) {
  // warmup's range is stated in epochs: epochs 0 or -1 was reported as a bad optimization.warmup
  for (const char* e : {"0", "-1"}) {
    const std::string err = error_of([&] { parse(std::string(kMin) + "optimization: {epochs: " + e + "}\n"); });
    EXPECT_NE(err.find(std::string("key 'optimization.epochs' = ") + e + ": expected 1..10^6"), std::string::npos) << err;
    EXPECT_EQ(err.find("warmup"), std::string::npos) << err;
  }
  const std::string oct = error_of([] { parse(std::string(kMin) + "optimization: {epochs: 010}\n"); });
  EXPECT_NE(oct.find("key 'optimization.epochs' = '010': expected an integer without leading zeros"),
            std::string::npos)
      << oct;
  const std::string dup = error_of([] { parse(std::string(kMin) + "optimization: {epochs: 3, epochs: 4}\n"); });
  EXPECT_NE(dup.find("key 'optimization.epochs' is given twice"), std::string::npos) << dup;
}

TEST(RunConfig, StringEnumsAreTypedAtLoad) {
  const RunConfig c = parse(std::string(kMin) +
                            "training: {precision: bf16, reduce_progress: thread, rollout_prefixes: first}\n"
                            "data: {mode: droid_random}\n");
  EXPECT_EQ(c.training.precision, Precision::bf16);
  EXPECT_EQ(c.training.reduce_progress, ReduceProgress::thread);
  EXPECT_EQ(c.training.rollout_prefixes, RolloutPrefixes::first);
  EXPECT_EQ(c.data.mode, SliceMode::droid_random);
  const auto j = run_config_to_json(c);  // written back by name, as config.json always held them
  EXPECT_EQ(j["training"]["precision"], "bf16");
  EXPECT_EQ(j["training"]["reduce_progress"], "thread");
  EXPECT_EQ(j["training"]["rollout_prefixes"], "first");
  EXPECT_EQ(j["data"]["mode"], "droid_random");
  EXPECT_NE(error_of([] { parse(std::string(kMin) + "training: {reduce_progress: threads}\n"); })
                .find("key 'training.reduce_progress' = 'threads': expected calls or thread"),
            std::string::npos);
  EXPECT_NE(error_of([] { parse(std::string(kMin) + "training: {rollout_prefixes: last}\n"); })
                .find("key 'training.rollout_prefixes' = 'last': expected random, first or all"),
            std::string::npos);
}

TEST(RunConfig, MemoryBeyondTheBudgetNamesTheKeyAndTheBytes) {
  // Each of these in-range sizes ended in a bare `jwm: error: std::bad_alloc` after setup (23 GiB machine). A stated
  // budget of 16 GiB makes the test the same on every machine (the default is the machine's physical memory).
  setenv("JWM_MEMORY_BUDGET_MB", "16384", 1);
  const std::string cpu = std::string("predictor: {encoder_dim: 12, embed_dim: 48, depth: 3, heads: 4, frames: 4, "
                                      "grid_h: 2, grid_w: 2, proprio_embed_dim: 16}\n");
  auto check = [&](const std::string& extra) {
    return error_of([&] { run_config_memory_check(parse(cpu + extra), 1); });
  };
  EXPECT_EQ(check(""), "");  // the cpu config fits
  const std::string b = check("optimization: {global_batch: 1048576}\n");
  EXPECT_NE(b.find("optimization.global_batch = 1048576 (1048576 per rank): training activations: needs"),
            std::string::npos)
      << b;
  EXPECT_NE(b.find("GiB), more than the memory budget of"), std::string::npos) << b;
  EXPECT_EQ(error_of([&] { run_config_memory_check(parse(cpu + "optimization: {global_batch: 1024}\n"), 1024); }), "")
      << "1 sample per rank on 1024 ranks fits";
  EXPECT_NE(check("training: {val_batch: 1048576}\n").find("training.val_batch = 1048576: validation activations: needs"),
            std::string::npos)
      << check("training: {val_batch: 1048576}\n");
  const std::string wide = error_of([&] {
    run_config_memory_check(parse("predictor: {embed_dim: 1000000, heads: 1, proprio: none, frames: 4}\n"), 1);
  });
  EXPECT_NE(wide.find("predictor parameters (variant=adaln E=384 P=1000000 D=1000000 depth=6"), std::string::npos)
      << wide;
  const std::string deep = error_of([&] {
    run_config_memory_check(parse("predictor: {embed_dim: 4096, heads: 16, depth: 100000, frames: 4}\n"), 1);
  });
  EXPECT_NE(deep.find("predictor parameters ("), std::string::npos) << deep;
  EXPECT_NE(deep.find("depth=100000"), std::string::npos) << deep;
  const std::string mlp = error_of([&] {
    run_config_memory_check(parse("predictor: {embed_dim: 4096, heads: 16, mlp_hidden: 16777216, frames: 4}\n"), 1);
  });
  EXPECT_NE(mlp.find("F=16777216"), std::string::npos) << mlp;
  EXPECT_NE(mlp.find("more than the memory budget of 1.718e+10 bytes (JWM_MEMORY_BUDGET_MB"), std::string::npos) << mlp;
  unsetenv("JWM_MEMORY_BUDGET_MB");
}
