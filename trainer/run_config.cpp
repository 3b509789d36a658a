// run_config.cpp — one field list drives YAML parsing, JSON output and JSON input of the run config.
#include "trainer/run_config.h"

#include <fmt/format.h>

#include <cmath>
#include <variant>

#include "base/check.h"
#include "base/sha256.h"

namespace jwm {

namespace {

using FieldRef = std::variant<double*, int64_t*, int*, uint64_t*, bool*, std::string*>;
struct Field {
  const char* section;
  const char* key;
  FieldRef ref;
};

// data.mode is stored as a string here and converted once at the end (slice_mode_parse validates it).
struct Shadow {
  std::string mode = "every_offset";
  int frames = 0;  // 0: predictor.frames
};

std::vector<Field> fields(RunConfig& c, Shadow& s) {
  auto& d = c.data;
  auto& o = c.optim;
  auto& t = c.training;
  return {
      {"data", "cache", &c.cache},
      {"data", "encoder", &c.encoder},
      {"data", "mode", &s.mode},
      {"data", "frames", &s.frames},
      {"data", "frameskip", &d.train.frameskip},
      {"data", "val_frames", &d.val_frames},
      {"data", "split_ratio", &d.split_ratio},
      {"data", "seed", &d.seed},
      {"data", "normalize", &d.normalize},
      {"data", "standardize_features", &d.standardize_features},
      {"data", "max_attempts", &d.max_attempts},
      {"data", "shuffle", &c.shuffle},
      {"data", "prefetch", &c.prefetch},
      {"optimization", "lr", &o.lr},
      {"optimization", "start_lr", &o.start_lr},
      {"optimization", "final_lr", &o.final_lr},
      {"optimization", "warmup", &o.warmup},
      {"optimization", "weight_decay", &o.weight_decay},
      {"optimization", "final_weight_decay", &o.final_weight_decay},
      {"optimization", "beta1", &o.beta1},
      {"optimization", "beta2", &o.beta2},
      {"optimization", "eps", &o.eps},
      {"optimization", "clip_grad", &o.clip_grad},
      {"optimization", "epochs", &o.epochs},
      {"optimization", "iterations_per_epoch", &o.iterations_per_epoch},
      {"optimization", "global_batch", &o.global_batch},
      {"training", "rollout_steps", &t.rollout_steps},
      {"training", "rollout_window", &t.rollout_window},
      {"training", "rollout_prefixes", &t.rollout_prefixes},
      {"training", "seed", &t.seed},
      {"training", "precision", &t.precision},
      {"training", "val_every", &t.val_every},
      {"training", "val_batch", &t.val_batch},
      {"training", "val_steps", &t.val_steps},
      {"training", "val_action_noise", &t.val_action_noise},
      {"training", "log_every", &t.log_every},
      {"training", "reduce_chunk", &t.reduce_chunk},
      {"training", "reduce_progress", &t.reduce_progress},
  };
}

const char* const kSections[] = {"predictor", "data", "optimization", "training"};

std::vector<std::string> section_keys(const std::vector<Field>& fs, const std::string& sec) {
  std::vector<std::string> out;
  for (const auto& f : fs)
    if (sec == f.section) out.push_back(f.key);
  return out;
}

void set_from_yaml(const Field& f, const YAML::Node& v, const std::string& where) {
  const std::string name = fmt::format("{}.{}", f.section, f.key);
  try {
    std::visit(
        [&](auto* p) {
          using T = std::remove_pointer_t<decltype(p)>;
          if constexpr (std::is_same_v<T, bool>) {
            *p = v.as<bool>();
          } else if constexpr (std::is_same_v<T, std::string>) {
            JWM_CHECK(v.IsScalar(), "{}: key '{}': expected a string", where, name);
            *p = v.as<std::string>();
            config_check_text(*p, where, name);
          } else if constexpr (std::is_same_v<T, double>) {
            *p = v.as<double>();  // an unset key may default to NaN ("follow another key"); a set one never is
            JWM_CHECK(std::isfinite(*p), "{}: key '{}' = {}: expected a finite number", where, name, YAML::Dump(v));
          } else {
            // integers: refuse 2.5 silently becoming 2
            const std::string txt = v.as<std::string>();
            const long double x = v.as<long double>();
            JWM_CHECK(std::floor(x) == x, "{}: key '{}' = '{}': expected an integer", where, name, txt);
            if constexpr (std::is_same_v<T, uint64_t>) {
              JWM_CHECK(x >= 0, "{}: key '{}' = '{}': expected a non-negative integer", where, name, txt);
              *p = v.as<uint64_t>();
            } else {
              *p = v.as<T>();
            }
          }
        },
        f.ref);
  } catch (const YAML::Exception&) {
    JWM_FAIL("{}: key '{}' = '{}': wrong type", where, name, YAML::Dump(v));
  }
}

void validate(RunConfig& c, Shadow& s, const std::string& where) {
  predictor_config_finalize(c.predictor, where + ": predictor");
  const auto& p = c.predictor;
  auto& d = c.data;
  auto& o = c.optim;
  auto& t = c.training;
  auto need = [&](bool ok, const char* key, const std::string& val, const char* expected) {
    JWM_CHECK(ok, "{}: key '{}' = {}: expected {}", where, key, val, expected);
  };
  try {
    d.mode = slice_mode_parse(s.mode);
  } catch (const Error&) {
    JWM_FAIL("{}: key 'data.mode' = '{}': expected every_offset or droid_random", where, s.mode);
  }
  if (s.frames == 0) s.frames = int(p.frames);
  need(s.frames >= 2 && s.frames <= p.frames, "data.frames", std::to_string(s.frames),
       fmt::format("2..predictor.frames ({}) (W+1 frames per training slice)", p.frames).c_str());
  d.train.frames = s.frames;
  need(d.train.frameskip >= 1 && d.train.frameskip <= 1000, "data.frameskip", std::to_string(d.train.frameskip),
       "1..1000");
  need(d.val_frames >= 2 && d.val_frames <= 4096, "data.val_frames", std::to_string(d.val_frames), "2..4096");
  need(d.split_ratio > 0 && d.split_ratio < 1, "data.split_ratio", fmt::format("{}", d.split_ratio), "in (0, 1)");
  need(d.max_attempts >= 1 && d.max_attempts <= 1000000, "data.max_attempts", std::to_string(d.max_attempts), "1..10^6");
  need(c.prefetch >= 1 && c.prefetch <= 64, "data.prefetch", std::to_string(c.prefetch), "1..64");
  auto finite_pos = [&](double v, const char* key, bool allow_zero) {
    need(std::isfinite(v) && (allow_zero ? v >= 0 : v > 0), key, fmt::format("{}", v),
         allow_zero ? "a finite value ≥ 0" : "a finite value > 0");
  };
  finite_pos(o.lr, "optimization.lr", false);
  optim_resolve_lr(o);
  finite_pos(o.start_lr, "optimization.start_lr", true);
  finite_pos(o.final_lr, "optimization.final_lr", true);
  need(std::isfinite(o.warmup) && o.warmup >= 0 && o.warmup < double(o.epochs), "optimization.warmup",
       fmt::format("{}", o.warmup), fmt::format("epochs in [0, optimization.epochs = {})", o.epochs).c_str());
  finite_pos(o.weight_decay, "optimization.weight_decay", true);
  finite_pos(o.final_weight_decay, "optimization.final_weight_decay", true);
  finite_pos(o.eps, "optimization.eps", false);
  finite_pos(o.clip_grad, "optimization.clip_grad", true);
  need(o.beta1 >= 0 && o.beta1 < 1, "optimization.beta1", fmt::format("{}", o.beta1), "in [0, 1)");
  need(o.beta2 >= 0 && o.beta2 < 1, "optimization.beta2", fmt::format("{}", o.beta2), "in [0, 1)");
  // Upper bounds keep sizes far from overflow and from a bare std::bad_alloc (batch tables are allocated from them).
  need(o.epochs >= 1 && o.epochs <= 1000000, "optimization.epochs", std::to_string(o.epochs), "1..10^6");
  need(o.iterations_per_epoch >= 0 && o.iterations_per_epoch <= 1000000000, "optimization.iterations_per_epoch",
       std::to_string(o.iterations_per_epoch), "0..10^9 (0: from the data)");
  need(o.global_batch >= 1 && o.global_batch <= (1 << 20), "optimization.global_batch", std::to_string(o.global_batch),
       "1..2^20");
  need(t.rollout_steps >= 1 && t.rollout_steps <= s.frames - 1, "training.rollout_steps",
       std::to_string(t.rollout_steps), fmt::format("1..data.frames−1 ({})", s.frames - 1).c_str());
  need(t.rollout_window >= 1 && t.rollout_window <= p.frames, "training.rollout_window",
       std::to_string(t.rollout_window), fmt::format("1..predictor.frames ({})", p.frames).c_str());
  need(t.rollout_prefixes == "random" || t.rollout_prefixes == "first" || t.rollout_prefixes == "all",
       "training.rollout_prefixes", "'" + t.rollout_prefixes + "'", "random, first or all");
  need(t.precision == "fp32" || t.precision == "bf16", "training.precision", "'" + t.precision + "'", "fp32 or bf16");
  need(t.val_every >= 0, "training.val_every", std::to_string(t.val_every), "≥ 0 (0: no validation)");
  need(t.val_batch >= 1 && t.val_batch <= (1 << 20), "training.val_batch", std::to_string(t.val_batch), "1..2^20");
  need(t.val_steps >= 1 && t.val_steps <= d.val_frames - 1, "training.val_steps", std::to_string(t.val_steps),
       fmt::format("1..data.val_frames−1 ({})", d.val_frames - 1).c_str());
  need(std::isfinite(t.val_action_noise) && t.val_action_noise >= 0, "training.val_action_noise",
       fmt::format("{}", t.val_action_noise), "a finite value ≥ 0");
  need(t.log_every >= 1, "training.log_every", std::to_string(t.log_every), "≥ 1");
  need(t.reduce_chunk >= 1024 && t.reduce_chunk <= (int64_t(1) << 30), "training.reduce_chunk",
       std::to_string(t.reduce_chunk), "1024..2^30 floats");
  need(t.reduce_progress == "calls" || t.reduce_progress == "thread", "training.reduce_progress",
       "'" + t.reduce_progress + "'", "calls or thread");
}

}  // namespace

RunConfig run_config_from_yaml(const YAML::Node& root, const std::string& where) {
  JWM_CHECK(root && root.IsMap(), "{}: expected a mapping with sections predictor, data, optimization, training", where);
  RunConfig c;
  Shadow s;
  const auto fs = fields(c, s);
  const std::vector<std::string> secs(std::begin(kSections), std::end(kSections));
  bool have_predictor = false;
  for (const auto& kv : root) {
    const std::string sec = config_key(kv.first, where);
    if (sec == "eval") continue;  // read by `jwm eval` and `jwm train --eval-ranks` (run_config_yaml)
    JWM_CHECK(std::find(secs.begin(), secs.end(), sec) != secs.end(),
              "{}: unknown section '{}' (closest valid section: '{}')", where, sec, config_closest_key(sec, secs));
    if (sec == "predictor") {
      c.predictor = predictor_config_from_yaml(kv.second, where + ": predictor");
      have_predictor = true;
      continue;
    }
    if (kv.second.IsNull()) continue;
    JWM_CHECK(kv.second.IsMap(), "{}: section '{}': expected a mapping of keys", where, sec);
    const auto keys = section_keys(fs, sec);
    for (const auto& e : kv.second) {
      const std::string key = config_key(e.first, where + ": " + sec);
      const Field* f = nullptr;
      for (const auto& x : fs)
        if (sec == x.section && key == x.key) f = &x;
      JWM_CHECK(f, "{}: unknown key '{}.{}' (closest valid key: '{}.{}')", where, sec, key, sec,
                config_closest_key(key, keys));
      set_from_yaml(*f, e.second, where);
    }
  }
  JWM_CHECK(have_predictor, "{}: missing section 'predictor'", where);
  validate(c, s, where);
  return c;
}

YAML::Node run_config_yaml(const std::string& path, const std::vector<std::string>& sets) {
  YAML::Node root = config_load_yaml(path);
  for (const auto& kv : sets) {
    const auto eq = kv.find('=');
    const auto dot = kv.find('.');
    JWM_CHECK(eq != std::string::npos && dot != std::string::npos && dot < eq && dot > 0 && eq > dot + 1,
              "--set '{}': expected section.key=value", kv);
    const std::string sec = kv.substr(0, dot), key = kv.substr(dot + 1, eq - dot - 1), val = kv.substr(eq + 1);
    YAML::Node v;
    try {
      v = YAML::Load(val);
    } catch (const YAML::Exception& e) {
      JWM_FAIL("--set '{}': cannot parse value '{}' as YAML", kv, val);
    }
    if (!root[sec]) root[sec] = YAML::Node(YAML::NodeType::Map);
    JWM_CHECK(root[sec].IsMap(), "--set '{}': section '{}' of {} is not a mapping", kv, sec, path);
    root[sec][key] = v;
  }
  return root;
}

RunConfig run_config_load(const std::string& path, const std::vector<std::string>& sets) {
  return run_config_from_yaml(run_config_yaml(path, sets), path);
}

void optim_resolve_lr(OptimConfig& o) {
  if (std::isnan(o.start_lr)) o.start_lr = o.lr;
  if (std::isnan(o.final_lr)) o.final_lr = o.lr;
}

nlohmann::json run_config_to_json(const RunConfig& cc) {
  RunConfig c = cc;
  optim_resolve_lr(c.optim);  // JSON has no NaN
  Shadow s;
  s.mode = c.data.mode == SliceMode::every_offset ? "every_offset" : "droid_random";
  s.frames = c.data.train.frames;
  nlohmann::json j;
  j["predictor"] = predictor_config_to_json(c.predictor);
  for (const auto& f : fields(c, s)) std::visit([&](auto* p) { j[f.section][f.key] = *p; }, f.ref);
  return j;
}

RunConfig run_config_from_json(const nlohmann::json& j, const std::string& where) {
  // one parser: JSON → YAML tree → run_config_from_yaml
  JWM_CHECK(j.is_object(), "{}: run config is not a JSON object", where);
  YAML::Node root;
  try {
    root = YAML::Load(j.dump());  // JSON is YAML
  } catch (const YAML::Exception& e) {
    JWM_FAIL("{}: cannot parse run config JSON: {}", where, e.what());
  }
  return run_config_from_yaml(root, where);
}

void run_config_apply_debug(RunConfig& c) {
  c.predictor.depth = std::min<int64_t>(c.predictor.depth, 2);
  c.optim.epochs = 2;
  c.optim.iterations_per_epoch = 4;
  c.optim.global_batch = std::min<int64_t>(c.optim.global_batch, 4);
  c.training.val_every = 2;
  c.training.val_batch = std::min<int64_t>(c.training.val_batch, 2);
}

std::string run_config_hash(const RunConfig& c) {
  const std::string s = run_config_to_json(c).dump();
  Sha256 h;
  h.update(s.data(), s.size());
  return sha256_hex(h.digest());
}

}  // namespace jwm
