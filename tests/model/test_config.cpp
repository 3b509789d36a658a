// test_config.cpp — predictor configs: every shipped config loads; bad keys and values fail loudly.
#include <gtest/gtest.h>

#include <filesystem>

#include "base/check.h"
#include "model/config.h"

using namespace jwm;

static std::string expect_error(const std::string& yaml) {
  try {
    predictor_config_from_yaml(YAML::Load(yaml), "test.yaml");
  } catch (const Error& e) {
    return e.what();
  }
  ADD_FAILURE() << "accepted: " << yaml;
  return "";
}

TEST(Config, ShippedConfigsLoad) {
  const std::string dir = std::string(JWM_SOURCE_DIR) + "/configs/predictor";
  int n = 0;
  for (const auto& f : std::filesystem::directory_iterator(dir)) {
    auto root = YAML::LoadFile(f.path().string());
    auto c = predictor_config_from_yaml(root["predictor"], f.path().string());
    EXPECT_EQ(c.D % c.heads, 0);
    EXPECT_EQ(c.N, 256);
    ++n;
  }
  EXPECT_EQ(n, 5);
}

TEST(Config, DerivedWidths) {
  auto c = predictor_config_from_yaml(YAML::Load("{variant: feature_rope, embed_dim: 384, proprio_embed_dim: 10, action_embed_dim: 6}"), "t");
  EXPECT_EQ(c.D, 400);
  EXPECT_EQ(c.Aout, 6);
  EXPECT_EQ(c.F, 1600);
  auto s = predictor_config_from_yaml(YAML::Load("{variant: sequence_rope, proprio: token, proprio_embed_dim: 384}"), "t");
  EXPECT_EQ(s.C, 2);
  EXPECT_EQ(s.S, 258);
  EXPECT_EQ(s.D, 384);
}

TEST(Config, BadInputNamesTheKey) {
  EXPECT_NE(expect_error("{variant: adaln, dept: 6}").find("unknown key 'dept'"), std::string::npos);
  EXPECT_NE(expect_error("{variant: adalnn}").find("'variant' = 'adalnn'"), std::string::npos);
  EXPECT_NE(expect_error("{depth: six}").find("key 'depth'"), std::string::npos);
  EXPECT_NE(expect_error("{heads: 7}").find("not divisible by heads = 7"), std::string::npos);
  EXPECT_NE(expect_error("{depth: 0}").find("'depth' = 0"), std::string::npos);
  EXPECT_NE(expect_error("{variant: feature_sincos, proprio: token, proprio_embed_dim: 400, action_embed_dim: 16}").find("sincos"),
            std::string::npos);
  EXPECT_NE(expect_error("{proprio: token, proprio_embed_dim: 16}").find("proprio_embed_dim = width D"), std::string::npos);
  EXPECT_NE(expect_error("{proprio: sideways}").find("'proprio' = 'sideways'"), std::string::npos);
}

TEST(Config, JsonRoundTrip) {
  auto c = predictor_config_from_yaml(YAML::Load("{variant: adaln_zero, depth: 3, mlp_hidden: 1000, ln_eps: 1.0e-5}"), "t");
  auto j = predictor_config_to_json(c);
  auto d = predictor_config_from_json(j, "json");
  EXPECT_EQ(predictor_config_to_json(d), j);
  EXPECT_EQ(d.adaln_init_std, 0.0);
  EXPECT_EQ(d.F, 1000);
}
