// test_train_checkpoint.cpp — a training checkpoint's optimizer and loop state are protected by checksums.json
// like its weights: a flipped byte in optim.safetensors, an edited trainer_state.json, a NaN in the AdamW
// moments and a checksums.json that leaves the trainer's files out are each refused in one line naming the file;
// without checksums.json the checkpoint is refused unless Unverified::trust (--trust-unverified).
#include <gtest/gtest.h>
#include <unistd.h>

#include <cmath>
#include <filesystem>
#include <fstream>
#include <nlohmann/json.hpp>

#include "data/checkpoint.h"
#include "model/safetensors.h"
#include "tests/test_util.h"
#include "trainer/train_checkpoint.h"

using namespace jwm;
namespace fs = std::filesystem;

namespace {

struct Fixture {
  std::string run;
  PredictorWeights<float> w;
  ModelCheckpointMeta meta;
  AdamWState opt;
  TrainerState st;
  std::string dir;  // the written checkpoint
  Fixture() {
    run = (fs::temp_directory_path() / ("jwm_test_train_checkpoint_" + std::to_string(::getpid()))).string();
    fs::remove_all(run);
    PredictorConfig c;
    c.encoder_dim = 8, c.embed_dim = 16, c.depth = 1, c.heads = 2, c.frames = 3, c.grid_h = 1, c.grid_w = 2;
    c.action_dim = 2, c.action_embed_dim = 4, c.proprio_dim = 2, c.proprio_embed_dim = 4;
    predictor_config_finalize(c);
    w = predictor_weights_make<float>(c, false, 5);
    meta.encoder.name = "pyramid", meta.encoder.weights_hash = "builtin:test", meta.encoder.resolution = 64;
    meta.encoder.grid_h = 1, meta.encoder.grid_w = 2, meta.encoder.width = 8;
    meta.stats.action_mean = {0.f, 0.f}, meta.stats.action_std = {1.f, 1.f};
    meta.stats.proprio_mean = {0.f, 0.f}, meta.stats.proprio_std = {1.f, 1.f};
    meta.train_frames = 3, meta.epoch = 1, meta.step = 4;
    opt.m = test::rnd(std::size_t(w.table.total), 1), opt.v.assign(std::size_t(w.table.total), 0.25f), opt.step = 4;
    st.global_step = 4, st.epoch = 1, st.step_in_epoch = 0, st.config_hash = "cfg", st.table_hash = param_table_hash(w.table);
    dir = train_checkpoint_write(run, "epoch-0001", w, meta, opt, st);
  }
  ~Fixture() { fs::remove_all(run); }
  // optim.safetensors rewritten with moment i set to x (shape and metadata as the trainer writes them)
  void set_moment(std::size_t i, float x) {
    std::vector<float> m = opt.m;
    m[i] = x;
    const int64_t n = int64_t(m.size()), bytes = n * int64_t(sizeof(float));
    safetensors_write(dir + "/optim.safetensors",
                      {{"adamw.exp_avg", "F32", {n}, m.data(), bytes}, {"adamw.exp_avg_sq", "F32", {n}, opt.v.data(), bytes}},
                      {{"jwm.adamw_step", "4"}, {"jwm.table_hash", param_table_hash(w.table)}});
  }
};

void flip_last_byte(const std::string& p) {
  std::fstream f(p, std::ios::in | std::ios::out | std::ios::binary);
  f.seekg(-1, std::ios::end);
  char b = 0;
  f.read(&b, 1);
  b ^= 1;
  f.seekp(-1, std::ios::end);
  f.write(&b, 1);
}

void expect_refused(const std::function<void()>& f, const std::string& want) {
  const std::string e = test::error_of(f);
  EXPECT_NE(e.find(want), std::string::npos) << "expected '" << want << "' in: " << e;
  EXPECT_EQ(e.find('\n'), std::string::npos) << e;
}

}  // namespace

TEST(TrainCheckpoint, RoundTripIsCoveredByChecksums) {
  Fixture fx;
  const TrainCheckpoint ck = train_checkpoint_read(fx.run + "/checkpoints/latest");
  EXPECT_EQ(ck.opt.m, fx.opt.m);
  EXPECT_EQ(ck.opt.v, fx.opt.v);
  EXPECT_EQ(ck.state.global_step, 4);
  // the writer lists the trainer's files (leaving them out was a mutation the suite did not see)
  std::ifstream in(fx.dir + "/checksums.json");
  const auto j = nlohmann::json::parse(in);
  for (const char* f : {"model.safetensors", "norm_stats.json", "model.json", "optim.safetensors", "trainer_state.json"})
    EXPECT_TRUE(j.at("files").contains(f)) << f;
}

TEST(TrainCheckpoint, DamagedOptimizerOrTrainerStateIsRefused) {
  {
    Fixture fx;
    flip_last_byte(fx.dir + "/optim.safetensors");  // a low mantissa bit of the last v: finite, plausible
    expect_refused([&] { train_checkpoint_read(fx.dir); }, "optim.safetensors: damaged");
  }
  {
    Fixture fx;
    std::string s;
    {
      std::ifstream in(fx.dir + "/trainer_state.json");
      s.assign(std::istreambuf_iterator<char>(in), {});
    }
    const auto at = s.find("\"global_step\": 4");
    ASSERT_NE(at, std::string::npos) << s;
    s[at + 15] = '3';  // same length: only the digest can tell
    std::ofstream(fx.dir + "/trainer_state.json") << s;
    expect_refused([&] { train_checkpoint_read(fx.dir); }, "trainer_state.json: damaged");
  }
  {
    Fixture fx;
    fx.set_moment(3, NAN);
    expect_refused([&] { train_checkpoint_read(fx.dir); }, "optim.safetensors: damaged");
    checkpoint_checksums_write(fx.dir);  // even with checksums made to match, a NaN moment never resumes
    expect_refused([&] { train_checkpoint_read(fx.dir); }, "AdamW moment 3 is not finite");
  }
}

TEST(TrainCheckpoint, ChecksumsMustCoverTheTrainerFiles) {
  for (const char* n : {"optim.safetensors", "trainer_state.json"}) {
    const std::string name = n;
    Fixture fx;
    nlohmann::json j;
    {
      std::ifstream in(fx.dir + "/checksums.json");
      j = nlohmann::json::parse(in);
    }
    j["files"].erase(name);
    std::ofstream(fx.dir + "/checksums.json") << j.dump();
    expect_refused([&] { train_checkpoint_read(fx.dir); }, "checksums.json: does not list " + name);
  }
}

TEST(TrainCheckpoint, WithoutChecksumsOnlyAnExplicitTrustReads) {
  Fixture fx;
  fs::remove(fx.dir + "/checksums.json");
  expect_refused([&] { train_checkpoint_read(fx.dir); }, "checksums.json: missing");
  EXPECT_EQ(train_checkpoint_read(fx.dir, Unverified::trust).opt.m, fx.opt.m);
  // trusted, the reader's own checks still run: a NaN moment is refused
  fx.set_moment(0, NAN);
  expect_refused([&] { train_checkpoint_read(fx.dir, Unverified::trust); }, "AdamW moment 0 is not finite");
}
