// config.cpp — predictor config parsing (YAML run configs, JSON in checkpoints) and validation.
#include "model/config.h"

#include <fmt/format.h>

#include <sys/stat.h>

#include <algorithm>
#include <cerrno>
#include <cstring>
#include <set>
#include <vector>

#include "base/check.h"
#include "base/file_identity.h"
#include "model/config_fields.h"

namespace jwm {

static const char* proprio_name(ProprioMode p) {
  return p == ProprioMode::none ? "none" : p == ProprioMode::feature ? "feature" : "token";
}

void predictor_config_finalize(PredictorConfig& c, const std::string& where) {
  if (c.variant == "adaln") {
    c.cond = Cond::adaln, c.pos = Pos::rope, c.adaln_init_std = 0.2;
  } else if (c.variant == "adaln_zero") {
    c.cond = Cond::adaln, c.pos = Pos::rope, c.adaln_init_std = 0.0;
  } else if (c.variant == "feature_sincos") {
    c.cond = Cond::feature, c.pos = Pos::sincos;
  } else if (c.variant == "feature_rope") {
    c.cond = Cond::feature, c.pos = Pos::rope;
  } else if (c.variant == "sequence_rope") {
    c.cond = Cond::sequence, c.pos = Pos::rope;
  } else {
    JWM_FAIL("{}: key 'variant' = '{}': expected adaln, adaln_zero, feature_sincos, feature_rope or sequence_rope", where,
             c.variant);
  }
  // Upper bounds far beyond any model (ViT-g: width 1536, depth 40) and far from overflow: every width below 2^24
  // keeps width x width products below 2^50; the parameter count is then formed by size_mul (model/params.cpp) and
  // checked against the memory budget. (embed_dim = 2^62 wrapped the parameter count: jwm train segfaulted.)
  constexpr int64_t kWidth = int64_t(1) << 24;
  auto in_range = [&](const char* key, int64_t v, int64_t hi, const char* hi_text) {
    JWM_CHECK(v >= 1 && v <= hi, "{}: key '{}' = {}: expected an integer 1..{}", where, key, v, hi_text);
  };
  in_range("encoder_dim", c.encoder_dim, kWidth, "2^24");
  in_range("embed_dim", c.embed_dim, kWidth, "2^24");
  in_range("depth", c.depth, 100000, "10^5");
  in_range("heads", c.heads, 65536, "2^16");
  in_range("frames", c.frames, 4096, "4096");
  in_range("grid_h", c.grid_h, 4096, "4096");
  in_range("grid_w", c.grid_w, 4096, "4096");
  in_range("action_dim", c.action_dim, 65536, "2^16");
  if (c.cond == Cond::feature) in_range("action_embed_dim", c.action_embed_dim, kWidth, "2^24");
  if (c.proprio != ProprioMode::none) {
    in_range("proprio_dim", c.proprio_dim, 65536, "2^16");
    in_range("proprio_embed_dim", c.proprio_embed_dim, kWidth, "2^24");
  }
  JWM_CHECK(c.mlp_hidden >= 0 && c.mlp_hidden <= kWidth, "{}: key 'mlp_hidden' = {}: expected 0..2^24 (0 = 4 x width)",
            where, c.mlp_hidden);
  JWM_CHECK(c.ln_eps > 0 && c.ln_eps < 1, "{}: key 'ln_eps' = {}: expected in (0, 1)", where, c.ln_eps);

  c.D = c.embed_dim + (c.proprio == ProprioMode::feature ? c.proprio_embed_dim : 0) +
        (c.cond == Cond::feature ? c.action_embed_dim : 0);
  c.F = c.mlp_hidden > 0 ? c.mlp_hidden : 4 * c.D;
  c.Aout = c.cond == Cond::feature ? c.action_embed_dim : c.D;
  c.N = c.grid_h * c.grid_w;
  c.C = (c.cond == Cond::sequence ? 1 : 0) + (c.proprio == ProprioMode::token ? 1 : 0);
  c.S = c.C + c.N;
  JWM_CHECK(c.D % c.heads == 0, "{}: width D = {} (embed_dim {} + feature channels) is not divisible by heads = {}",
            where, c.D, c.embed_dim, c.heads);
  c.Dh = c.D / c.heads;
  if (c.proprio == ProprioMode::token)
    JWM_CHECK(c.proprio_embed_dim == c.D, "{}: proprio 'token' needs proprio_embed_dim = width D = {}, got {}", where,
              c.D, c.proprio_embed_dim);
  if (c.pos == Pos::sincos)
    JWM_CHECK(c.C == 0, "{}: variant '{}' (sincos) supports no conditioning tokens: use proprio 'feature' or 'none'",
              where, c.variant);
}

YAML::Node config_load_yaml(const std::string& path) {
  struct stat st {};
  JWM_CHECK(::stat(path.c_str(), &st) == 0, "{}: cannot open config file: {}", path, std::strerror(errno));
  const std::string text = file_read_all("config", path);  // a FIFO is refused, not waited on (Note [Checked open])
  YAML::Node root;
  try {
    root = YAML::Load(text);
  } catch (const YAML::BadFile&) {
    JWM_FAIL("{}: cannot open config file", path);
  } catch (const YAML::Exception& e) {
    JWM_FAIL("{}: cannot parse YAML: {}", path, e.what());
  }
  config_tree_check(root, path);  // before anything walks it: duplicate keys, alias bombs
  return root;
}

std::string config_key(const YAML::Node& key, const std::string& where) {
  JWM_CHECK(key.IsScalar(), "{}: key '{}': expected a plain string key", where, YAML::Dump(key));
  return key.Scalar();
}

PredictorConfig predictor_config_load(const std::string& path) {
  const YAML::Node root = config_load_yaml(path);
  JWM_CHECK(root.IsMap() && root["predictor"], "{}: missing section 'predictor'", path);
  return predictor_config_from_yaml(root["predictor"], path + ": predictor");
}

namespace {
// The predictor section's schema (docs/predictor.md): one row per key.
std::vector<ConfigField> predictor_fields(PredictorConfig& c) {
  return {{"", "variant", &c.variant},
          {"", "encoder_dim", &c.encoder_dim},
          {"", "embed_dim", &c.embed_dim},
          {"", "depth", &c.depth},
          {"", "heads", &c.heads},
          {"", "mlp_hidden", &c.mlp_hidden},
          {"", "frames", &c.frames},
          {"", "grid_h", &c.grid_h},
          {"", "grid_w", &c.grid_w},
          {"", "action_dim", &c.action_dim},
          {"", "action_embed_dim", &c.action_embed_dim},
          {"", "proprio", config_choice(&c.proprio, {ProprioMode::none, ProprioMode::feature, ProprioMode::token},
                                         proprio_name)},
          {"", "proprio_dim", &c.proprio_dim},
          {"", "proprio_embed_dim", &c.proprio_embed_dim},
          {"", "ln_eps", &c.ln_eps}};
}
}  // namespace

PredictorConfig predictor_config_from_yaml(const YAML::Node& n, const std::string& where) {
  JWM_CHECK(n && n.IsMap(), "{}: expected a mapping of predictor keys", where);
  PredictorConfig c;
  config_fields_read(predictor_fields(c), n, "", where);
  predictor_config_finalize(c, where);
  return c;
}

nlohmann::json predictor_config_to_json(const PredictorConfig& cc) {
  PredictorConfig c = cc;
  c.mlp_hidden = c.F;  // resolved: the checkpoint states the MLP width it holds
  return config_fields_to_json(predictor_fields(c));
}

PredictorConfig predictor_config_from_json(const nlohmann::json& j, const std::string& where) {
  JWM_CHECK(j.is_object(), "{}: predictor config is not a JSON object", where);
  // Same key set and checks as YAML: round-trip through a YAML node keeps one parser.
  YAML::Node n;
  for (auto it = j.begin(); it != j.end(); ++it) {
    if (it->is_string()) n[it.key()] = it->get<std::string>();
    else if (it->is_number_integer()) n[it.key()] = it->get<int64_t>();
    else if (it->is_number()) n[it.key()] = it->get<double>();
    else JWM_FAIL("{}: key '{}' has an unsupported JSON type", where, it.key());
  }
  return predictor_config_from_yaml(n, where);
}

void config_check_text(const std::string& v, const std::string& where, const std::string& key) {
  // Strict UTF-8 (RFC 3629: no overlong forms, no surrogates, at most U+10FFFF), as the JSON writer demands.
  const auto* s = reinterpret_cast<const unsigned char*>(v.data());
  const std::size_t n = v.size();
  for (std::size_t i = 0; i < n;) {
    const unsigned c = s[i];
    int len = 0;
    unsigned lo = 0x80, hi = 0xbf;  // range of the first continuation byte
    if (c < 0x80) len = 0;
    else if (c >= 0xc2 && c <= 0xdf) len = 1;
    else if (c >= 0xe0 && c <= 0xef) len = 2, lo = c == 0xe0 ? 0xa0 : 0x80, hi = c == 0xed ? 0x9f : 0xbf;
    else if (c >= 0xf0 && c <= 0xf4) len = 3, lo = c == 0xf0 ? 0x90 : 0x80, hi = c == 0xf4 ? 0x8f : 0xbf;
    else len = -1;
    bool ok = len >= 0 && i + std::size_t(len) < n;  // the whole sequence is inside v
    for (int k = 1; ok && k <= len; ++k) {
      const unsigned b = s[i + std::size_t(k)];
      ok = k == 1 ? b >= lo && b <= hi : (b >> 6) == 0x2;
    }
    JWM_CHECK(ok, "{}: key '{}': byte {} is not UTF-8: expected UTF-8 text", where, key, i);
    i += std::size_t(len) + 1;
  }
}

std::string config_closest_key(const std::string& key, const std::vector<std::string>& known) {
  std::string best;
  size_t best_d = size_t(-1);
  for (const auto& k : known) {
    // Levenshtein distance, one row
    std::vector<size_t> row(k.size() + 1);
    for (size_t j = 0; j <= k.size(); ++j) row[j] = j;
    for (size_t i = 1; i <= key.size(); ++i) {
      size_t diag = row[0];
      row[0] = i;
      for (size_t j = 1; j <= k.size(); ++j) {
        const size_t up = row[j];
        row[j] = std::min({row[j] + 1, row[j - 1] + 1, diag + (key[i - 1] == k[j - 1] ? 0 : 1)});
        diag = up;
      }
    }
    if (row[k.size()] < best_d) best_d = row[k.size()], best = k;
  }
  return best;
}

int64_t predictor_proprio_floats(const PredictorConfig& c) {
  return c.proprio == ProprioMode::feature ? c.N * c.proprio_embed_dim : c.proprio == ProprioMode::token ? c.D : 0;
}

std::string predictor_config_describe(const PredictorConfig& c) {
  return fmt::format(
      "variant={} E={} P={} D={} depth={} heads={} (Dh={}) F={} T={} grid={}x{} C={} A={} proprio={} Q={} Qe={}",
      c.variant, c.encoder_dim, c.embed_dim, c.D, c.depth, c.heads, c.Dh, c.F, c.frames, c.grid_h, c.grid_w, c.C,
      c.action_dim, proprio_name(c.proprio), c.proprio_dim, c.proprio_embed_dim);
}

}  // namespace jwm
