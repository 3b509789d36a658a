// train.cpp — the training loop around TrainStep (trainer/step.h).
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
  const fs::path run(opt.run_dir);
  const std::string cfg_hash = run_config_hash(rc);
  const nlohmann::json cfg_json = run_config_to_json(rc);

  // ---- cache and startup checks: before any compute, and before the run directory is made (a refused run
  // leaves nothing behind)
  std::unique_ptr<FeatureCacheReader> cache;
  comm_run_agreed(comm, [&] {
    cache = std::make_unique<FeatureCacheReader>(rc.cache);
    train_check_cache(cache->info(), rc);
  });
  comm_agree_file(comm, "data.cache", rc.cache);  // node-local copies must be the same cache on every rank

  // ---- run directory: claimed and locked by rank 0 (Note [Run directory ownership], trainer/run_dir.h): a fresh
  // run only in a new or empty directory or a restart of the same run before its first checkpoint; resolved config
  // saved/compared
  std::shared_ptr<RunDirLock> lock;
  root_do(comm, [&] {
    lock = run_dir_claim(run.string(), RunIdentity{cfg_hash, rc.cache, run_cache_identity(rc.cache)}, opt.resume);
    std::error_code ec;
    fs::create_directories(run / "checkpoints", ec);
    JWM_CHECK(!ec, "{}: cannot create run directory: {}", run.string(), ec.message());
    const std::string cpath = (run / "config.json").string();
    if (!opt.resume) {
      file_write_atomic(cpath, cfg_json.dump(2) + '\n');
    } else if (fs::exists(cpath)) {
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
  });
  if (opt.on_run_dir_ready) opt.on_run_dir_ready();
  if (comm.is_root() && opt.progress) std::printf("resolved config:\n%s\n", cfg_json.dump(2).c_str());

  FeatureCacheSliceSource src(*cache);
  TrainingData td;
  comm_run_agreed(comm, [&] { td = training_data_prepare(src, rc.data, (run / "norm_stats.json").string(), comm.is_root()); });

  const int64_t G = rc.optim.global_batch;
  JWM_CHECK(G % comm.size() == 0, "optimization.global_batch = {} is not divisible by the {} ranks", G, comm.size());
  const int64_t b_local = G / comm.size();
  run_config_memory_check(rc, comm.size());  // a size beyond memory names its key, not a bare std::bad_alloc
  PredictorWeights<float> w = predictor_weights_make<float>(rc.predictor, true, rc.training.seed);

  // ---- resume point
  TrainerState st;
  std::unique_ptr<TrainCheckpoint> ck;
  if (opt.resume) {
    comm_run_agreed(comm, [&] {
      const std::string latest = train_checkpoint_latest(run.string());
      JWM_CHECK(!latest.empty(), "--resume: {} has no checkpoints/latest", run.string());
      ck = std::make_unique<TrainCheckpoint>(
          train_checkpoint_read(latest, opt.trust_unverified ? Unverified::trust : Unverified::refuse));
      JWM_CHECK(ck->state.config_hash == cfg_hash, "{}: written by a run with another resolved config (hash {} vs {})",
                ck->dir, ck->state.config_hash.substr(0, 12), cfg_hash.substr(0, 12));
      JWM_CHECK(ck->state.table_hash == param_table_hash(w.table), "{}: parameter table differs from the config's",
                ck->dir);
      const auto& e = ck->model.meta.encoder;
      JWM_CHECK(e.name == cache->info().encoder.name && e.weights_hash == cache->info().encoder.weights_hash,
                "{}: checkpoint encoder {} differs from the cache's {}", ck->dir, e.describe(),
                cache->info().encoder.describe());
    });
    w.params = ck->model.w.params;
    st = ck->state;
  }
  comm.bcast(w.params.data(), w.params.size() * sizeof(float));  // every rank starts from rank 0's parameters
  {
    // one hash of the resolved config and the parameter table (and the parameters) per rank, compared with rank 0's
    Sha256 h;
    const std::string th = param_table_hash(w.table);
    h.update(cfg_hash.data(), cfg_hash.size());
    h.update(th.data(), th.size());
    h.update(w.params.data(), w.params.size() * sizeof(float));
    const auto all = comm.allgather(sha256_hex(h.digest()));
    for (int r = 1; r < comm.size(); ++r)
      JWM_CHECK(all[std::size_t(r)] == all[0], "rank {}: resolved config / parameter table hash {} differs from rank 0's {}",
                r, all[std::size_t(r)].substr(0, 12), all[0].substr(0, 12));
  }
  if (ck) {
    // Every rank read the checkpoint itself; the parameters were just broadcast, but the optimizer moments and
    // the data position were not: a rank that read another checkpoint at the same path (node-local run
    // directories, a copy left behind) would step differently, silently. Compare all of it with rank 0.
    Sha256 h;
    const int64_t pos[4] = {st.global_step, st.epoch, st.step_in_epoch, ck->opt.step};
    h.update(pos, sizeof pos);
    h.update(ck->opt.m.data(), ck->opt.m.size() * sizeof(float));
    h.update(ck->opt.v.data(), ck->opt.v.size() * sizeof(float));
    h.update(ck->model.w.params.data(), ck->model.w.params.size() * sizeof(float));
    const auto all = comm.allgather(sha256_hex(h.digest()));
    comm.error_agree(error_capture([&] {  // one error on every rank, not a hang of the others
      for (int r = 1; r < comm.size(); ++r)
        JWM_CHECK(all[std::size_t(r)] == all[0],
                  "--resume {}: rank {} read a different checkpoint than rank 0 at this path (parameters, optimizer "
                  "state or step differ; node-local run directories?): expected every rank to see the same run "
                  "directory",
                  ck->dir, r);
    }));
  }

  TrainStep step(comm, rc, w, b_local);
  if (ck) step.optimizer() = ck->opt;

  LoaderConfig lc;
  lc.sampler.global_batch = G;
  lc.sampler.rank = comm.rank();
  lc.sampler.world = comm.size();
  lc.sampler.seed = rc.data.seed;
  lc.sampler.shuffle = rc.shuffle;
  lc.sampler.drop_last = true;
  lc.sampler.steps_per_epoch = rc.optim.iterations_per_epoch;
  lc.prefetch = rc.prefetch;
  lc.start_epoch = st.epoch;
  lc.start_step = st.step_in_epoch;
  std::unique_ptr<Loader> loader;
  comm_run_agreed(comm, [&] { loader = std::make_unique<Loader>(src, *td.train, td.stats, lc); });
  const int64_t ipe = loader->steps_per_epoch();
  const int64_t total_steps = rc.optim.epochs * ipe;
  JWM_CHECK(st.global_step == st.epoch * ipe + st.step_in_epoch,
            "{}: checkpoint step {} is not epoch {} x {} iterations + {}", ck ? ck->dir : run.string(), st.global_step,
            st.epoch, ipe, st.step_in_epoch);

  // validation: a fixed sequence of validation batches (v-th validation reads global step v of the val order)
  std::unique_ptr<DistributedSampler> vsampler;
  std::unique_ptr<SliceAssembler> vassembler;
  std::unique_ptr<ValidationWork> vwork;
  const bool do_val = rc.training.val_every > 0 && td.val && td.val->size() > 0;
  if (do_val) {
    SamplerConfig vc;
    vc.global_batch = rc.training.val_batch * comm.size();
    vc.rank = comm.rank(), vc.world = comm.size(), vc.seed = rc.data.seed ^ 0x56414cULL, vc.shuffle = true;
    vc.drop_last = false;
    vsampler = std::make_unique<DistributedSampler>(td.val->size(), vc);
    vassembler = std::make_unique<SliceAssembler>(src, td.val->spec(), td.stats, td.val->episodes());
    vwork = std::make_unique<ValidationWork>(
        validation_make_work(rc.predictor, rc.training.val_batch, rc.data.val_frames, rc.training.rollout_window));
  } else if (comm.is_root() && opt.progress && rc.training.val_every > 0) {
    std::printf("validation off: no validation episode has %d frames at frameskip %d\n", rc.data.val_frames,
                rc.data.train.frameskip);
  }

  const std::string jsonl = (run / "train.jsonl").string(), vjsonl = (run / "val.jsonl").string(),
                    csv = (run / "epochs.csv").string(), ejsonl = (run / "epochs.jsonl").string();
  // the epochs.csv row of an epoch resumed mid-way covers the whole epoch: its earlier steps are in train.jsonl
  double epoch_loss = 0, epoch_tfv = 0, epoch_prior_s = 0;
  int64_t epoch_n = 0;
  root_do(comm, [&] {
    jsonl_truncate(jsonl, st.global_step, [&](const nlohmann::json& j) {
      try {
        if (st.step_in_epoch == 0 || !j.contains("epoch") || j.at("epoch").get<int64_t>() != st.epoch) return;
        epoch_loss += j.at("loss").at("total").get<double>(), epoch_tfv += j.at("loss").at("tf_visual").get<double>();
        epoch_prior_s += j.at("time").at("step").get<double>() + j.at("time").at("loader_wait").get<double>();
      } catch (const nlohmann::json::exception& e) {
        JWM_FAIL("{}: step {}: malformed record: {}", jsonl, j.at("step").get<int64_t>(), e.what());
      }
      ++epoch_n;
    });
    jsonl_truncate(vjsonl, st.global_step);
    jsonl_truncate(ejsonl, st.global_step);
    if (!fs::exists(csv)) append_line(csv, "epoch,steps,loss_mean,tf_visual_mean,val_l2_step1,copy_l2_step1,val_l1_step1,"
                                           "copy_l1_step1,seconds");
  });
  if (comm.is_root() && opt.progress)
    std::printf("training: %d rank(s) x %d thread(s) x batch %lld = global %lld, %lld iterations/epoch, %lld epochs, "
                "from step %lld; %s\n",
                comm.size(), omp_get_max_threads(), (long long)b_local, (long long)G, (long long)ipe, (long long)rc.optim.epochs,
                (long long)st.global_step, predictor_config_describe(rc.predictor).c_str());

  ModelCheckpointMeta meta;
  meta.encoder = cache->info().encoder;
  meta.stats = td.stats;
  meta.frameskip = rc.data.train.frameskip;
  meta.train_frames = rc.data.train.frames;
  meta.run_config = cfg_json;

  TrainSummary sum;
  sum.global_step = st.global_step;
  sum.run_dir_lock = lock;
  StopSignalsArmed signals;  // SIGTERM/SIGUSR1 (Slurm's preemption; mpirun forwards SIGUSR1): checkpoint and stop
  const double t_run = now_s();
  const int64_t step0 = st.global_step;
  double epoch_t0 = now_s();
  EpochTimes etimes;  // rank 0's per-step times of this epoch in this process, for the epochs.jsonl summary
  ValReport last_val;
  auto checkpoint = [&](const std::string& name) {
    std::string dir;
    meta.epoch = st.epoch, meta.step = st.global_step;
    st.config_hash = cfg_hash;
    st.table_hash = param_table_hash(w.table);
    root_do(comm, [&] { dir = train_checkpoint_write(run.string(), name, w, meta, step.optimizer(), st); });
    comm.bcast(dir);
    sum.last_checkpoint = dir;
    return dir;
  };

  if (lock) lock->record_holder();  // every startup check passed: this run now owns the directory's logs
  while (st.global_step < total_steps) {
    const double tl = now_s();
    Batch b = loader->next();
    const double loader_wait = now_s() - tl;
    JWM_CHECK(b.epoch == st.epoch && b.step == st.step_in_epoch, "loader returned batch ({}, {}), expected ({}, {})",
              b.epoch, b.step, st.epoch, st.step_in_epoch);
    const StepResult r = step.run(b, st.global_step, total_steps);
    loader->recycle(std::move(b));
    sum.last_loss = st.last_loss = r.loss.total;
    epoch_loss += r.loss.total, epoch_tfv += r.loss.tf_visual, ++epoch_n;
    etimes.add(r.times, loader_wait);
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
      append_line(jsonl, j.dump());
    }
    ++st.global_step, ++st.step_in_epoch;
    if (comm.is_root() && opt.progress &&
        (st.global_step % rc.training.log_every == 0 || st.global_step == total_steps)) {
      const double el = now_s() - t_run, its = double(st.global_step - step0) / el;
      std::printf("epoch %lld/%lld iter %lld/%lld | loss %.5f (tf vis %.5f) | |g| %.3f | %.2f it/s | ETA %s\n",
                  (long long)st.epoch + 1, (long long)rc.optim.epochs, (long long)st.step_in_epoch, (long long)ipe,
                  r.loss.total, r.loss.tf_visual, r.grad_norm, its, fmt_hms(double(total_steps - st.global_step) / its).c_str());
      std::fflush(stdout);
    }
    if (do_val && (st.global_step - 1) % rc.training.val_every == rc.training.val_every - 1) {
      const int64_t v = (st.global_step - 1) / rc.training.val_every;
      std::vector<int64_t> order;
      vsampler->epoch_order(order, v / vsampler->steps_per_epoch());
      Batch vb;
      loader_make_batch(vb, *vsampler, *td.val, *vassembler, order, v / vsampler->steps_per_epoch(),
                        v % vsampler->steps_per_epoch());
      last_val = validate_rollout(comm, step.matmul(), *vwork, w, vb, rc.training, rng_key(rc.training.seed, 0x4e4f495345ULL, uint64_t(v)));
      if (comm.is_root()) {
        append_line(vjsonl, nlohmann::json{{"step", st.global_step - 1},
                                           {"samples", last_val.samples},
                                           {"l1", last_val.l1},
                                           {"l2", last_val.l2},
                                           {"noisy_l1", last_val.noisy_l1},
                                           {"noisy_l2", last_val.noisy_l2},
                                           {"copy_l1", last_val.copy_l1},
                                           {"copy_l2", last_val.copy_l2}}
                                .dump());
        if (opt.progress)
          std::printf("  val step %lld: L2 per unroll step [%s] (copy-last-frame [%s]); 1-step L1 %.5f (copy %.5f), "
                      "noisy-action 1-step L2 %.5f\n",
                      (long long)st.global_step, fmt::format("{:.4g}", fmt::join(last_val.l2, ", ")).c_str(),
                      fmt::format("{:.4g}", fmt::join(last_val.copy_l2, ", ")).c_str(), last_val.l1[0],
                      last_val.copy_l1[0], last_val.noisy_l2[0]);
      }
    }
    bool epoch_end = false;
    if (st.step_in_epoch == ipe) {
      epoch_end = true;
      ++st.epoch, st.step_in_epoch = 0;
      const std::string dir = checkpoint(fmt::format("epoch-{:04d}", st.epoch));
      if (comm.is_root()) {
        const bool hv = !last_val.l2.empty();
        append_line(csv, fmt::format("{},{},{:.8g},{:.8g},{},{},{},{},{:.3f}", st.epoch, epoch_n, epoch_loss / epoch_n,
                                     epoch_tfv / epoch_n, hv ? fmt::format("{:.8g}", last_val.l2[0]) : "",
                                     hv ? fmt::format("{:.8g}", last_val.copy_l2[0]) : "",
                                     hv ? fmt::format("{:.8g}", last_val.l1[0]) : "",
                                     hv ? fmt::format("{:.8g}", last_val.copy_l1[0]) : "",
                                     now_s() - epoch_t0 + epoch_prior_s));
        // epochs.jsonl measures this process's steps only (throughput): a resumed epoch's earlier steps are not timed
        const double secs = now_s() - epoch_t0;
        const int64_t steps_here = int64_t(etimes.step.size());
        nlohmann::json ej = etimes.summary();
        ej["step"] = st.global_step - 1, ej["epoch"] = st.epoch, ej["steps"] = steps_here, ej["seconds"] = secs;
        ej["samples_per_s"] = double(steps_here * G) / secs;
        ej["ranks"] = comm.size(), ej["global_batch"] = G, ej["threads_per_rank"] = omp_get_max_threads();
        append_line(ejsonl, ej.dump());
        if (opt.progress) {
          std::printf("epoch %lld: %.0f samples/s (%lld steps in %.1f s); step p50 %.2f ms, p90 %.2f ms; loader wait "
                      "p50 %.2f ms; all-reduce wait p50 %.2f ms\n",
                      (long long)st.epoch, ej["samples_per_s"].get<double>(), (long long)steps_here, secs,
                      ej["step_ms"]["p50"].get<double>(), ej["step_ms"]["p90"].get<double>(),
                      ej["loader_wait_ms"]["p50"].get<double>(), ej["allreduce_wait_ms"]["p50"].get<double>());
          std::printf("checkpoint %s\n", dir.c_str());
        }
      }
      etimes = EpochTimes();
      epoch_loss = epoch_tfv = epoch_prior_s = 0, epoch_n = 0, epoch_t0 = now_s();
      if (opt.on_epoch_end) opt.on_epoch_end(dir, st.epoch);
    }
    // preemption: every rank must agree (Slurm signals them all, but not at the same instant)
    const std::string polled = opt.poll_stop ? opt.poll_stop() : std::string();
    int64_t stop = stop_signals_received() != 0 || (opt.stop_after_steps >= 0 && st.global_step - step0 >= opt.stop_after_steps) ||
                   !polled.empty();
    stop = comm.allreduce_max(stop);
    if (stop && st.global_step < total_steps) {
      if (!epoch_end) checkpoint(fmt::format("step-{:08d}", st.global_step));
      if (comm.is_root() && opt.progress)
        std::printf("stopping after step %lld (%s); checkpoint %s\n", (long long)st.global_step,
                    stop_signals_received() ? "signal" : !polled.empty() ? polled.c_str() : "--stop-after-steps",
                    sum.last_checkpoint.c_str());
      sum.preempted = true;
      break;
    }
  }
  sum.global_step = st.global_step;
  return sum;
}

}  // namespace jwm
