// checkpoint.cpp — model part of a checkpoint directory (see checkpoint.h).
#include "data/checkpoint.h"

#include <fcntl.h>
#include <fmt/format.h>
#include <sys/stat.h>
#include <unistd.h>

#include <cmath>
#include <cstdio>
#include <filesystem>
#include <fstream>

#include "base/check.h"
#include "base/digest64.h"
#include "base/file_atomic.h"
#include "base/file_identity.h"
#include "base/sha256.h"
#include "model/predictor_io.h"
#include "model/safetensors.h"

namespace jwm {

namespace {
constexpr const char* kFormat = "jwm-model-checkpoint";
constexpr int kVersion = 1;

template <class J>
auto json_at(const J& j, const std::string& where, const char* key) -> decltype(j.at(key)) {
  JWM_CHECK(j.is_object() && j.contains(key), "{}: missing key '{}'", where, key);
  return j.at(key);
}
}  // namespace

nlohmann::json encoder_identity_to_json(const EncoderIdentity& id) {
  nlohmann::json j;
  j["name"] = id.name;
  j["weights_hash"] = id.weights_hash;
  j["resolution"] = id.resolution;
  j["mean"] = {id.mean[0], id.mean[1], id.mean[2]};
  j["std"] = {id.std[0], id.std[1], id.std[2]};
  j["grid"] = {id.grid_h, id.grid_w};
  j["width"] = id.width;
  return j;
}

EncoderIdentity encoder_identity_from_json(const nlohmann::json& j, const std::string& where) {
  EncoderIdentity id;
  try {
    id.name = json_at(j, where, "name").get<std::string>();
    id.weights_hash = json_at(j, where, "weights_hash").get<std::string>();
    id.resolution = json_at(j, where, "resolution").get<int>();
    const auto m = json_at(j, where, "mean").get<std::vector<float>>();
    const auto s = json_at(j, where, "std").get<std::vector<float>>();
    const auto g = json_at(j, where, "grid").get<std::vector<int>>();
    JWM_CHECK(m.size() == 3 && s.size() == 3 && g.size() == 2, "{}: mean/std need 3 values and grid 2", where);
    for (int c = 0; c < 3; ++c) id.mean[c] = m[std::size_t(c)], id.std[c] = s[std::size_t(c)];
    id.grid_h = g[0], id.grid_w = g[1];
    id.width = json_at(j, where, "width").get<int>();
  } catch (const nlohmann::json::exception& e) {
    JWM_FAIL("{}: malformed encoder identity: {}", where, e.what());
  }
  return id;
}

void checkpoint_checksums_write(const std::string& dir) {
  namespace fs = std::filesystem;
  nlohmann::json files = nlohmann::json::object();
  for (const auto& e : fs::directory_iterator(dir)) {
    const std::string name = e.path().filename().string();
    if (!e.is_regular_file() || name == "checksums.json" || name == file_partial_path("checksums.json")) continue;
    const uint64_t size = e.file_size();
    files[name] = {{"size", size}, {"digest64", fmt::format("{:016x}", digest64_file_range(e.path().string(), 0, size))}};
  }
  const nlohmann::json j{{"format", "jwm-checksums"}, {"format_version", 1}, {"files", files}};
  file_write_atomic(dir + "/checksums.json", j.dump(2) + "\n");
}

bool checkpoint_checksums_verify(const std::string& dir, const std::vector<std::string>& required) {
  const std::string path = dir + "/checksums.json";
  struct stat st {};
  if (::lstat(path.c_str(), &st) != 0) return false;  // (a dangling link is not "absent": the read below names it)
  nlohmann::json j;
  try {
    j = nlohmann::json::parse(file_read_all("checkpoint", path));
    JWM_CHECK(j.at("format").get<std::string>() == "jwm-checksums", "{}: format is not 'jwm-checksums'", path);
    for (const auto& r : required)
      JWM_CHECK(j.at("files").contains(r), "{}: does not list {}: expected the size and digest of every file of the "
                "checkpoint (the writer left it unprotected)", path, r);
    for (const auto& [name, e] : j.at("files").items()) {
      const std::string p = dir + "/" + name;
      JWM_CHECK(name.find('/') == std::string::npos && name != ".." && name != ".", "{}: file name '{}': expected a "
                "file of the checkpoint directory", path, name);
      JWM_CHECK(::stat(p.c_str(), &st) == 0, "{}: missing, but {} lists it", p, path);
      JWM_CHECK(S_ISREG(st.st_mode), "{}: not a regular file (a FIFO or a directory?), but {} lists it", p, path);
      const uint64_t size = e.at("size").get<uint64_t>();
      JWM_CHECK(uint64_t(st.st_size) == size, "{}: damaged: {} bytes, {} lists {} (truncated or changed)", p,
                st.st_size, path, size);
      const bool d64 = e.contains("digest64");
      JWM_CHECK(d64 || e.contains("sha256"), "{}: entry '{}': expected a 'digest64' or 'sha256' digest", path, name);
      const std::string want = e.at(d64 ? "digest64" : "sha256").get<std::string>();
      const std::string got = d64 ? fmt::format("{:016x}", digest64_file_range(p, 0, size)) : sha256_file_hex(p);
      JWM_CHECK(got == want,
                "{}: damaged: its content does not match the digest in {} (changed after the checkpoint was written)", p,
                path);
    }
  } catch (const nlohmann::json::exception& e) {
    JWM_FAIL("{}: malformed: {}", path, e.what());
  }
  return true;
}

void model_checkpoint_write(const std::string& dir, const PredictorWeights<float>& w, const ModelCheckpointMeta& m) {
  struct stat st {};
  JWM_CHECK(::stat(dir.c_str(), &st) == 0 && S_ISDIR(st.st_mode), "{}: checkpoint directory does not exist", dir);
  for (float x : w.params) JWM_CHECK(std::isfinite(x), "{}: refusing to write non-finite predictor weights", dir);
  const std::string model = dir + "/model.safetensors", stats = dir + "/norm_stats.json", meta = dir + "/model.json";
  predictor_save(model, w);
  norm_stats_write(stats, m.stats);
  nlohmann::json j;
  j["format"] = kFormat;
  j["version"] = kVersion;
  j["encoder"] = encoder_identity_to_json(m.encoder);
  j["frameskip"] = m.frameskip;
  j["train_frames"] = m.train_frames;
  j["epoch"] = m.epoch;
  j["step"] = m.step;
  j["run_config"] = m.run_config;
  file_write_atomic(meta, j.dump(2) + "\n");  // (model and stats were published by their writers)
  checkpoint_checksums_write(dir);
}

ModelCheckpoint model_checkpoint_read(const std::string& dir, Unverified unverified,
                                      const std::vector<std::string>& also_covered) {
  const std::string model = dir + "/model.safetensors", stats = dir + "/norm_stats.json", meta = dir + "/model.json";
  struct stat st {};
  JWM_CHECK(::stat(dir.c_str(), &st) == 0 && S_ISDIR(st.st_mode), "{}: not a checkpoint directory", dir);
  for (const auto* p : {&model, &stats, &meta}) {
    JWM_CHECK(::stat(p->c_str(), &st) == 0, "{}: missing (incomplete or not a jwm checkpoint directory)", *p);
    JWM_CHECK(S_ISREG(st.st_mode), "{}: not a regular file", *p);
  }
  // before any file is parsed: a damaged byte is named as damage
  std::vector<std::string> required = kCheckpointModelFiles;
  required.insert(required.end(), also_covered.begin(), also_covered.end());
  if (!checkpoint_checksums_verify(dir, required)) {
    JWM_CHECK(unverified == Unverified::trust, "{}/checksums.json: missing: every jwm checkpoint lists the size and "
              "digest of its files there, so damage cannot be detected without it; expected it (or pass "
              "--trust-unverified to read this checkpoint with its own checks only)", dir);
    std::fprintf(stderr, "jwm: warning: %s: no checksums.json: read unverified (--trust-unverified); damage that keeps "
                 "shapes and values finite cannot be detected\n", dir.c_str());
  }
  nlohmann::json j;
  try {
    j = nlohmann::json::parse(file_read_all("checkpoint", meta));
  } catch (const nlohmann::json::exception& e) {
    JWM_FAIL("{}: cannot parse JSON: {}", meta, e.what());
  }
  ModelCheckpoint ck;
  auto& m = ck.meta;
  try {
    JWM_CHECK(json_at(j, meta, "format").get<std::string>() == kFormat, "{}: format is not '{}'", meta, kFormat);
    const int v = json_at(j, meta, "version").get<int>();
    JWM_CHECK(v == kVersion, "{}: version {} (this jwm reads version {})", meta, v, kVersion);
    m.encoder = encoder_identity_from_json(json_at(j, meta, "encoder"), meta + ": encoder");
    m.frameskip = json_at(j, meta, "frameskip").get<int>();
    m.train_frames = json_at(j, meta, "train_frames").get<int>();
    m.epoch = json_at(j, meta, "epoch").get<int64_t>();
    m.step = json_at(j, meta, "step").get<int64_t>();
    m.run_config = json_at(j, meta, "run_config");
  } catch (const nlohmann::json::exception& e) {
    JWM_FAIL("{}: malformed: {}", meta, e.what());
  }
  JWM_CHECK(m.frameskip >= 1, "{}: frameskip = {}: expected ≥ 1", meta, m.frameskip);
  JWM_CHECK(m.epoch >= 0 && m.step >= 0, "{}: negative epoch or step", meta);

  PredictorConfig cfg;
  {
    SafetensorsFile f(model);
    auto it = f.metadata().find("jwm.predictor_config");
    JWM_CHECK(it != f.metadata().end(), "{}: no jwm.predictor_config in the metadata: not a jwm predictor checkpoint",
              model);
    nlohmann::json cj;
    try {
      cj = nlohmann::json::parse(it->second);
    } catch (const nlohmann::json::exception& e) {
      JWM_FAIL("{}: metadata jwm.predictor_config is not JSON: {}", model, e.what());
    }
    cfg = predictor_config_from_json(cj, model + " (metadata jwm.predictor_config)");
  }
  JWM_CHECK(m.train_frames >= 2 && m.train_frames <= cfg.frames,
            "{}: train_frames = {}: expected 2..{} (the predictor's frames)", meta, m.train_frames, cfg.frames);
  ck.w = predictor_weights_make<float>(cfg, /*with_grads=*/false, 0);
  predictor_load(model, ck.w, /*require_config=*/true);
  for (const auto& e : ck.w.table.entries)
    for (int64_t i = 0; i < e.numel; ++i)
      JWM_CHECK(std::isfinite(ck.w.params[std::size_t(e.offset + i)]), "{}: tensor '{}' holds a non-finite value",
                model, e.name);
  m.stats = norm_stats_read(stats);
  const int64_t a_env = int64_t(m.stats.action_mean.size());
  JWM_CHECK(a_env * m.frameskip == cfg.action_dim,
            "{}: {} action statistics × frameskip {} = {} but the predictor's action_dim is {}", stats, a_env,
            m.frameskip, a_env * m.frameskip, cfg.action_dim);
  if (cfg.proprio != ProprioMode::none)
    JWM_CHECK(int64_t(m.stats.proprio_mean.size()) == cfg.proprio_dim,
              "{}: {} proprio statistics but the predictor's proprio_dim is {}", stats, m.stats.proprio_mean.size(),
              cfg.proprio_dim);
  JWM_CHECK(m.stats.feature_mean.empty() || int64_t(m.stats.feature_mean.size()) == cfg.N * cfg.encoder_dim,
            "{}: feature statistics have {} entries but the predictor has {} tokens × {} features", stats,
            m.stats.feature_mean.size(), cfg.N, cfg.encoder_dim);
  JWM_CHECK(m.encoder.grid_h == cfg.grid_h && m.encoder.grid_w == cfg.grid_w && m.encoder.width == cfg.encoder_dim,
            "{}: encoder '{}' gives {}×{} tokens × {} but the predictor expects {}×{} × {}", meta, m.encoder.name,
            m.encoder.grid_h, m.encoder.grid_w, m.encoder.width, cfg.grid_h, cfg.grid_w, cfg.encoder_dim);
  ck.content_id = checkpoint_content_id(dir);
  return ck;
}

std::string checkpoint_content_id(const std::string& dir) {
  const std::string cs = dir + "/checksums.json";
  nlohmann::json listed = nlohmann::json::object();
  struct stat st {};
  if (::stat(cs.c_str(), &st) == 0) {
    try {
      listed = nlohmann::json::parse(file_read_all("checkpoint checksums", cs)).at("files");  // Note [Checked open]
    } catch (const nlohmann::json::exception& e) {
      JWM_FAIL("{}: malformed: {}", cs, e.what());
    }
  }
  Digest64 d(0x4a574d434b5054ULL);  // "JWMCKPT"
  for (const char* name : {"model.json", "model.safetensors", "norm_stats.json"}) {
    const std::string p = dir + "/" + name;
    uint64_t size = 0;
    std::string digest;
    if (listed.is_object() && listed.contains(name)) {
      try {
        // a jwm checksums.json lists digest64; a converter's may list sha256 instead (checkpoint_checksums_verify
        // accepts either): the identity takes whichever is there, tagged so the two cannot collide
        const auto& e = listed.at(name);
        size = e.at("size").get<uint64_t>();
        digest = e.contains("digest64") ? e.at("digest64").get<std::string>() : "sha256:" + e.at("sha256").get<std::string>();
      } catch (const nlohmann::json::exception& e) {
        JWM_FAIL("{}: malformed entry '{}': {}", cs, name, e.what());
      }
    } else {
      JWM_CHECK(::stat(p.c_str(), &st) == 0 && S_ISREG(st.st_mode), "{}: missing (not a jwm checkpoint directory)", p);
      size = uint64_t(st.st_size), digest = fmt::format("{:016x}", digest64_file_range(p, 0, size));
    }
    const std::string line = fmt::format("{} {} {}\n", name, size, digest);
    d.update(line.data(), line.size());
  }
  return fmt::format("{:016x}", d.digest());
}

}  // namespace jwm
