// bench_planner.cpp — `jwm bench planner`: the CEM unroll (K candidates × H model steps, sliding window W^p = 2, fed-back
// tokens and proprio embeddings) at the paper's Wall shapes and at the CPU-scale shape, against
//   * the GEMM peak of this machine, measured in the same run, and
//   * a PyTorch CEM unroll of the same architecture (tests/reference/bench_planner_ref.py), same candidates, threads.
// FLOPs are counted by MatmulCtx (2·M·N·K of every executed matmul). One CEM iteration is the unroll of all
// candidates; `plan_s` extrapolates the measured unroll to a full paper-budget replan (N = 300 candidates, J = 30
// iterations: plan_s = t_unroll · (300 / K) · 30) — the cost is linear in the candidates (chunks of K) and identical
// per iteration. The elite update is O(N·H·A) and not timed.
#include <fmt/format.h>
#include <omp.h>

#include <cstdio>
#include <functional>
#include <cstdlib>
#include <fstream>
#include <nlohmann/json.hpp>

#include "base/check.h"
#include "base/clock.h"
#include "base/cli_checks.h"
#include "base/rng.h"
#include "bench/bench_util.h"
#include "eval/plan/objective.h"
#include "eval/plan/planner.h"
#include "eval/plan/unroll.h"
#include "model/predictor_plan.h"
#include "trainer/run_config.h"
#include "bench/cli.h"

#include <CLI/CLI.hpp>

