// test_checkpoint.cpp — the model part of a checkpoint directory: round trip and every validation on read.
#include <gtest/gtest.h>
#include <unistd.h>

#include <cmath>
#include <filesystem>
#include <fstream>

#include "base/sha256.h"
#include "data/checkpoint.h"
#include "model/predictor_io.h"
#include "tests/test_util.h"

using namespace jwm;
namespace fs = std::filesystem;

namespace {
PredictorConfig small() {
  PredictorConfig c;
  c.encoder_dim = 12, c.embed_dim = 16, c.depth = 1, c.heads = 2, c.frames = 4, c.grid_h = 2, c.grid_w = 2;
  c.action_dim = 4, c.action_embed_dim = 4, c.proprio_dim = 2, c.proprio_embed_dim = 4;
  predictor_config_finalize(c);
  return c;
}
ModelCheckpointMeta meta_for(const PredictorConfig& c) {
  ModelCheckpointMeta m;
  m.encoder.name = "pyramid";
  m.encoder.weights_hash = "builtin:test";
  m.encoder.resolution = 64;
  m.encoder.grid_h = int(c.grid_h), m.encoder.grid_w = int(c.grid_w), m.encoder.width = int(c.encoder_dim);
  m.encoder.mean[1] = 0.5f, m.encoder.std[2] = 0.25f;
  m.stats.action_mean = {0.1f, -0.2f}, m.stats.action_std = {1.5f, 2.0f};  // A_env = 2, frameskip 2 → A = 4
  m.stats.proprio_mean = {3.0f, 4.0f}, m.stats.proprio_std = {0.5f, 0.25f};
  m.frameskip = 2, m.train_frames = 4, m.epoch = 3, m.step = 120;
  m.run_config = {{"training", {{"epochs", 10}}}};
  return m;
}
struct Dir {
  std::string path;
  Dir() {
    path = (fs::temp_directory_path() / ("jwm_test_checkpoint_" + std::to_string(::getpid()))).string();
    fs::remove_all(path);
    fs::create_directories(path);
  }
  ~Dir() { fs::remove_all(path); }
};
void edit_json(const std::string& p, const std::function<void(nlohmann::json&)>& f) {
  nlohmann::json j;
  {
    std::ifstream in(p);
    j = nlohmann::json::parse(in);
  }
  f(j);
  std::ofstream(p) << j.dump();
}
}  // namespace

TEST(Checkpoint, RoundTrip) {
  Dir d;
  const auto c = small();
  auto w = predictor_weights_make<float>(c, true, 11);
  const auto m = meta_for(c);
  model_checkpoint_write(d.path, w, m);
  const auto ck = model_checkpoint_read(d.path);
  EXPECT_EQ(predictor_config_to_json(ck.w.cfg), predictor_config_to_json(c));
  EXPECT_EQ(ck.w.params, w.params);
  EXPECT_TRUE(ck.w.grads.empty());
  EXPECT_EQ(ck.meta.encoder.describe(), m.encoder.describe());
  EXPECT_EQ(ck.meta.encoder.mean[1], 0.5f);
  EXPECT_EQ(ck.meta.stats.action_std, m.stats.action_std);
  EXPECT_EQ(ck.meta.stats.proprio_mean, m.stats.proprio_mean);
  EXPECT_EQ(ck.meta.frameskip, 2);
  EXPECT_EQ(ck.meta.train_frames, 4);
  EXPECT_EQ(ck.meta.epoch, 3);
  EXPECT_EQ(ck.meta.step, 120);
  EXPECT_EQ(ck.meta.run_config, m.run_config);
}

TEST(Checkpoint, RefusesNonFiniteWeightsOnWriteAndRead) {
  Dir d;
  const auto c = small();
  auto w = predictor_weights_make<float>(c, false, 11);
  const auto m = meta_for(c);
  w.params[5] = NAN;
  EXPECT_NE(test::error_of([&] { model_checkpoint_write(d.path, w, m); }).find("non-finite"), std::string::npos);
  w.params[5] = 0.f;
  model_checkpoint_write(d.path, w, m);
  // a file whose weights were corrupted to inf after writing is refused on read, naming the tensor
  w.params[std::size_t(w.table.at("predictor_norm.weight").offset)] = INFINITY;
  predictor_save(d.path + "/model.safetensors", w);
  fs::remove(d.path + "/checksums.json");  // (with it, the change is refused as damage: ChecksumsCatchAnyChange)
  const auto e = test::error_of([&] { model_checkpoint_read(d.path, Unverified::trust); });
  EXPECT_NE(e.find("predictor_norm.weight"), std::string::npos) << e;
  EXPECT_NE(e.find("non-finite"), std::string::npos) << e;
}

