// bench_train.cpp — `jwm bench train`: the training step of trainer/step.h (TrainStep::run, the function
// `jwm train` runs) on batches from the real prefetching Loader over an in-memory source, split into forward,
// backward, all-reduce wait, optimizer and loader wait; the fraction of the all-reduce hidden behind the
// backward; and weak-scaling efficiency 1 → 2 ranks (1 thread each, same per-rank batch).
//
// The parent spawns `mpirun -n R <self> bench train --worker` for R = 1 and 2 per case; each worker times
// `iters` steps after one warm-up and prints one JSON line (rank 0's medians). Reference measured in the same
// worker: the blocking MPI_Allreduce of the whole gradient arena (allreduce_blocking_ms) — the time the
// overlap has to hide. Two fractions are reported, both clamped to [0, 1]:
//   allreduce_hidden_fraction = 1 − wait / blocking: the share of the reduction not waited for at the end;
//   allreduce_hidden_fraction_net = 1 − (wait + progress) / blocking: also charging the time spent inside
//     ready()/progress() calls, where (Note [MPI progress]) Open MPI does the shared-memory copies and sums on
//     the calling thread — the honest figure when no core is free for communication;
//   allreduce_hidden_fraction_excl_skew = 1 − exposed / blocking, exposed = max over ranks of (wait − skew),
//     skew = (last rank's backward end) − (this rank's): the part of the wait that is communication, not
//     waiting for a slower rank (a blocking reduction would wait for that rank too), on the worst rank. Every
//     rank stamps its backward end with steady_clock, which all processes of one node share (the bench runs
//     on one node). rank_skew_ms is rank 0's skew, rank_spread_ms last − first backward end.
// Weak-scaling efficiency = step time at 1 rank / step time at 2 ranks. On a 2-core machine the two ranks
// share the memory bandwidth and the cores with whatever else runs: the figure is a lower bound.
#include <CLI/CLI.hpp>
#include <fmt/format.h>
#include <omp.h>
#include <unistd.h>

#include <algorithm>
#include <array>
#include <cstdio>
#include <cstring>
#include <nlohmann/json.hpp>
#include <random>

#include "comm/comm.h"
#include "data/loader.h"
#include "base/check.h"
#include "base/clock.h"
#include "base/subprocess.h"
#include "base/cli_checks.h"
#include "bench/cli.h"
#include "trainer/step.h"