namespace jwm {
namespace {

struct PlanBenchOpts {
  std::string cases = "all", precision = "fp32";
  int64_t paper_k = 4, cpu_k = 32, horizon = 6, window = 2, samples = 300, iterations = 30;
  int reps = 5;                   // interleaved repetitions of (peak, replan)
  int64_t paper_iterations = 1;   // CEM iterations timed at the paper shape (the rest are the same work)
  double memory_mb = kPlanMemoryMb;
  bool json = false, no_pytorch = false;
  std::string config;             // a run config: its predictor replaces the built-in CPU-scale shape
  std::vector<std::string> sets;  // section.key=value overrides of config
};


struct UnrollRun {
  double s = 0, flops = 0, cpu_s = 0;  // wall seconds, matmul FLOPs, process CPU seconds
};

// One replan as `jwm eval` runs it: CEM (N samples x J iterations, K_e = 10) whose batch cost is plan_unroll_run —
// the eval's own chunked unroll (Note [One chunk rule]) — and the L2 objective against a fixed goal. Only the
// encoder call per replan (one frame) is left out. Returns the wall time and the matmul FLOPs.
UnrollRun time_replan(MatmulCtx& mm, PlanUnroll& pu, const PredictorWeights<float>& w, int64_t N, int64_t J,
                      int64_t H, uint64_t seed) {
  const PredictorConfig& c = w.cfg;
  const int64_t V = c.N * c.encoder_dim, Pq = predictor_proprio_floats(c);
  std::vector<float> ctx_v(static_cast<std::size_t>(V)), ctx_p(static_cast<std::size_t>(std::max<int64_t>(Pq, 1)));
  std::vector<float> goal_v(ctx_v.size()), goal_p(ctx_p.size());
  uint64_t st = rng_key(seed, 1);
  for (auto* v : {&ctx_v, &ctx_p, &goal_v, &goal_p})
    for (auto& x : *v) x = float(rng_normal(st));
  std::vector<float> vis(static_cast<std::size_t>(N * V)), prop(static_cast<std::size_t>(N * std::max<int64_t>(Pq, 1)));
  ObjectiveConfig oc;
  const PlanBatchCost cost = [&](const float* a, int64_t S, float* out) {
    plan_unroll_run(mm, pu, w, ctx_v.data(), ctx_p.data(), a, S, H, /*last_only=*/true, vis.data(), prop.data());
    for (int64_t k = 0; k < S; ++k)
      out[k] = float(objective_cost(oc, vis.data() + k * V, prop.data() + k * Pq, goal_v.data(), goal_p.data(), 1, V,
                                    Pq, nullptr, nullptr));
  };
  PlannerConfig pc;
  pc.samples = N, pc.iterations = J;
  const double f0 = mm.stats.flops, t0 = now_s(), c0 = bench_cpu_s();
  plan_cem(pc, H, c.action_dim, cost, seed);
  return {now_s() - t0, mm.stats.flops - f0, bench_cpu_s() - c0};
}

double run_pytorch(const PredictorConfig& c, int64_t K, int64_t H, int64_t W, int threads, std::string& note) {
  const auto j = bench_pytorch_run(bench_source_dir() + "/tests/reference/bench_planner_ref.py",
                                   fmt::format("{} --K {} --H {} --W {} --threads {}", bench_pytorch_predictor_args(c),
                                               K, H, W, threads),
                                   threads, note);
  if (!j || !j->contains("s")) return -1;
  note = j->value("blas", std::string(""));
  return j->at("s").get<double>();
}

struct PlanCase {
  std::string name;
  PredictorConfig cfg;
  int64_t J;  // CEM iterations timed
};

// The cases `--case` names, in the order they are run and printed.
std::vector<PlanCase> bench_planner_cases(const PlanBenchOpts& o) {
  std::vector<PlanCase> cases;
  JWM_CHECK(o.horizon >= 1 && o.window >= 1 && o.samples >= 1 && o.iterations >= 1 && o.reps >= 1 &&
                o.paper_iterations >= 1,
            "bench planner: horizon, window, samples, iterations, reps, paper-iterations must be >= 1");
  if (o.cases == "all" || o.cases == "paper")
    cases.push_back({"paper", bench_paper_config("adaln"), std::min(o.paper_iterations, o.iterations)});
  if (o.cases == "all" || o.cases == "cpu") {
    const PredictorConfig cpu = o.config.empty() ? bench_cpu_config("adaln") : run_config_load(o.config, o.sets).predictor;
    cases.push_back({o.config.empty() ? "cpu" : "config", cpu, o.iterations});
  }
  // the CPU-scale configs users train, by name: --case wall_cpu (configs/train/wall_cpu.yaml), ...
  for (const std::string& name : bench_cpu_config_names())
    if (o.cases == name || o.cases == "configs")
      cases.push_back({name, run_config_load(bench_cpu_config_path(name), {}).predictor, o.iterations});
  JWM_CHECK(o.sets.empty() || !o.config.empty(), "bench planner: --set needs --config");
  JWM_CHECK(!cases.empty(), "--case '{}': expected paper, cpu, all, configs or one of {}", o.cases,
            fmt::join(bench_cpu_config_names(), ", "));
  return cases;
}

// One case's replans over the repetitions, scaled to the config's full J iterations.
struct PlanMeasured {
  BenchStat sec, frac, peak, csec, cfrac;  // replan wall s, wall fraction, peak GFLOP/s, replan CPU s, CPU fraction
  double flops = 0;                        // matmul FLOPs of the timed bc.J iterations (last repetition)
  double gflops = 0;                       // at the median replan
  int64_t chunk = 0;                       // candidates per chunk of the eval's chunk rule
};

// reps interleaved (peak, replan) pairs after one warm-up replan (Note [Interleaved peak]).
PlanMeasured bench_planner_measure(const PlanBenchOpts& o, Precision prec, const PlanCase& bc) {
  const PredictorConfig& c = bc.cfg;
  JWM_CHECK(o.window <= c.frames - 1, "--window {}: expected <= {} for case {}", o.window, c.frames - 1, bc.name);
  MatmulCtx mm(prec);
  const auto w = predictor_weights_make<float>(c, false, 1);
  PlanUnroll pu = plan_unroll_make(c, o.samples, o.horizon, o.window, o.memory_mb);
  time_replan(mm, pu, w, o.samples, 1, o.horizon, 99);  // warm-up: primitives, pages
  std::vector<double> peaks, secs, fracs, cpu_secs, cpu_fracs;
  double flops = 0;
  for (int r = 0; r < o.reps; ++r) {
    const BenchPeak pk = bench_peak_measure(prec);
    peaks.push_back(pk.wall_gflops);
    const UnrollRun run = time_replan(mm, pu, w, o.samples, bc.J, o.horizon, 7 + uint64_t(r));
    flops = run.flops;
    const double scale = double(o.iterations) / double(bc.J);  // J timed of the config's iterations
    secs.push_back(run.s * scale), cpu_secs.push_back(run.cpu_s * scale);
    fracs.push_back(run.flops / run.s / 1e9 / pk.wall_gflops);
    cpu_fracs.push_back(run.cpu_s > 0 && pk.cpu_gflops > 0 ? run.flops / run.cpu_s / 1e9 / pk.cpu_gflops : 0.0);
  }
  PlanMeasured m;
  m.sec = bench_stat(secs), m.frac = bench_stat(fracs), m.peak = bench_stat(peaks), m.csec = bench_stat(cpu_secs),
  m.cfrac = bench_stat(cpu_fracs);
  m.flops = flops;
  m.gflops = flops / (m.sec.median * double(bc.J) / double(o.iterations)) / 1e9;
  m.chunk = pu.chunk;
  return m;
}

// The two lines of one case and, with --json, its JSON line on stdout. torch_s <= 0: no reference (note says why).
void bench_planner_report(const PlanBenchOpts& o, Precision prec, int threads, const PlanCase& bc, const PlanMeasured& m,
                          int64_t tk, double torch_s, const std::string& note,
                          const std::function<void(const std::string&)>& log) {
  const BenchStat &sec = m.sec, &frac = m.frac, &peak = m.peak, &csec = m.csec, &cfrac = m.cfrac;
  const double flops = m.flops, gflops = m.gflops;
  const std::string verdict = bench_verdict(cfrac);
  log(fmt::format("{}: {} | replan {:.3f} s (median of {}; range {:.3f}-{:.3f}{}), {:.1f} GFLOP/replan, {:.1f} GFLOP/s "
                  "= {:.1f}% of the wall-clock peak (range {:.1f}-{:.1f}%; peak {:.1f} GFLOP/s, range {:.1f}-{:.1f}); "
                  "{} candidates per chunk{}{}",
                  bc.name, predictor_config_describe(bc.cfg), sec.median, o.reps, sec.lo, sec.hi,
                  bc.J < o.iterations ? fmt::format("; {} of {} iterations timed", bc.J, o.iterations) : "",
                  flops / 1e9 * double(o.iterations) / double(bc.J), gflops, 100 * frac.median, 100 * frac.lo,
                  100 * frac.hi, peak.median, peak.lo, peak.hi, m.chunk,
                  torch_s > 0 ? fmt::format("; pytorch {}-candidate unroll {:.3f} s", tk, torch_s) : "",
                  verdict.empty() ? "" : " | " + verdict));
  log(fmt::format("{}: by CPU time (robust to other load at 1 thread): replan {:.3f} CPU-s (range {:.3f}-{:.3f}), "
                  "{} of the CPU-time peak (range {:.1f}-{:.1f}%)",
                  bc.name, csec.median, csec.lo, csec.hi,
                  cfrac.median > 1 ? std::string("n/a") : fmt::format("{:.1f}%", 100 * cfrac.median), 100 * cfrac.lo,
                  100 * cfrac.hi));
  if (!o.json) return;
  nlohmann::json j{{"case", bc.name},
                   {"precision", precision_name(prec)},
                   {"threads", threads},
                   {"samples", o.samples},
                   {"iterations", o.iterations},
                   {"iterations_timed", bc.J},
                   {"horizon", o.horizon},
                   {"window", o.window},
                   {"chunk", m.chunk},
                   {"replan_s", sec.median},
                   {"replan_s_range", {sec.lo, sec.hi}},
                   {"gflop_per_replan", flops / 1e9 * double(o.iterations) / double(bc.J)},
                   {"gflops", gflops},
                   {"peak_gflops", peak.median},
                   {"peak_gflops_range", {peak.lo, peak.hi}},
                   {"fraction_of_peak", cfrac.median > 1 ? nlohmann::json(nullptr) : nlohmann::json(cfrac.median)},
                   {"fraction_of_peak_range", {cfrac.lo, cfrac.hi}},
                   {"fraction_of_peak_clock", "cpu"},
                   {"fraction_of_peak_wall", frac.median},
                   {"fraction_of_peak_wall_range", {frac.lo, frac.hi}},
                   {"repetitions", o.reps},
                   {"replan_cpu_s", csec.median},
                   {"replan_cpu_s_range", {csec.lo, csec.hi}},

                   {"noisy", !verdict.empty()},
                   {"pytorch_unroll_s", torch_s > 0 ? nlohmann::json(torch_s) : nlohmann::json(nullptr)},
                   {"pytorch_candidates", tk}};
  if (!verdict.empty()) j["note"] = verdict;
  if (torch_s <= 0 && !o.no_pytorch) j["pytorch_note"] = note;
  std::printf("%s\n", j.dump().c_str());
  std::fflush(stdout);
}

void bench_planner_run(const PlanBenchOpts& o) {
  const int threads = omp_get_max_threads();
  const Precision prec = precision_parse(o.precision);
  const std::vector<PlanCase> cases = bench_planner_cases(o);
  // with --json, stdout carries only the JSON lines: the table goes to stderr
  auto log = [&](const std::string& s) {
    std::fprintf(o.json ? stderr : stdout, "%s\n", s.c_str());
    std::fflush(o.json ? stderr : stdout);
  };
  log(fmt::format("jwm bench planner: {} threads, {}; CEM N={} x J={}, H={}, W^p={}; {} repetitions, each a GEMM "
                  "peak (1024^3 oneDNN, best of 2) then the replan (Note [Interleaved peak])",
                  threads, precision_name(prec), o.samples, o.iterations, o.horizon, o.window, o.reps));
  for (const auto& bc : cases) {
    const PlanMeasured m = bench_planner_measure(o, prec, bc);
    std::string note;
    const int64_t tk = bc.name == "paper" ? o.paper_k : o.cpu_k;  // PyTorch: a K-candidate unroll, as before
    const double torch_s = o.no_pytorch ? -1 : run_pytorch(bc.cfg, tk, o.horizon, o.window, threads, note);
    bench_planner_report(o, prec, threads, bc, m, tk, torch_s, note, log);
  }
}

}  // namespace

void bench_planner_register(CLI::App& bench) {
  auto o = std::make_shared<PlanBenchOpts>();
  CLI::App* s = bench.add_subcommand("planner", "CEM replans as jwm eval runs them (paper, CPU-scale and the cpu configs) vs GEMM peak");
  s->add_option("--case", o->cases, "paper, cpu, all, configs (every configs/train/*_cpu.yaml) or one of them by name "
                 "(wall_cpu, pointmaze_cpu, pusht_cpu, tabletop_cpu, droid_cpu)")->capture_default_str();
  s->add_option("--precision", o->precision, "fp32 or bf16")->capture_default_str();
  s->add_option("--reps", o->reps, "interleaved (peak, replan) repetitions; the median and range are reported")
      ->capture_default_str()->check(cli_int_in(1, 1000));
  s->add_option("--paper-iterations", o->paper_iterations, "CEM iterations timed at the paper shape (each is the same work)")
      ->capture_default_str()->check(cli_int_in(1, 1000000));
  s->add_option("--memory-mb", o->memory_mb, "planning-activation budget (eval.memory_mb): the chunk rule's cap")
      ->capture_default_str()->check(CLI::Range(1e-6, 1e8));
  s->add_option("--paper-candidates", o->paper_k, "candidates of the PyTorch reference unroll at the paper shape")->capture_default_str()->check(cli_int_in(1, 1 << 20));
  s->add_option("--cpu-candidates", o->cpu_k, "candidates of the PyTorch reference unroll at the CPU-scale shape")->capture_default_str()->check(cli_int_in(1, 1 << 20));
  s->add_option("--horizon", o->horizon, "model steps per candidate (H)")->capture_default_str()->check(cli_int_in(1, 4096));
  s->add_option("--window", o->window, "predictor context window W^p")->capture_default_str()->check(cli_int_in(1, 4096));
  s->add_option("--samples", o->samples, "N: CEM candidates per iteration")->capture_default_str()->check(cli_int_in(1, 1 << 20));
  s->add_option("--iterations", o->iterations, "J: CEM iterations per replan")->capture_default_str()->check(cli_int_in(1, 1000000));
  s->add_flag("--json", o->json, "one JSON object per case on stdout");
  s->add_flag("--no-pytorch", o->no_pytorch, "skip the PyTorch reference");
  s->add_option("--config", o->config, "run config whose predictor is the CPU-scale case (default: built-in D=256 shape)");
  s->add_option("--set", o->sets, "override a key of --config: --set predictor.grid_h=4 (repeatable)");
  s->callback([o] { bench_planner_run(*o); });
}

}  // namespace jwm
