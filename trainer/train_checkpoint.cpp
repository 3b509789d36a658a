// train_checkpoint.cpp — atomic checkpoint directories (temp dir, fsync, rename, symlink swap).
#include "trainer/train_checkpoint.h"

#include <fcntl.h>
#include <signal.h>
#include <unistd.h>

#include <cerrno>
#include <cmath>
#include <cstdlib>
#include <cstring>
#include <filesystem>

#include "base/check.h"
#include "base/file_atomic.h"
#include "base/file_identity.h"
#include "model/safetensors.h"
#include "base/sha256.h"

namespace fs = std::filesystem;

namespace jwm {

std::string param_table_hash(const ParamTable& t) {
  std::string s;
  for (const auto& e : t.entries) {
    s += e.name + "(";
    for (auto d : e.shape) s += std::to_string(d) + ",";
    s += ")@" + std::to_string(e.offset) + (e.decay ? "d;" : ";");
  }
  Sha256 h;
  h.update(s.data(), s.size());
  return sha256_hex(h.digest());
}

std::string train_checkpoint_latest(const std::string& run_dir) {
  const fs::path l = fs::path(run_dir) / "checkpoints" / "latest";
  std::error_code ec;
  return fs::exists(l, ec) ? l.string() : std::string();
}

std::string train_checkpoint_write(const std::string& run_dir, const std::string& name,
                                   const PredictorWeights<float>& w, const ModelCheckpointMeta& meta,
                                   const AdamWState& opt, const TrainerState& st) {
  const fs::path ck = fs::path(run_dir) / "checkpoints";
  const fs::path tmp = ck / (".partial-" + name), fin = ck / name;
  std::error_code ec;
  fs::create_directories(ck, ec);
  JWM_CHECK(!ec, "{}: cannot create: {}", ck.string(), ec.message());
  fs::remove_all(tmp, ec);
  fs::create_directory(tmp, ec);
  JWM_CHECK(!ec, "{}: cannot create: {}", tmp.string(), ec.message());

  model_checkpoint_write(tmp.string(), w, meta);
  const std::string optim = (tmp / "optim.safetensors").string();
  const int64_t bytes = int64_t(opt.m.size() * sizeof(float));
  safetensors_write(optim,
                    {{"adamw.exp_avg", "F32", {int64_t(opt.m.size())}, opt.m.data(), bytes},
                     {"adamw.exp_avg_sq", "F32", {int64_t(opt.v.size())}, opt.v.data(), bytes}},
                    {{"jwm.adamw_step", std::to_string(opt.step)}, {"jwm.table_hash", param_table_hash(w.table)}});
  const nlohmann::json sj{{"format", "jwm-trainer-state"},
                          {"format_version", 1},
                          {"global_step", st.global_step},
                          {"epoch", st.epoch},
                          {"step_in_epoch", st.step_in_epoch},
                          {"adamw_step", opt.step},
                          {"config_hash", st.config_hash},
                          {"table_hash", st.table_hash},
                          {"last_loss", st.last_loss}};
  const std::string sp = (tmp / "trainer_state.json").string();
  file_write_atomic(sp, sj.dump(2) + "\n");
  checkpoint_checksums_write(tmp.string());  // again, now over the optimizer and trainer state too

  if (const char* c = std::getenv("JWM_TRAIN_CRASH_IN_CHECKPOINT"); c && name == c) ::kill(::getpid(), SIGKILL);

  fs::remove_all(fin, ec);  // a same-named older checkpoint (re-run of a resumed epoch): replaced whole
  file_publish(tmp.string(), fin.string(), /*dir=*/true);
  const fs::path lt = ck / ".latest.partial";
  fs::remove(lt, ec);
  fs::create_directory_symlink(name, lt, ec);
  JWM_CHECK(!ec, "{}: cannot create symlink: {}", lt.string(), ec.message());
  fs::rename(lt, ck / "latest", ec);
  JWM_CHECK(!ec, "{}: cannot update: {}", (ck / "latest").string(), ec.message());
  file_fsync(ck.string(), true);
  return fin.string();
}

TrainCheckpoint train_checkpoint_read(const std::string& dir_in, Unverified unverified) {
  std::error_code ec;
  const fs::path dir = fs::canonical(dir_in, ec);
  JWM_CHECK(!ec, "{}: no checkpoint directory: {}", dir_in, ec.message());
  TrainCheckpoint ck;
  ck.dir = dir.string();
  // the optimizer and loop state are covered by checksums.json too: they resume the run as much as the weights do
  ck.model = model_checkpoint_read(dir.string(), unverified, {"optim.safetensors", "trainer_state.json"});
  const ParamTable& t = ck.model.w.table;
  const std::string sp = (dir / "trainer_state.json").string();
  nlohmann::json sj;
  try {
    sj = nlohmann::json::parse(file_read_all("training checkpoint", sp));
  } catch (const nlohmann::json::exception& e) {
    JWM_FAIL("{}: corrupt JSON: {}", sp, e.what());
  }
  try {
    JWM_CHECK(sj.at("format").get<std::string>() == "jwm-trainer-state", "{}: key 'format' is not jwm-trainer-state", sp);
    ck.state.global_step = sj.at("global_step").get<int64_t>();
    ck.state.epoch = sj.at("epoch").get<int64_t>();
    ck.state.step_in_epoch = sj.at("step_in_epoch").get<int64_t>();
    ck.state.config_hash = sj.at("config_hash").get<std::string>();
    ck.state.table_hash = sj.at("table_hash").get<std::string>();
    ck.state.last_loss = sj.at("last_loss").get<double>();
    ck.opt.step = sj.at("adamw_step").get<int64_t>();
  } catch (const nlohmann::json::exception& e) {
    JWM_FAIL("{}: missing or mistyped key: {}", sp, e.what());
  }
  JWM_CHECK(ck.state.global_step >= 0 && ck.state.epoch >= 0 && ck.state.step_in_epoch >= 0 && ck.opt.step >= 0,
            "{}: negative step counters", sp);
  JWM_CHECK(ck.state.table_hash == param_table_hash(t), "{}: table_hash does not match the model's parameter table", sp);
  const std::string op = (dir / "optim.safetensors").string();
  SafetensorsFile f(op);
  ck.opt.m.resize(std::size_t(t.total));
  ck.opt.v.resize(std::size_t(t.total));
  f.read_f32("adamw.exp_avg", ck.opt.m.data(), {t.total});
  f.read_f32("adamw.exp_avg_sq", ck.opt.v.data(), {t.total});
  const auto& md = f.metadata();
  JWM_CHECK(md.count("jwm.adamw_step") && md.at("jwm.adamw_step") == std::to_string(ck.opt.step),
            "{}: adamw step in metadata differs from trainer_state.json ({})", op, ck.opt.step);
  for (std::size_t i = 0; i < ck.opt.m.size(); ++i)
    JWM_CHECK(std::isfinite(ck.opt.m[i]) && std::isfinite(ck.opt.v[i]) && ck.opt.v[i] >= 0,
              "{}: AdamW moment {} is not finite (or v < 0)", op, i);
  return ck;
}

}  // namespace jwm
