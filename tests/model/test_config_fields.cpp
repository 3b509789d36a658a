// test_config_fields.cpp — the one config schema style (model/config_fields.h): strict integers, enums parsed
// once into their types, duplicate keys refused, alias bombs refused within a second (issue 21 class 7).
#include <gtest/gtest.h>
#include <unistd.h>

#include <chrono>
#include <fstream>

#include "model/config.h"
#include "model/config_fields.h"
#include "tests/test_util.h"

using namespace jwm;
using jwm::test::error_of;

namespace {

struct Demo {
  int64_t epochs = 1;
  double lr = 0.5;
  ProprioMode proprio = ProprioMode::feature;
};

const char* proprio_text(ProprioMode p) {
  return p == ProprioMode::none ? "none" : p == ProprioMode::feature ? "feature" : "token";
}

std::vector<ConfigField> demo_fields(Demo& d) {
  return {{"optimization", "epochs", &d.epochs},
          {"optimization", "lr", &d.lr},
          {"optimization", "proprio",
           config_choice(&d.proprio, {ProprioMode::none, ProprioMode::feature, ProprioMode::token}, proprio_text)}};
}

std::string read_error(const std::string& yaml) {
  return error_of([&] {
    Demo d;
    config_fields_read(demo_fields(d), YAML::Load(yaml), "optimization", "run.yaml");
  });
}

std::string write_temp(const std::string& text) {
  char path[] = "/tmp/jwm_config_fields_XXXXXX.yaml";
  const int fd = mkstemps(path, 5);
  EXPECT_GE(fd, 0);
  close(fd);
  std::ofstream(path) << text;
  return path;
}

TEST(ConfigFields, IntegersAreDecimalWithoutLeadingZeros) {
  Demo d;
  config_fields_read(demo_fields(d), YAML::Load("{epochs: 10}"), "optimization", "run.yaml");
  EXPECT_EQ(d.epochs, 10);
  // yaml-cpp reads 010 as octal 8; YAML 1.2 reads it as 10: refused rather than guessed
  const std::string e = read_error("{epochs: 010}");
  EXPECT_NE(e.find("run.yaml: key 'optimization.epochs' = '010': expected an integer without leading zeros"),
            std::string::npos)
      << e;
  for (const char* bad : {"{epochs: 0x10}", "{epochs: 1e3}", "{epochs: 2.5}", "{epochs: 0o10}", "{epochs: '1 0'}"})
    EXPECT_NE(read_error(bad).find("expected an integer"), std::string::npos) << bad << ": " << read_error(bad);
  // only zeros (and a sign): one line suggesting 0, not a std::out_of_range from the message (found by fuzz_model_config)
  for (const char* zeros : {"{epochs: 00}", "{epochs: -00}", "{epochs: +000}"}) {
    const std::string z = read_error(zeros);
    EXPECT_NE(z.find("without leading zeros"), std::string::npos) << zeros << ": " << z;
    EXPECT_NE(z.find("write 0 or 0o0"), std::string::npos) << zeros << ": " << z;
  }
  EXPECT_NE(read_error("{epochs: -012}").find("write -12 or -0o12"), std::string::npos) << read_error("{epochs: -012}");
  config_fields_read(demo_fields(d), YAML::Load("{epochs: 0}"), "optimization", "run.yaml");  // 0 itself is decimal
  EXPECT_EQ(d.epochs, 0);
  config_fields_read(demo_fields(d), YAML::Load("{epochs: -7}"), "optimization", "run.yaml");
  EXPECT_EQ(d.epochs, -7);
}

TEST(ConfigFields, EnumsParseOnceIntoTheirType) {
  Demo d;
  config_fields_read(demo_fields(d), YAML::Load("{proprio: token}"), "optimization", "run.yaml");
  EXPECT_EQ(d.proprio, ProprioMode::token);
  EXPECT_EQ(config_fields_to_json(demo_fields(d))["optimization"]["proprio"], "token");
  EXPECT_NE(read_error("{proprio: tokens}").find("key 'optimization.proprio' = 'tokens': expected none, feature or token"),
            std::string::npos)
      << read_error("{proprio: tokens}");
}

TEST(ConfigFields, DuplicateKeysAreRefused) {
  // yaml-cpp keeps both entries of a mapping and the last one won
  const std::string e = read_error("{epochs: 3, lr: 0.1, epochs: 5}");
  EXPECT_NE(e.find("run.yaml: key 'optimization.epochs' is given twice"), std::string::npos) << e;
  // ... in every config file jwm loads, at any depth, before a section is parsed
  const std::string path = write_temp("predictor:\n  depth: 2\n  heads: 4\n  depth: 3\n");
  const std::string f = error_of([&] { config_load_yaml(path); });
  EXPECT_NE(f.find(path + ": key 'depth' is given twice in one mapping"), std::string::npos) << f;
  const std::string p2 = write_temp("predictor: {depth: 2}\noptimization: {epochs: 1}\npredictor: {depth: 3}\n");
  EXPECT_NE(error_of([&] { config_load_yaml(p2); }).find("key 'predictor' is given twice"), std::string::npos);
  std::remove(path.c_str());
  std::remove(p2.c_str());
}

TEST(ConfigFields, AliasBombIsOneLineWithinASecond) {
  // 12 levels of 10 aliases: 10^12 nodes once expanded, 700 bytes on disk
  std::string y = "a0: &a0 [x, x, x, x, x, x, x, x, x, x]\n";
  for (int i = 1; i < 12; ++i) {
    y += "a" + std::to_string(i) + ": &a" + std::to_string(i) + " [";
    for (int k = 0; k < 10; ++k) y += (k ? ", *a" : "*a") + std::to_string(i - 1);
    y += "]\n";
  }
  y += "predictor: {depth: 2}\n";
  const std::string path = write_temp(y);
  const auto t0 = std::chrono::steady_clock::now();
  const std::string e = error_of([&] { config_load_yaml(path); });
  const double s = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
  EXPECT_NE(e.find(path + ": the YAML expands to more than 100000 nodes"), std::string::npos) << e;
  EXPECT_EQ(e.find('\n'), std::string::npos);
  EXPECT_LT(s, 1.0);
  std::remove(path.c_str());
  // a small tree with aliases is a config like any other
  const std::string ok = write_temp("base: &b {depth: 2}\npredictor: *b\n");
  EXPECT_EQ(config_load_yaml(ok)["predictor"]["depth"].as<int>(), 2);
  std::remove(ok.c_str());
}

TEST(ConfigFields, PredictorSizesAreBoundedBeforeAnyProduct) {
  auto err = [](const std::string& y) {
    return error_of([&] { predictor_config_from_yaml(YAML::Load(y), "p.yaml: predictor"); });
  };
  // 2^62 (depth 4, proprio none) wrapped the parameter count: jwm train segfaulted
  EXPECT_NE(err("{embed_dim: 4611686018427387904, depth: 4, proprio: none, heads: 1}")
                .find("key 'embed_dim' = 4611686018427387904: expected an integer 1..2^24"),
            std::string::npos);
  EXPECT_NE(err("{depth: 100000000}").find("key 'depth' = 100000000: expected an integer 1..10^5"), std::string::npos);
  EXPECT_NE(err("{mlp_hidden: 4000000000}").find("key 'mlp_hidden' = 4000000000: expected 0..2^24"),
            std::string::npos);
  EXPECT_NE(err("{grid_h: 100000}").find("key 'grid_h' = 100000: expected an integer 1..4096"), std::string::npos);
}

}  // namespace