namespace jwm {
namespace {

struct Opts {
  std::string cases = "cpu";
  int iters = 3;
  int64_t batch = 8;
  bool json = false, worker = false;
  std::string worker_case;
  std::string progress = "calls";  // training.reduce_progress of the step
};


RunConfig case_config(const std::string& name, int64_t batch_per_rank, int world, const std::string& progress) {
  RunConfig rc;  // paper defaults: Wall JEPA-WM, TF + R = 2 rollout, W^t = 3, frameskip 5, T = 4
  if (name == "cpu") {
    auto& c = rc.predictor;  // bench predictor's CPU-scale shape (8×8 tokens of the pyramid encoder, width 12)
    c.grid_h = c.grid_w = 8, c.encoder_dim = 12, c.embed_dim = 240, c.heads = 8;
  } else {
    JWM_CHECK(name == "paper", "--case '{}': expected cpu, paper or all", name);
  }
  predictor_config_finalize(rc.predictor, "bench train " + name);
  rc.optim.global_batch = batch_per_rank * world;
  rc.training.reduce_progress = reduce_progress_parse(progress, "--progress");
  return rc;
}

// Synthetic episodes in RAM with the case's shapes (Wall-like: 50 frames, 2-d actions and proprio).
MemorySliceSource make_source(const PredictorConfig& c, int eps) {
  MemorySliceSource src(int(c.N), int(c.encoder_dim), 2, int(c.proprio_dim));
  std::mt19937_64 g(5);
  std::normal_distribution<float> nd(0, 1);
  for (int e = 0; e < eps; ++e) {
    MemorySliceSource::Ep ep;
    ep.T = 50;
    ep.z.resize(std::size_t(ep.T * c.N * c.encoder_dim));
    ep.actions.resize(std::size_t(ep.T * 2));
    ep.proprio.resize(std::size_t(ep.T * c.proprio_dim));
    for (auto* v : {&ep.z, &ep.actions, &ep.proprio})
      for (auto& x : *v) x = nd(g);
    src.add(std::move(ep));
  }
  return src;
}

double median(std::vector<double> v) {
  std::sort(v.begin(), v.end());
  return v.empty() ? 0 : v[v.size() / 2];
}

void worker_run(const Opts& o) {
  MpiSession session(nullptr, nullptr);
  Comm comm;
  const RunConfig rc = case_config(o.worker_case, o.batch, comm.size(), o.progress);
  const auto& c = rc.predictor;
  MemorySliceSource src = make_source(c, 12);
  std::vector<int64_t> eps(12), lens;
  for (int i = 0; i < 12; ++i) eps[std::size_t(i)] = i;
  lens = source_lengths(src, eps);
  SliceIndex index(SliceMode::every_offset, rc.data.train, eps, lens, 1);
  const NormStats stats = norm_stats_identity(2, int(c.proprio_dim));
  LoaderConfig lc;
  lc.sampler.global_batch = rc.optim.global_batch;
  lc.sampler.rank = comm.rank(), lc.sampler.world = comm.size(), lc.sampler.seed = 1;
  Loader loader(src, index, stats, lc);
  auto w = predictor_weights_make<float>(c, true, 1);
  TrainStep step(comm, rc, w, o.batch);
  std::vector<double> t_step, t_fwd, t_bwd, t_wait, t_opt, t_load, t_done, t_prog, t_skew, t_spread, t_exp;
  for (int it = 0; it <= o.iters; ++it) {
    comm.barrier();
    const double t0 = now_s();
    Batch b = loader.next();
    const double lw = now_s() - t0;
    const StepResult r = step.run(b, it, 1000);
    loader.recycle(std::move(b));
    // every rank's (backward end, wait); one node, so the clocks agree. A rank's skew is the wait a slower
    // rank forces on it; what it waits beyond that is communication. Exposed = the worst rank's.
    const double mine[2] = {r.times.backward_end_clock, r.times.allreduce_wait};
    double last = mine[0], first = mine[0], exposed = 0;
    std::vector<std::array<double, 2>> all;
    for (const auto& e : comm.allgather(std::string(reinterpret_cast<const char*>(mine), sizeof mine))) {
      JWM_CHECK(e.size() == sizeof mine, "bench train: rank timing of {} bytes, expected {}", e.size(), sizeof mine);
      std::memcpy(all.emplace_back().data(), e.data(), sizeof mine);
      last = std::max(last, all.back()[0]), first = std::min(first, all.back()[0]);
    }
    for (const auto& a : all) exposed = std::max(exposed, a[1] - (last - a[0]));
    if (it == 0) continue;  // warm-up: primitive creation, first-touch page faults
    t_step.push_back(r.times.total + lw), t_fwd.push_back(r.times.forward), t_bwd.push_back(r.times.backward);
    t_wait.push_back(r.times.allreduce_wait), t_opt.push_back(r.times.optimizer), t_load.push_back(lw);
    t_done.push_back(r.times.allreduce_done_early), t_prog.push_back(r.times.allreduce_progress);
    t_skew.push_back(last - mine[0]), t_spread.push_back(last - first), t_exp.push_back(exposed);
  }
  // reference: the same reduction, blocking, not overlapped
  std::vector<double> t_block;
  for (int k = 0; k < 3; ++k) {
    comm.barrier();
    const double t0 = now_s();
    comm.allreduce_sum(w.grads.data(), w.grads.size());
    t_block.push_back(now_s() - t0);
  }
  if (!comm.is_root()) return;
  const double step_s = median(t_step), block = median(t_block), wait = median(t_wait), prog = median(t_prog);
  auto frac = [&](double exposed) {
    return comm.size() > 1 && block > 0 ? nlohmann::json(std::clamp(1.0 - exposed / block, 0.0, 1.0))
                                        : nlohmann::json(nullptr);
  };
  nlohmann::json j{{"case", o.worker_case},
                   {"ranks", comm.size()},
                   {"reduce_progress", o.progress},
                   {"threads_per_rank", omp_get_max_threads()},
                   {"batch_per_rank", o.batch},
                   {"params", w.table.total},
                   {"step_ms", 1e3 * step_s},
                   {"forward_ms", 1e3 * median(t_fwd)},
                   {"backward_ms", 1e3 * median(t_bwd)},
                   {"allreduce_wait_ms", 1e3 * wait},
                   {"allreduce_progress_ms", 1e3 * median(t_prog)},
                   {"optimizer_ms", 1e3 * median(t_opt)},
                   {"loader_wait_ms", 1e3 * median(t_load)},
                   {"loader_wait_fraction", median(t_load) / step_s},
                   {"allreduce_blocking_ms", 1e3 * block},
                   {"allreduce_hidden_fraction", frac(wait)},
                   {"allreduce_hidden_fraction_net", frac(wait + prog)},
                   {"rank_skew_ms", 1e3 * median(t_skew)},
                   {"rank_spread_ms", 1e3 * median(t_spread)},
                   {"allreduce_exposed_ms", 1e3 * median(t_exp)},
                   {"allreduce_hidden_fraction_excl_skew", frac(median(t_exp))},
                   {"gflop_per_step", step.matmul().stats.flops / double(o.iters + 1) / 1e9},
                   {"chunks_done_before_wait", median(t_done)},
                   {"iters", o.iters}};
  std::printf("%s\n", j.dump().c_str());
  std::fflush(stdout);
}

void bench_train_run(const Opts& o) {
  if (o.worker) return worker_run(o);
  std::vector<std::string> cases;
  if (o.cases == "cpu" || o.cases == "all") cases.push_back("cpu");
  if (o.cases == "paper" || o.cases == "all") cases.push_back("paper");
  JWM_CHECK(!cases.empty(), "--case '{}': expected cpu, paper or all", o.cases);
  auto log = [&](const std::string& s) {
    std::fprintf(o.json ? stderr : stdout, "%s\n", s.c_str());
    std::fflush(o.json ? stderr : stdout);
  };
  log(fmt::format("jwm bench train: TF + R=2 rollout + all-reduce + clip + AdamW, batch {} per rank, 1 thread per "
                  "rank, all-reduce progress by {}, median of {} steps after 1 warm-up (machine shared: timings are "
                  "noisy)",
                  o.batch, o.progress, o.iters));
  for (const auto& cs : cases) {
    nlohmann::json per[2];
    for (int R = 1; R <= 2; ++R) {
      const std::string cmd = fmt::format(
          "OMP_NUM_THREADS=1 OMP_WAIT_POLICY=passive mpirun --oversubscribe -n {} /proc/{}/exe bench train --worker "
          "--worker-case {} --iters {} --batch {} --progress {} 2>&1",
          R, getpid(), cs, o.iters, o.batch, o.progress);
      std::string out;
      const int rc = subprocess_capture(cmd, out);
      JWM_CHECK(rc == 0, "bench train: worker ({} ranks, case {}) failed with status {}: {}", R, cs, rc, out);
      const auto pos = out.rfind("{\"");
      JWM_CHECK(pos != std::string::npos, "bench train: no JSON from the worker: {}", out);
      per[R - 1] = nlohmann::json::parse(out.substr(pos));
    }
    const double eff = per[0]["step_ms"].get<double>() / per[1]["step_ms"].get<double>();
    for (int R = 1; R <= 2; ++R) {
      auto& j = per[R - 1];
      j["weak_scaling_efficiency"] = R == 2 ? nlohmann::json(eff) : nlohmann::json(1.0);
      auto pct = [&](const char* key) {
        return j[key].is_null() ? std::string("n/a") : fmt::format("{:.0f}%", 100 * j[key].get<double>());
      };
      log(fmt::format("{:<6} ranks {}  step {:8.1f} ms = fwd {:7.1f} + bwd {:7.1f} + allreduce wait {:6.1f} + optim "
                      "{:5.1f} + loader wait {:5.2f}; blocking allreduce {:6.1f} ms, rank skew {:5.1f} ms, hidden {} "
                      "(beyond the skew {}, net of progress calls {}); weak scaling {:.2f}",
                      cs, R, j["step_ms"].get<double>(), j["forward_ms"].get<double>(), j["backward_ms"].get<double>(),
                      j["allreduce_wait_ms"].get<double>(), j["optimizer_ms"].get<double>(),
                      j["loader_wait_ms"].get<double>(), j["allreduce_blocking_ms"].get<double>(),
                      j["rank_skew_ms"].get<double>(), pct("allreduce_hidden_fraction"),
                      pct("allreduce_hidden_fraction_excl_skew"), pct("allreduce_hidden_fraction_net"),
                      j["weak_scaling_efficiency"].get<double>()));
      if (o.json) std::printf("%s\n", j.dump().c_str());
    }
  }
}

}  // namespace

void bench_train_register(CLI::App& bench) {
  auto o = std::make_shared<Opts>();
  CLI::App* s = bench.add_subcommand("train", "Training step split, all-reduce overlap and weak scaling 1 -> 2 ranks");
  s->add_option("--case", o->cases, "cpu, paper or all")->capture_default_str();
  s->add_option("--iters", o->iters, "timed steps per run (median)")->capture_default_str()->check(cli_int_in(1, 1000000));
  s->add_option("--batch", o->batch, "batch per rank")->capture_default_str()->check(cli_int_in(1, 1 << 16));
  s->add_option("--progress", o->progress, "who drives the overlapped all-reduce: calls (after every GEMM) or thread")
      ->capture_default_str()
      ->check(CLI::IsMember({"calls", "thread"}));
  s->add_flag("--json", o->json, "one JSON object per (case, ranks) on stdout");
  s->add_flag("--worker", o->worker, "internal: one timed run under mpirun")->group("");
  s->add_option("--worker-case", o->worker_case, "internal")->group("");
  s->callback([o] { bench_train_run(*o); });
}

}  // namespace jwm
