// run_config.cpp — one field list drives YAML parsing, JSON output and JSON input of the run config.
#include "trainer/run_config.h"

#include <fmt/format.h>

#include <cmath>
#include <set>

#include "base/check.h"
#include "base/sha256.h"
#include "base/size_check.h"
#include "model/config_fields.h"
#include "model/params.h"
#include "model/predictor.h"

namespace jwm {

namespace {

// data.frames is stored here and resolved once at the end (0: predictor.frames).
struct Shadow {
  int frames = 0;
};

// The run config's schema: one row per key (model/config_fields.h), in docs/training.md's order.
std::vector<ConfigField> fields(RunConfig& c, Shadow& s) {
  auto& d = c.data;
  auto& o = c.optim;
  auto& t = c.training;
  return {
      {"data", "cache", &c.cache},
      {"data", "encoder", &c.encoder},
      {"data", "mode", config_choice(&d.mode, {SliceMode::every_offset, SliceMode::droid_random}, slice_mode_name)},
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
      {"training", "rollout_prefixes",
       config_choice(&t.rollout_prefixes, {RolloutPrefixes::random, RolloutPrefixes::first, RolloutPrefixes::all},
                     rollout_prefixes_name)},
      {"training", "seed", &t.seed},
      {"training", "precision", config_choice(&t.precision, {Precision::fp32, Precision::bf16}, precision_name)},
      {"training", "val_every", &t.val_every},
      {"training", "val_batch", &t.val_batch},
      {"training", "val_steps", &t.val_steps},
      {"training", "val_action_noise", &t.val_action_noise},
      {"training", "log_every", &t.log_every},
      {"training", "reduce_chunk", &t.reduce_chunk},
      {"training", "reduce_progress",
       config_choice(&t.reduce_progress, {ReduceProgress::calls, ReduceProgress::thread}, reduce_progress_name)},
  };
}

const char* const kSections[] = {"predictor", "data", "optimization", "training"};

void validate(RunConfig& c, Shadow& s, const std::string& where) {
  predictor_config_finalize(c.predictor, where + ": predictor");
  const auto& p = c.predictor;
  auto& d = c.data;
  auto& o = c.optim;
  auto& t = c.training;
  auto need = [&](bool ok, const char* key, const std::string& val, const char* expected) {
    JWM_CHECK(ok, "{}: key '{}' = {}: expected {}", where, key, val, expected);
  };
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
  // Upper bounds keep sizes far from overflow and from a bare std::bad_alloc (batch tables are allocated from them).
  // epochs first: warmup's range is stated in it (epochs: 0 was reported as a bad optimization.warmup).
  need(o.epochs >= 1 && o.epochs <= 1000000, "optimization.epochs", std::to_string(o.epochs), "1..10^6");
  need(std::isfinite(o.warmup) && o.warmup >= 0 && o.warmup < double(o.epochs), "optimization.warmup",
       fmt::format("{}", o.warmup), fmt::format("epochs in [0, optimization.epochs = {})", o.epochs).c_str());
  finite_pos(o.weight_decay, "optimization.weight_decay", true);
  finite_pos(o.final_weight_decay, "optimization.final_weight_decay", true);
  finite_pos(o.eps, "optimization.eps", false);
  finite_pos(o.clip_grad, "optimization.clip_grad", true);
  need(o.beta1 >= 0 && o.beta1 < 1, "optimization.beta1", fmt::format("{}", o.beta1), "in [0, 1)");
  need(o.beta2 >= 0 && o.beta2 < 1, "optimization.beta2", fmt::format("{}", o.beta2), "in [0, 1)");
  need(o.iterations_per_epoch >= 0 && o.iterations_per_epoch <= 1000000000, "optimization.iterations_per_epoch",
       std::to_string(o.iterations_per_epoch), "0..10^9 (0: from the data)");
  need(o.global_batch >= 1 && o.global_batch <= (1 << 20), "optimization.global_batch", std::to_string(o.global_batch),
       "1..2^20");
  need(t.rollout_steps >= 1 && t.rollout_steps <= s.frames - 1, "training.rollout_steps",
       std::to_string(t.rollout_steps), fmt::format("1..data.frames−1 ({})", s.frames - 1).c_str());
  need(t.rollout_window >= 1 && t.rollout_window <= p.frames, "training.rollout_window",
       std::to_string(t.rollout_window), fmt::format("1..predictor.frames ({})", p.frames).c_str());
  need(t.val_every >= 0, "training.val_every", std::to_string(t.val_every), "≥ 0 (0: no validation)");
  need(t.val_batch >= 1 && t.val_batch <= (1 << 20), "training.val_batch", std::to_string(t.val_batch), "1..2^20");
  need(t.val_steps >= 1 && t.val_steps <= d.val_frames - 1, "training.val_steps", std::to_string(t.val_steps),
       fmt::format("1..data.val_frames−1 ({})", d.val_frames - 1).c_str());
  need(std::isfinite(t.val_action_noise) && t.val_action_noise >= 0, "training.val_action_noise",
       fmt::format("{}", t.val_action_noise), "a finite value ≥ 0");
  need(t.log_every >= 1, "training.log_every", std::to_string(t.log_every), "≥ 1");
  need(t.reduce_chunk >= 1024 && t.reduce_chunk <= (int64_t(1) << 30), "training.reduce_chunk",
       std::to_string(t.reduce_chunk), "1024..2^30 floats");
}

}  // namespace

RunConfig run_config_from_yaml(const YAML::Node& root, const std::string& where) {
  JWM_CHECK(root && root.IsMap(), "{}: expected a mapping with sections predictor, data, optimization, training", where);
  RunConfig c;
  Shadow s;
  const auto fs = fields(c, s);
  const std::vector<std::string> secs(std::begin(kSections), std::end(kSections));
  bool have_predictor = false;
  std::set<std::string> seen;
  for (const auto& kv : root) {
    const std::string sec = config_key(kv.first, where);
    JWM_CHECK(seen.insert(sec).second, "{}: section '{}' is given twice (expected each section once)", where, sec);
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
    config_fields_read(fs, kv.second, sec, where);
  }
  JWM_CHECK(have_predictor, "{}: missing section 'predictor'", where);
  validate(c, s, where);
  return c;
}

const char* rollout_prefixes_name(RolloutPrefixes p) {
  return p == RolloutPrefixes::random ? "random" : p == RolloutPrefixes::first ? "first" : "all";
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
  if (!sets.empty()) config_tree_check(root, path + " with --set");  // a --set value may hold aliases too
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
  s.frames = c.data.train.frames;
  nlohmann::json j = config_fields_to_json(fields(c, s));
  j["predictor"] = predictor_config_to_json(c.predictor);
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
