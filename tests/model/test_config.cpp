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
  // keys that are not plain strings (a sequence, a mapping): one line, not yaml-cpp's bad-conversion exception
  EXPECT_NE(expect_error("{[depth]: 6}").find("expected a plain string key"), std::string::npos);
  EXPECT_NE(expect_error("{? {a: 1} : 6}").find("expected a plain string key"), std::string::npos);
}

TEST(Config, JsonRoundTrip) {
  auto c = predictor_config_from_yaml(YAML::Load("{variant: adaln_zero, depth: 3, mlp_hidden: 1000, ln_eps: 1.0e-5}"), "t");
  auto j = predictor_config_to_json(c);
  auto d = predictor_config_from_json(j, "json");
  EXPECT_EQ(predictor_config_to_json(d), j);
  EXPECT_EQ(d.adaln_init_std, 0.0);
  EXPECT_EQ(d.F, 1000);
}

// Config strings are written back as JSON (config.json, eval_config.json); invalid UTF-8 made the JSON writer
// throw "[json.exception.type_error.316] invalid UTF-8 byte" naming neither file nor key (found by tests/fuzz).
TEST(Config, TextMustBeUtf8) {
  EXPECT_NO_THROW(jwm::config_check_text("runs/wall α≥0 ✓ 𝛼.h5", "c.yaml", "data.cache"));
  for (const std::string bad : {std::string("a\xb1"), std::string("\xc0\x80"), std::string("\xed\xa0\x80"),
                                std::string("\xf4\x90\x80\x80"), std::string("\xe2\x82"), std::string("\xff")}) {
    try {
      jwm::config_check_text(bad, "c.yaml", "data.cache");
      ADD_FAILURE() << "accepted invalid UTF-8 of " << bad.size() << " bytes";
    } catch (const jwm::Error& e) {
      EXPECT_NE(std::string(e.what()).find("c.yaml: key 'data.cache': byte"), std::string::npos) << e.what();
    }
  }
}