TEST(Checkpoint, ValidationErrorsNameFileAndKey) {
  const auto c = small();
  auto w = predictor_weights_make<float>(c, false, 11);
  auto expect_error = [&](const std::function<void(const std::string&)>& spoil, const std::string& needle) {
    Dir d;
    model_checkpoint_write(d.path, w, meta_for(c));
    spoil(d.path);
    fs::remove(d.path + "/checksums.json");  // the reader's own checks, as for checkpoints written before checksums
    const auto e = test::error_of([&] { model_checkpoint_read(d.path, Unverified::trust); });
    EXPECT_NE(e.find(needle), std::string::npos) << "expected '" << needle << "' in: " << e;
  };
  expect_error([](const std::string& p) { fs::remove(p + "/model.json"); }, "model.json: missing");
  expect_error([](const std::string& p) { fs::remove(p + "/norm_stats.json"); }, "norm_stats.json: missing");
  expect_error([](const std::string& p) { edit_json(p + "/model.json", [](auto& j) { j["version"] = 7; }); },
               "version 7");
  expect_error([](const std::string& p) { edit_json(p + "/model.json", [](auto& j) { j.erase("frameskip"); }); },
               "missing key 'frameskip'");
  expect_error([](const std::string& p) { edit_json(p + "/model.json", [](auto& j) { j["frameskip"] = 3; }); },
               "action_dim is 4");
  expect_error([](const std::string& p) { edit_json(p + "/model.json", [](auto& j) { j["train_frames"] = 9; }); },
               "train_frames = 9");
  expect_error([](const std::string& p) { edit_json(p + "/model.json", [](auto& j) { j["encoder"]["width"] = 99; }); },
               "predictor expects 2×2 × 12");
  expect_error([](const std::string& p) { std::ofstream(p + "/model.json") << "{ not json"; }, "cannot parse JSON");
  expect_error(
      [](const std::string& p) {
        edit_json(p + "/norm_stats.json", [](auto& j) { j["proprio_mean"] = {1.0}, j["proprio_std"] = {1.0}; });
      },
      "proprio_dim is 2");
  // the dimensions travel with the weights: a deeper model file is read as what it is
  {
    Dir d;
    model_checkpoint_write(d.path, w, meta_for(c));
    auto c2 = c;
    c2.depth = 2;
    predictor_config_finalize(c2);
    predictor_save(d.path + "/model.safetensors", predictor_weights_make<float>(c2, false, 1));
    checkpoint_checksums_write(d.path);
    EXPECT_EQ(model_checkpoint_read(d.path).w.cfg.depth, 2);
  }
  EXPECT_NE(test::error_of([] { model_checkpoint_read("/nonexistent/ckpt"); }).find("not a checkpoint directory"),
            std::string::npos);
}

TEST(Checkpoint, ChecksumsCatchAnyChange) {
  // a flipped low mantissa bit keeps every weight finite and every shape right: only the checksum can see it
  const auto c = small();
  const auto w = predictor_weights_make<float>(c, false, 11);
  auto spoiled = [&](const std::function<void(const std::string&)>& spoil) {
    Dir d;
    model_checkpoint_write(d.path, w, meta_for(c));
    EXPECT_TRUE(checkpoint_checksums_verify(d.path));
    spoil(d.path);
    return test::error_of([&] { model_checkpoint_read(d.path); });
  };
  std::string e = spoiled([](const std::string& p) {
    std::fstream f(p + "/model.safetensors", std::ios::in | std::ios::out | std::ios::binary);
    f.seekg(0, std::ios::end);
    const auto n = static_cast<std::streamoff>(f.tellg());
    f.seekg(n - 4);
    char b = 0;
    f.read(&b, 1);
    b ^= 1;
    f.seekp(n - 4);
    f.write(&b, 1);
  });
  EXPECT_NE(e.find("model.safetensors: damaged: its content does not match the digest in"), std::string::npos) << e;
  e = spoiled([](const std::string& p) { edit_json(p + "/model.json", [](auto& j) { j["step"] = 121; }); });
  EXPECT_NE(e.find("model.json: damaged"), std::string::npos) << e;
  e = spoiled([](const std::string& p) { fs::resize_file(p + "/norm_stats.json", 10); });
  EXPECT_NE(e.find("norm_stats.json: damaged: 10 bytes"), std::string::npos) << e;
  e = spoiled([](const std::string& p) { std::ofstream(p + "/checksums.json") << "{ nope"; });
  EXPECT_NE(e.find("checksums.json: malformed"), std::string::npos) << e;
}

