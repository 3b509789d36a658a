// train.cpp — the training loop around TrainStep (trainer/step.h). train_run reads as the algorithm: setup
// (cache, run directory, data and model, resume point, loader, validation, logs), then the epoch loop (step,
// progress, validation, end of epoch: checkpoint, logs, evaluation hand-off; preemption). Each phase is a
// function of its own below; the state they share is passed explicitly (TrainSetup: fixed at setup;
// TrainProgress: what changes step by step).
#include "trainer/train.h"

#include <fmt/ranges.h>
#include <omp.h>

#include <unistd.h>

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <filesystem>
#include <sstream>

#include "data/checkpoint.h"
#include "data/loader.h"
#include "base/check.h"
#include "base/clock.h"
#include "base/file_atomic.h"
#include "base/file_identity.h"
#include "base/sha256.h"
#include "base/stop_signals.h"
#include "trainer/run_dir.h"
#include "trainer/step.h"
#include "trainer/train_checkpoint.h"
#include "trainer/validate.h"

namespace fs = std::filesystem;

namespace jwm {

namespace {


// Runs f on rank 0 only; its error (if any) is agreed (Note [Error agreement]) so every rank fails with the same
// one line instead of the others hanging in the next collective.
void root_do(const Comm& comm, const std::function<void()>& f) {
  comm.error_agree(comm.is_root() ? error_capture(f) : std::string());
}

std::string fmt_hms(double s) {
  if (!std::isfinite(s) || s < 0) return "?";
  const int64_t t = int64_t(s + 0.5);
  return fmt::format("{}:{:02d}:{:02d}", t / 3600, int(t / 60 % 60), int(t % 60));
}

// Per-step times of one epoch (seconds) → percentiles in ms for epochs.jsonl: where a step's time goes.
struct EpochTimes {
  std::vector<double> step, forward, backward, allreduce, optimizer, loader;
  void add(const StepTimes& t, double loader_wait) {
    step.push_back(t.total), forward.push_back(t.forward), backward.push_back(t.backward);
    allreduce.push_back(t.allreduce_wait), optimizer.push_back(t.optimizer), loader.push_back(loader_wait);
  }
  static nlohmann::json pct(std::vector<double> v) {
    if (v.empty()) return nlohmann::json{{"p10", 0.0}, {"p50", 0.0}, {"p90", 0.0}, {"max", 0.0}, {"mean", 0.0}};
    std::sort(v.begin(), v.end());
    auto at = [&](double q) { return 1e3 * v[std::size_t(q * double(v.size() - 1) + 0.5)]; };
    double sum = 0;
    for (double x : v) sum += x;
    return nlohmann::json{{"p10", at(0.1)}, {"p50", at(0.5)}, {"p90", at(0.9)}, {"max", 1e3 * v.back()},
                          {"mean", 1e3 * sum / double(v.size())}};
  }
  nlohmann::json summary() const {
    return nlohmann::json{{"step_ms", pct(step)},           {"forward_ms", pct(forward)},
                          {"backward_ms", pct(backward)},   {"allreduce_wait_ms", pct(allreduce)},
                          {"optimizer_ms", pct(optimizer)}, {"loader_wait_ms", pct(loader)}};
  }
};

void append_line(const std::string& path, const std::string& line) { file_append(path, line + '\n'); }

// Drops JSONL records with "step" >= from (a resumed run re-logs them; a kill -9 may have logged past the
// checkpoint it resumes from) and calls on_kept with each record kept, in order. Rewritten atomically
// (file_write_atomic): a failed write (a full disk) is an error and leaves the log as it was, never shortened.
void jsonl_truncate(const std::string& path, int64_t from,
                    const std::function<void(const nlohmann::json&)>& on_kept = nullptr) {
  std::error_code ec;
  if (!fs::exists(fs::symlink_status(path, ec))) return;
  std::istringstream in(file_read_all("log", path));
  std::string out, line;
  while (std::getline(in, line)) {
    nlohmann::json j;
    try {
      j = nlohmann::json::parse(line);
      if (j.at("step").get<int64_t>() >= from) continue;
    } catch (...) {
      continue;  // a torn last line of a killed run
    }
    out += line + '\n';
    if (on_kept) on_kept(j);
  }
  file_write_atomic(path, out);
}

nlohmann::json loss_json(const LossReport& l) {
  return {{"total", l.total},           {"tf_visual", l.tf_visual},     {"tf_proprio", l.tf_proprio},
          {"roll_visual", l.roll_visual}, {"roll_proprio", l.roll_proprio}, {"rollout_t", l.rollout_t}};
}


// ---- the run's state, passed explicitly to each phase of train_run

// What setup fixes for the whole run: the run directory, the data, the model and the loader.
struct TrainSetup {
  fs::path run;
  std::string cfg_hash;       // run_config_hash(rc)
  nlohmann::json cfg_json;    // run_config_to_json(rc): config.json, the checkpoints' run_config
  std::shared_ptr<RunDirLock> lock;  // rank 0: the run directory's lock (Note [Run directory ownership])
  std::unique_ptr<FeatureCacheReader> cache;
  std::unique_ptr<FeatureCacheSliceSource> src;
  TrainingData td;
  int64_t G = 0, b_local = 0;  // global and per-rank batch
  PredictorWeights<float> w;
  std::unique_ptr<TrainCheckpoint> ck;  // the checkpoint resumed from (--resume)
  std::unique_ptr<TrainStep> step;
  std::unique_ptr<Loader> loader;
  int64_t ipe = 0, total_steps = 0;  // iterations per epoch, epochs × ipe
  ModelCheckpointMeta meta;
};

// Validation: a fixed sequence of validation batches (the v-th validation reads global step v of the val order).
struct TrainValidation {
  bool on = false;
  std::unique_ptr<DistributedSampler> sampler;
  std::unique_ptr<SliceAssembler> assembler;
  std::unique_ptr<ValidationWork> work;
};

struct TrainLogs {
  std::string train_jsonl, val_jsonl, epochs_csv, epochs_jsonl;  // <run>/…, written by rank 0
};

// The current epoch's accumulators for its epochs.csv row and epochs.jsonl record. The row of an epoch resumed
// mid-way covers the whole epoch (its earlier steps come from train.jsonl: prior_s); etimes only this process's.
struct EpochStats {
  double loss = 0, tf_visual = 0, prior_s = 0, t0 = 0;
  int64_t n = 0;
  EpochTimes times;  // rank 0's per-step times of this epoch in this process
};

// What changes step by step.
struct TrainProgress {
  TrainerState st;      // the data position and step count (what a checkpoint stores)
  int64_t step0 = 0;    // global step this process started from
  double t_run = 0;     // when this process's loop started (it/s, ETA)
  EpochStats epoch;
  ValReport last_val;   // the latest validation (epochs.csv)
  TrainSummary sum;
};

// ---- setup

// The cache is opened and checked against the config before any compute, and before the run directory is made
// (a refused run leaves nothing behind); node-local copies must be the same cache on every rank.
void train_open_cache(const Comm& comm, const RunConfig& rc, TrainSetup& s) {
  comm_run_agreed(comm, [&] {
    s.cache = std::make_unique<FeatureCacheReader>(rc.cache);
    train_check_cache(s.cache->info(), rc);
  });
  comm_agree_file(comm, "data.cache", rc.cache);
}

// --resume: every key of the resolved config equals the one saved in config.json when the run began.
void train_check_saved_config(const std::string& cpath, const nlohmann::json& cfg_json) {
  const std::string text = file_read_all("run config", cpath);
  nlohmann::json saved;
  try {
    saved = nlohmann::json::parse(text);
  } catch (const nlohmann::json::exception& e) {
    JWM_FAIL("{}: corrupt JSON: {}", cpath, e.what());
  }
  for (auto it = cfg_json.begin(); it != cfg_json.end(); ++it)
    for (auto kt = it->begin(); kt != it->end(); ++kt)
      JWM_CHECK(saved.contains(it.key()) && saved[it.key()].contains(kt.key()) && saved[it.key()][kt.key()] == *kt,
                "--resume: {}.{} = {} differs from the run's {} ({})", it.key(), kt.key(), kt->dump(), cpath,
                saved.contains(it.key()) && saved[it.key()].contains(kt.key()) ? saved[it.key()][kt.key()].dump()
                                                                               : std::string("absent"));
}

// Rank 0 claims and locks the run directory (Note [Run directory ownership], trainer/run_dir.h): a fresh run only
// in a new or empty directory or a restart of the same run before its first checkpoint. A fresh run saves the
// resolved config, a resumed one compares it with the saved one.
void train_claim_run_dir(const Comm& comm, const RunConfig& rc, const TrainOptions& opt, TrainSetup& s) {
  root_do(comm, [&] {
    s.lock = run_dir_claim(s.run.string(), RunIdentity{s.cfg_hash, rc.cache, run_cache_identity(rc.cache)}, opt.resume);
    std::error_code ec;
    fs::create_directories(s.run / "checkpoints", ec);
    JWM_CHECK(!ec, "{}: cannot create run directory: {}", s.run.string(), ec.message());
    const std::string cpath = (s.run / "config.json").string();
    if (!opt.resume) {
      file_write_atomic(cpath, s.cfg_json.dump(2) + '\n');
    } else if (fs::exists(cpath)) {
      train_check_saved_config(cpath, s.cfg_json);
    }
  });
  if (opt.on_run_dir_ready) opt.on_run_dir_ready();
  if (comm.is_root() && opt.progress) std::printf("resolved config:\n%s\n", s.cfg_json.dump(2).c_str());
}

// The split and the norm stats (norm_stats.json: written by rank 0 on a fresh run, read on a resumed one), the
// per-rank batch, and the freshly initialized weights.
void train_prepare_data_and_model(const Comm& comm, const RunConfig& rc, TrainSetup& s) {
  s.src = std::make_unique<FeatureCacheSliceSource>(*s.cache);
  comm_run_agreed(comm, [&] {
    s.td = training_data_prepare(*s.src, rc.data, (s.run / "norm_stats.json").string(), comm.is_root());
  });
  s.G = rc.optim.global_batch;
  JWM_CHECK(s.G % comm.size() == 0, "optimization.global_batch = {} is not divisible by the {} ranks", s.G,
            comm.size());
  s.b_local = s.G / comm.size();
  run_config_memory_check(rc, comm.size());  // a size beyond memory names its key, not a bare std::bad_alloc
  s.w = predictor_weights_make<float>(rc.predictor, true, rc.training.seed);
}

// --resume: reads checkpoints/latest on every rank and checks it belongs to this run (config, parameter table,
// the cache's encoder); its parameters and position replace the fresh ones.
void train_read_resume_point(const Comm& comm, const TrainOptions& opt, TrainSetup& s, TrainerState& st) {
  comm_run_agreed(comm, [&] {
    const std::string latest = train_checkpoint_latest(s.run.string());
    JWM_CHECK(!latest.empty(), "--resume: {} has no checkpoints/latest", s.run.string());
    s.ck = std::make_unique<TrainCheckpoint>(
        train_checkpoint_read(latest, opt.trust_unverified ? Unverified::trust : Unverified::refuse));
    const TrainCheckpoint& ck = *s.ck;
    JWM_CHECK(ck.state.config_hash == s.cfg_hash, "{}: written by a run with another resolved config (hash {} vs {})",
              ck.dir, ck.state.config_hash.substr(0, 12), s.cfg_hash.substr(0, 12));
    JWM_CHECK(ck.state.table_hash == param_table_hash(s.w.table), "{}: parameter table differs from the config's",
              ck.dir);
    const auto& e = ck.model.meta.encoder;
    JWM_CHECK(e.name == s.cache->info().encoder.name && e.weights_hash == s.cache->info().encoder.weights_hash,
              "{}: checkpoint encoder {} differs from the cache's {}", ck.dir, e.describe(),
              s.cache->info().encoder.describe());
  });
  s.w.params = s.ck->model.w.params;
  st = s.ck->state;
}

// Every rank starts from rank 0's parameters; the resolved config and the parameter table (and the parameters)
// are hashed per rank and compared with rank 0's.
void train_agree_start(const Comm& comm, TrainSetup& s) {
  comm.bcast(s.w.params.data(), s.w.params.size() * sizeof(float));
  Sha256 h;
  const std::string th = param_table_hash(s.w.table);
  h.update(s.cfg_hash.data(), s.cfg_hash.size());
  h.update(th.data(), th.size());
  h.update(s.w.params.data(), s.w.params.size() * sizeof(float));
  const auto all = comm.allgather(sha256_hex(h.digest()));
  for (int r = 1; r < comm.size(); ++r)
    JWM_CHECK(all[std::size_t(r)] == all[0], "rank {}: resolved config / parameter table hash {} differs from rank 0's {}",
              r, all[std::size_t(r)].substr(0, 12), all[0].substr(0, 12));
}

// Every rank read the checkpoint itself; the parameters were just broadcast, but the optimizer moments and the
// data position were not: a rank that read another checkpoint at the same path (node-local run directories, a
// copy left behind) would step differently, silently. Compare all of it with rank 0.
void train_agree_resume_point(const Comm& comm, const TrainCheckpoint& ck, const TrainerState& st) {
  Sha256 h;
  const int64_t pos[4] = {st.global_step, st.epoch, st.step_in_epoch, ck.opt.step};
  h.update(pos, sizeof pos);
  h.update(ck.opt.m.data(), ck.opt.m.size() * sizeof(float));
  h.update(ck.opt.v.data(), ck.opt.v.size() * sizeof(float));
  h.update(ck.model.w.params.data(), ck.model.w.params.size() * sizeof(float));
  const auto all = comm.allgather(sha256_hex(h.digest()));
  comm.error_agree(error_capture([&] {  // one error on every rank, not a hang of the others
    for (int r = 1; r < comm.size(); ++r)
      JWM_CHECK(all[std::size_t(r)] == all[0],
                "--resume {}: rank {} read a different checkpoint than rank 0 at this path (parameters, optimizer "
                "state or step differ; node-local run directories?): expected every rank to see the same run "
                "directory",
                ck.dir, r);
  }));
}

// The loader starts at the resume point: this rank's shard of each global batch, in (epoch, step) order.
void train_make_loader(const Comm& comm, const RunConfig& rc, const TrainerState& st, TrainSetup& s) {
  LoaderConfig lc;
  lc.sampler.global_batch = s.G;
  lc.sampler.rank = comm.rank();
  lc.sampler.world = comm.size();
  lc.sampler.seed = rc.data.seed;
  lc.sampler.shuffle = rc.shuffle;
  lc.sampler.drop_last = true;
  lc.sampler.steps_per_epoch = rc.optim.iterations_per_epoch;
  lc.prefetch = rc.prefetch;
  lc.start_epoch = st.epoch;
  lc.start_step = st.step_in_epoch;
  comm_run_agreed(comm, [&] { s.loader = std::make_unique<Loader>(*s.src, *s.td.train, s.td.stats, lc); });
  s.ipe = s.loader->steps_per_epoch();
  s.total_steps = rc.optim.epochs * s.ipe;
  JWM_CHECK(st.global_step == st.epoch * s.ipe + st.step_in_epoch,
            "{}: checkpoint step {} is not epoch {} x {} iterations + {}", s.ck ? s.ck->dir : s.run.string(),
            st.global_step, st.epoch, s.ipe, st.step_in_epoch);
}

TrainValidation train_make_validation(const Comm& comm, const RunConfig& rc, const TrainOptions& opt,
                                      const TrainSetup& s) {
  TrainValidation v;
  v.on = rc.training.val_every > 0 && s.td.val && s.td.val->size() > 0;
  if (v.on) {
    SamplerConfig vc;
    vc.global_batch = rc.training.val_batch * comm.size();
    vc.rank = comm.rank(), vc.world = comm.size(), vc.seed = rc.data.seed ^ 0x56414cULL, vc.shuffle = true;
    vc.drop_last = false;
    v.sampler = std::make_unique<DistributedSampler>(s.td.val->size(), vc);
    v.assembler = std::make_unique<SliceAssembler>(*s.src, s.td.val->spec(), s.td.stats, s.td.val->episodes());
    v.work = std::make_unique<ValidationWork>(
        validation_make_work(rc.predictor, rc.training.val_batch, rc.data.val_frames, rc.training.rollout_window));
  } else if (comm.is_root() && opt.progress && rc.training.val_every > 0) {
    std::printf("validation off: no validation episode has %d frames at frameskip %d\n", rc.data.val_frames,
                rc.data.train.frameskip);
  }
  return v;
}

// Rank 0 drops the log records at or past the resume point (Note on jsonl_truncate) and collects the resumed
// epoch's earlier steps from train.jsonl into ep; a fresh epochs.csv gets its header.
TrainLogs train_open_logs(const Comm& comm, const fs::path& run, const TrainerState& st, EpochStats& ep) {
  TrainLogs logs{(run / "train.jsonl").string(), (run / "val.jsonl").string(), (run / "epochs.csv").string(),
                 (run / "epochs.jsonl").string()};
  root_do(comm, [&] {
    jsonl_truncate(logs.train_jsonl, st.global_step, [&](const nlohmann::json& j) {
      try {
        if (st.step_in_epoch == 0 || !j.contains("epoch") || j.at("epoch").get<int64_t>() != st.epoch) return;
        ep.loss += j.at("loss").at("total").get<double>(), ep.tf_visual += j.at("loss").at("tf_visual").get<double>();
        ep.prior_s += j.at("time").at("step").get<double>() + j.at("time").at("loader_wait").get<double>();
      } catch (const nlohmann::json::exception& e) {
        JWM_FAIL("{}: step {}: malformed record: {}", logs.train_jsonl, j.at("step").get<int64_t>(), e.what());
      }
      ++ep.n;
    });
    jsonl_truncate(logs.val_jsonl, st.global_step);
    jsonl_truncate(logs.epochs_jsonl, st.global_step);
    if (!fs::exists(logs.epochs_csv))
      append_line(logs.epochs_csv, "epoch,steps,loss_mean,tf_visual_mean,val_l2_step1,copy_l2_step1,val_l1_step1,"
                                   "copy_l1_step1,seconds");
  });
  return logs;
}

void train_print_start(const Comm& comm, const RunConfig& rc, const TrainOptions& opt, const TrainSetup& s,
                       const TrainerState& st) {
  if (comm.is_root() && opt.progress)
    std::printf("training: %d rank(s) x %d thread(s) x batch %lld = global %lld, %lld iterations/epoch, %lld epochs, "
                "from step %lld; %s\n",
                comm.size(), omp_get_max_threads(), (long long)s.b_local, (long long)s.G, (long long)s.ipe,
                (long long)rc.optim.epochs, (long long)st.global_step, predictor_config_describe(rc.predictor).c_str());
}

// What every checkpoint of this run records besides the weights (its step and epoch are set when written).
ModelCheckpointMeta train_checkpoint_meta(const RunConfig& rc, const TrainSetup& s) {
  ModelCheckpointMeta meta;
  meta.encoder = s.cache->info().encoder;
  meta.stats = s.td.stats;
  meta.frameskip = rc.data.train.frameskip;
  meta.train_frames = rc.data.train.frames;
  meta.run_config = s.cfg_json;
  return meta;
}

// ---- the epoch loop

// Model, optimizer and trainer state of the current step into checkpoints/<name> (rank 0 writes, `latest` moves);
// returns the directory on every rank.
std::string train_write_checkpoint(const Comm& comm, TrainSetup& s, TrainProgress& p, const std::string& name) {
  std::string dir;
  s.meta.epoch = p.st.epoch, s.meta.step = p.st.global_step;
  p.st.config_hash = s.cfg_hash;
  p.st.table_hash = param_table_hash(s.w.table);
  root_do(comm, [&] { dir = train_checkpoint_write(s.run.string(), name, s.w, s.meta, s.step->optimizer(), p.st); });
  comm.bcast(dir);
  p.sum.last_checkpoint = dir;
  return dir;
}

// One optimizer step on the loader's next batch; rank 0 logs it to train.jsonl. Advances the data position.
StepResult train_take_step(const Comm& comm, TrainSetup& s, const TrainLogs& logs, TrainProgress& p) {
  TrainerState& st = p.st;
  const double tl = now_s();
  Batch b = s.loader->next();
  const double loader_wait = now_s() - tl;
  JWM_CHECK(b.epoch == st.epoch && b.step == st.step_in_epoch, "loader returned batch ({}, {}), expected ({}, {})",
            b.epoch, b.step, st.epoch, st.step_in_epoch);
  const StepResult r = s.step->run(b, st.global_step, s.total_steps);
  s.loader->recycle(std::move(b));
  p.sum.last_loss = st.last_loss = r.loss.total;
  p.epoch.loss += r.loss.total, p.epoch.tf_visual += r.loss.tf_visual, ++p.epoch.n;
  p.epoch.times.add(r.times, loader_wait);
  if (comm.is_root()) {
    nlohmann::json j{{"step", st.global_step},
                     {"epoch", st.epoch},
                     {"iter", st.step_in_epoch},
                     {"loss", loss_json(r.loss)},
                     {"grad_norm", r.grad_norm},
                     {"lr", r.lr},
                     {"wd", r.wd},
                     {"time", {{"step", r.times.total},
                               {"forward", r.times.forward},
                               {"backward", r.times.backward},
                               {"allreduce_wait", r.times.allreduce_wait},
                               {"optimizer", r.times.optimizer},
                               {"loader_wait", loader_wait}}}};
    append_line(logs.train_jsonl, j.dump());
  }
  ++st.global_step, ++st.step_in_epoch;
  return r;
}

// Rank 0's progress line every training.log_every steps and at the last.
void train_print_progress(const Comm& comm, const RunConfig& rc, const TrainOptions& opt, const TrainSetup& s,
                          const TrainProgress& p, const StepResult& r) {
  const TrainerState& st = p.st;
  if (!comm.is_root() || !opt.progress || (st.global_step % rc.training.log_every != 0 && st.global_step != s.total_steps))
    return;
  const double el = now_s() - p.t_run, its = double(st.global_step - p.step0) / el;
  std::printf("epoch %lld/%lld iter %lld/%lld | loss %.5f (tf vis %.5f) | |g| %.3f | %.2f it/s | ETA %s\n",
              (long long)st.epoch + 1, (long long)rc.optim.epochs, (long long)st.step_in_epoch, (long long)s.ipe,
              r.loss.total, r.loss.tf_visual, r.grad_norm, its, fmt_hms(double(s.total_steps - st.global_step) / its).c_str());
  std::fflush(stdout);
}

// Every training.val_every steps: the validation rollout on the next validation batch; rank 0 logs val.jsonl.
void train_validate_if_due(const Comm& comm, const RunConfig& rc, const TrainOptions& opt, TrainSetup& s,
                           TrainValidation& v, const TrainLogs& logs, TrainProgress& p) {
  const int64_t gs = p.st.global_step;  // steps done; the step just taken is gs - 1
  if (!v.on || (gs - 1) % rc.training.val_every != rc.training.val_every - 1) return;
  const int64_t k = (gs - 1) / rc.training.val_every;
  std::vector<int64_t> order;
  v.sampler->epoch_order(order, k / v.sampler->steps_per_epoch());
  Batch vb;
  loader_make_batch(vb, *v.sampler, *s.td.val, *v.assembler, order, k / v.sampler->steps_per_epoch(),
                    k % v.sampler->steps_per_epoch());
  p.last_val = validate_rollout(comm, s.step->matmul(), *v.work, s.w, vb, rc.training,
                                rng_key(rc.training.seed, 0x4e4f495345ULL, uint64_t(k)));
  if (!comm.is_root()) return;
  const ValReport& lv = p.last_val;
  append_line(logs.val_jsonl, nlohmann::json{{"step", gs - 1},
                                             {"samples", lv.samples},
                                             {"l1", lv.l1},
                                             {"l2", lv.l2},
                                             {"noisy_l1", lv.noisy_l1},
                                             {"noisy_l2", lv.noisy_l2},
                                             {"copy_l1", lv.copy_l1},
                                             {"copy_l2", lv.copy_l2}}
                                  .dump());
  if (opt.progress)
    std::printf("  val step %lld: L2 per unroll step [%s] (copy-last-frame [%s]); 1-step L1 %.5f (copy %.5f), "
                "noisy-action 1-step L2 %.5f\n",
                (long long)gs, fmt::format("{:.4g}", fmt::join(lv.l2, ", ")).c_str(),
                fmt::format("{:.4g}", fmt::join(lv.copy_l2, ", ")).c_str(), lv.l1[0], lv.copy_l1[0], lv.noisy_l2[0]);
}

// Rank 0: the finished epoch's epochs.csv row (the whole epoch) and epochs.jsonl record (this process's steps
// only: throughput; a resumed epoch's earlier steps are not timed), and its summary lines.
void train_log_epoch(const Comm& comm, const TrainOptions& opt, const TrainSetup& s, const TrainLogs& logs,
                     const TrainProgress& p, const std::string& dir) {
  if (!comm.is_root()) return;
  const EpochStats& ep = p.epoch;
  const ValReport& lv = p.last_val;
  const bool hv = !lv.l2.empty();
  const auto num = [&](const std::vector<double>& x) { return hv ? fmt::format("{:.8g}", x[0]) : std::string(); };
  append_line(logs.epochs_csv, fmt::format("{},{},{:.8g},{:.8g},{},{},{},{},{:.3f}", p.st.epoch, ep.n, ep.loss / ep.n,
                                           ep.tf_visual / ep.n, num(lv.l2), num(lv.copy_l2), num(lv.l1),
                                           num(lv.copy_l1), now_s() - ep.t0 + ep.prior_s));
  const double secs = now_s() - ep.t0;
  const int64_t steps_here = int64_t(ep.times.step.size());
  nlohmann::json ej = ep.times.summary();
  ej["step"] = p.st.global_step - 1, ej["epoch"] = p.st.epoch, ej["steps"] = steps_here, ej["seconds"] = secs;
  ej["samples_per_s"] = double(steps_here * s.G) / secs;
  ej["ranks"] = comm.size(), ej["global_batch"] = s.G, ej["threads_per_rank"] = omp_get_max_threads();
  append_line(logs.epochs_jsonl, ej.dump());
  if (opt.progress) {
    std::printf("epoch %lld: %.0f samples/s (%lld steps in %.1f s); step p50 %.2f ms, p90 %.2f ms; loader wait "
                "p50 %.2f ms; all-reduce wait p50 %.2f ms\n",
                (long long)p.st.epoch, ej["samples_per_s"].get<double>(), (long long)steps_here, secs,
                ej["step_ms"]["p50"].get<double>(), ej["step_ms"]["p90"].get<double>(),
                ej["loader_wait_ms"]["p50"].get<double>(), ej["allreduce_wait_ms"]["p50"].get<double>());
    std::printf("checkpoint %s\n", dir.c_str());
  }
}

// At the end of an epoch: its checkpoint epoch-NNNN, its log rows, then the evaluation hand-off (on_epoch_end).
// Returns whether the step just taken ended an epoch.
bool train_end_epoch_if_done(const Comm& comm, const TrainOptions& opt, TrainSetup& s, const TrainLogs& logs,
                             TrainProgress& p) {
  if (p.st.step_in_epoch != s.ipe) return false;
  ++p.st.epoch, p.st.step_in_epoch = 0;
  const std::string dir = train_write_checkpoint(comm, s, p, fmt::format("epoch-{:04d}", p.st.epoch));
  train_log_epoch(comm, opt, s, logs, p, dir);
  p.epoch = EpochStats();
  p.epoch.t0 = now_s();
  if (opt.on_epoch_end) opt.on_epoch_end(dir, p.st.epoch);
  return true;
}

// Preemption (SIGTERM/SIGUSR1, --stop-after-steps, opt.poll_stop): every rank must agree (Slurm signals them
// all, but not at the same instant). "" to go on, else why the run stops.
std::string train_stop_reason(const Comm& comm, const TrainOptions& opt, const TrainProgress& p) {
  const std::string polled = opt.poll_stop ? opt.poll_stop() : std::string();
  int64_t stop = stop_signals_received() != 0 ||
                 (opt.stop_after_steps >= 0 && p.st.global_step - p.step0 >= opt.stop_after_steps) || !polled.empty();
  stop = comm.allreduce_max(stop);
  if (!stop) return "";
  return stop_signals_received() ? "signal" : !polled.empty() ? polled : "--stop-after-steps";
}

}  // namespace

void train_check_cache(const FeatureCacheInfo& info, const RunConfig& rc) {
  const auto& p = rc.predictor;
  const std::string& f = info.path;
  JWM_CHECK(info.grid_h == p.grid_h && info.grid_w == p.grid_w,
            "{}: token grid {}x{} does not match predictor.grid_h x grid_w = {}x{}", f, info.grid_h, info.grid_w,
            p.grid_h, p.grid_w);
  JWM_CHECK(info.width == p.encoder_dim, "{}: feature width {} does not match predictor.encoder_dim = {}", f, info.width,
            p.encoder_dim);
  JWM_CHECK(int64_t(info.action_dim) * rc.data.train.frameskip == p.action_dim,
            "{}: action dim {} x data.frameskip {} = {} does not match predictor.action_dim = {}", f, info.action_dim,
            rc.data.train.frameskip, int64_t(info.action_dim) * rc.data.train.frameskip, p.action_dim);
  if (p.proprio != ProprioMode::none)
    JWM_CHECK(info.proprio_dim == p.proprio_dim, "{}: proprio dim {} does not match predictor.proprio_dim = {}", f,
              info.proprio_dim, p.proprio_dim);
  if (!rc.encoder.empty())
    JWM_CHECK(info.encoder.name == rc.encoder, "{}: built with encoder '{}' ({}), data.encoder is '{}'", f,
              info.encoder.name, info.encoder.describe(), rc.encoder);
}

TrainSummary train_run(const Comm& comm, const RunConfig& rc, const TrainOptions& opt) {
  JWM_CHECK(!opt.run_dir.empty(), "train: no run directory given");
  JWM_CHECK(!rc.cache.empty(), "train: no feature cache given (data.cache)");
  TrainSetup s;
  s.run = opt.run_dir;
  s.cfg_hash = run_config_hash(rc);
  s.cfg_json = run_config_to_json(rc);
  TrainProgress p;

  // ---- setup: cache, run directory, data, model, resume point, loader, validation, logs
  train_open_cache(comm, rc, s);
  train_claim_run_dir(comm, rc, opt, s);
  train_prepare_data_and_model(comm, rc, s);
  if (opt.resume) train_read_resume_point(comm, opt, s, p.st);
  train_agree_start(comm, s);
  if (s.ck) train_agree_resume_point(comm, *s.ck, p.st);
  s.step = std::make_unique<TrainStep>(comm, rc, s.w, s.b_local);
  if (s.ck) s.step->optimizer() = s.ck->opt;
  train_make_loader(comm, rc, p.st, s);
  TrainValidation val = train_make_validation(comm, rc, opt, s);
  const TrainLogs logs = train_open_logs(comm, s.run, p.st, p.epoch);
  train_print_start(comm, rc, opt, s, p.st);
  s.meta = train_checkpoint_meta(rc, s);

  p.sum.global_step = p.st.global_step;
  p.sum.run_dir_lock = s.lock;
  StopSignalsArmed signals;  // SIGTERM/SIGUSR1 (Slurm's preemption; mpirun forwards SIGUSR1): checkpoint and stop
  p.t_run = now_s();
  p.step0 = p.st.global_step;
  p.epoch.t0 = now_s();
  if (s.lock) s.lock->record_holder();  // every startup check passed: this run now owns the directory's logs

  // ---- the epoch loop: step, log, validate, end of epoch (checkpoint, hand-off), preemption
  while (p.st.global_step < s.total_steps) {
    const StepResult r = train_take_step(comm, s, logs, p);
    train_print_progress(comm, rc, opt, s, p, r);
    train_validate_if_due(comm, rc, opt, s, val, logs, p);
    const bool epoch_end = train_end_epoch_if_done(comm, opt, s, logs, p);
    const std::string stop = train_stop_reason(comm, opt, p);
    if (!stop.empty() && p.st.global_step < s.total_steps) {
      if (!epoch_end) train_write_checkpoint(comm, s, p, fmt::format("step-{:08d}", p.st.global_step));
      if (comm.is_root() && opt.progress)
        std::printf("stopping after step %lld (%s); checkpoint %s\n", (long long)p.st.global_step, stop.c_str(),
                    p.sum.last_checkpoint.c_str());
      p.sum.preempted = true;
      break;
    }
  }
  p.sum.global_step = p.st.global_step;
  return p.sum;
}

}  // namespace jwm
