// config.h — the typed predictor configuration (docs/predictor.md), with loud validation.
// defines: Cond, Pos, ProprioMode, PredictorConfig, predictor_config_{finalize,from_yaml,to_json,from_json,load},
//          config_closest_key, config_load_yaml, config_key, config_check_text
#pragma once
#include <yaml-cpp/yaml.h>

#include <cstdint>
#include <nlohmann/json.hpp>
#include <string>
#include <vector>

namespace jwm {

enum class Cond { adaln, feature, sequence };
enum class Pos { rope, sincos };
enum class ProprioMode { none, feature, token };

struct PredictorConfig {
  // user keys (docs/predictor.md), paper Wall defaults
  std::string variant = "adaln";
  int64_t encoder_dim = 384;   // E
  int64_t embed_dim = 384;     // P
  int64_t depth = 6;
  int64_t heads = 16;          // H
  int64_t mlp_hidden = 0;      // F; 0 → 4·D
  int64_t frames = 4;          // T
  int64_t grid_h = 16, grid_w = 16;
  int64_t action_dim = 10;     // A
  int64_t action_embed_dim = 10;  // Ae (feature conditioning)
  ProprioMode proprio = ProprioMode::feature;
  int64_t proprio_dim = 2;         // Q
  int64_t proprio_embed_dim = 16;  // Qe
  double ln_eps = 1e-6;

  // derived by predictor_config_finalize
  Cond cond = Cond::adaln;
  Pos pos = Pos::rope;
  double adaln_init_std = 0.2;
  int64_t D = 0, F = 0, Dh = 0, N = 0, C = 0, S = 0, Aout = 0;
};

// Validates every key and fills the derived fields; throws naming `where` (file or section) and the key.
void predictor_config_finalize(PredictorConfig& c, const std::string& where = "predictor config");
PredictorConfig predictor_config_from_yaml(const YAML::Node& n, const std::string& where);
nlohmann::json predictor_config_to_json(const PredictorConfig& c);
PredictorConfig predictor_config_from_json(const nlohmann::json& j, const std::string& where);
std::string predictor_config_describe(const PredictorConfig& c);
// Floats of one frame's per-token proprio (the predicted proprio and the embedding fed back in rollouts):
// N·Qe (feature: every token carries the embedding), D (token: one extra token), 0 (none).
int64_t predictor_proprio_floats(const PredictorConfig& c);

// The one YAML file loader of every config (model-info, bench predictor, jwm train, jwm eval/sweep): the path
// must be a regular file (a FIFO would block), and unreadable or malformed YAML is one line naming the file.
YAML::Node config_load_yaml(const std::string& path);
// The text of a mapping key; a key that is not a plain scalar (`[a]: 1`, `{a: 1}: 2`, `? [a]`) is one line
// naming `where` (yaml-cpp would throw a bad-conversion exception that names no file; found by tests/fuzz).
std::string config_key(const YAML::Node& key, const std::string& where);
// The 'predictor' section of the YAML file `path` (config_load_yaml + predictor_config_from_yaml).
PredictorConfig predictor_config_load(const std::string& path);

// Throws "<where>: key '<key>': expected UTF-8 text" unless v is valid UTF-8: config strings are written back as
// JSON (config.json, eval_config.json), whose writer throws on invalid UTF-8 (found by tests/fuzz).
void config_check_text(const std::string& v, const std::string& where, const std::string& key);

// The entry of `known` nearest to `key` by edit distance (for "unknown key 'x' (did you mean 'y'?)").
std::string config_closest_key(const std::string& key, const std::vector<std::string>& known);

}  // namespace jwm