TEST(Checkpoint, IntegrityCannotBeSwitchedOffByDeletingChecksums) {
  // issue 21 class 5: with checksums.json removed, a flipped low mantissa bit loaded silently (the reader ignored
  // checkpoint_checksums_verify's "absent", and this test required it). Now absence is refused, and only an
  // explicit Unverified::trust (--trust-unverified) reads the checkpoint, with its own checks.
  const auto c = small();
  const auto w = predictor_weights_make<float>(c, false, 11);
  Dir d;
  model_checkpoint_write(d.path, w, meta_for(c));
  fs::remove(d.path + "/checksums.json");
  EXPECT_FALSE(checkpoint_checksums_verify(d.path));
  const std::string e = test::error_of([&] { model_checkpoint_read(d.path); });
  EXPECT_NE(e.find(d.path + "/checksums.json: missing"), std::string::npos) << e;
  EXPECT_NE(e.find("--trust-unverified"), std::string::npos) << e;
  EXPECT_EQ(e.find('\n'), std::string::npos) << e;
  EXPECT_EQ(model_checkpoint_read(d.path, Unverified::trust).w.params, w.params);
  // a dangling checksums.json link is not "absent": it is named
  fs::create_symlink(d.path + "/nowhere", d.path + "/checksums.json");
  EXPECT_NE(test::error_of([&] { model_checkpoint_read(d.path, Unverified::trust); }).find("checksums.json: cannot open"),
            std::string::npos);
}

TEST(Checkpoint, ChecksumsMustListEveryFileTheReaderNeeds) {
  // a writer that leaves a file out of checksums.json has left it unprotected: refused, naming the file
  const auto c = small();
  const auto w = predictor_weights_make<float>(c, false, 11);
  for (const char* n : {"model.safetensors", "norm_stats.json", "model.json"}) {
    const std::string name = n;
    Dir d;
    model_checkpoint_write(d.path, w, meta_for(c));
    edit_json(d.path + "/checksums.json", [&](auto& j) { j["files"].erase(name); });
    const std::string e = test::error_of([&] { model_checkpoint_read(d.path); });
    EXPECT_NE(e.find("checksums.json: does not list " + name), std::string::npos) << e;
  }
  // files the caller requires beyond the model's (the trainer's optimizer and loop state)
  Dir d;
  model_checkpoint_write(d.path, w, meta_for(c));
  std::ofstream(d.path + "/optim.safetensors") << "late";  // written after checksums.json: not covered
  const std::string e = test::error_of([&] { model_checkpoint_read(d.path, Unverified::refuse, {"optim.safetensors"}); });
  EXPECT_NE(e.find("does not list optim.safetensors"), std::string::npos) << e;
  checkpoint_checksums_write(d.path);
  EXPECT_NO_THROW(model_checkpoint_read(d.path, Unverified::refuse, {"optim.safetensors"}));
}

TEST(Checkpoint, Sha256EntriesAsForeignConvertersWriteThem) {
  // tools/convert_official.py writes "sha256" (Python's hashlib) instead of jwm's digest64; both are verified
  const auto c = small();
  const auto w = predictor_weights_make<float>(c, false, 11);
  Dir d;
  model_checkpoint_write(d.path, w, meta_for(c));
  edit_json(d.path + "/checksums.json", [&](auto& j) {
    for (auto& [name, e] : j["files"].items()) {
      e.erase("digest64");
      e["sha256"] = sha256_file_hex(d.path + "/" + name);
    }
  });
  EXPECT_TRUE(checkpoint_checksums_verify(d.path));
  EXPECT_NO_THROW(model_checkpoint_read(d.path));
  // the same length, one digit changed: only the SHA-256 can see it
  std::string text;
  {
    std::ifstream in(d.path + "/model.json");
    text.assign(std::istreambuf_iterator<char>(in), {});
  }
  const auto at = text.find("\"step\": 120");
  ASSERT_NE(at, std::string::npos) << text;
  text[at + 10] = '1';
  std::ofstream(d.path + "/model.json") << text;
  std::string e = test::error_of([&] { model_checkpoint_read(d.path); });
  EXPECT_NE(e.find("model.json: damaged: its content does not match the digest"), std::string::npos) << e;
  edit_json(d.path + "/checksums.json", [&](auto& j) { j["files"]["model.json"].erase("sha256"); });
  e = test::error_of([&] { model_checkpoint_read(d.path); });
  EXPECT_NE(e.find("entry 'model.json': expected a 'digest64' or 'sha256' digest"), std::string::npos) << e;
}
