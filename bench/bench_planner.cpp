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

#include <chrono>
#include <cstdio>
#include <cstdlib>
#include <fstream>
#include <nlohmann/json.hpp>

#include "base/check.h"
#include "base/subprocess.h"
#include "base/cli_checks.h"
#include "base/rng.h"
#include "bench/bench_util.h"
#include "eval/plan/unroll.h"
#include "trainer/run_config.h"
#include "bench/cli.h"

#include <CLI/CLI.hpp>

namespace jwm {
namespace {

struct PlanBenchOpts {
  std::string cases = "all", precision = "fp32";
  int64_t paper_k = 4, cpu_k = 32, horizon = 6, window = 2, samples = 300, iterations = 30;
  bool json = false, no_pytorch = false;
  std::string config;             // a run config: its predictor replaces the built-in CPU-scale shape
  std::vector<std::string> sets;  // section.key=value overrides of config
};

double now_s() { return std::chrono::duration<double>(std::chrono::steady_clock::now().time_since_epoch()).count(); }

struct UnrollRun {
  double s = 0, flops = 0;
};

UnrollRun time_unroll(const PredictorConfig& c, Precision prec, int64_t K, int64_t H, int64_t W) {
  MatmulCtx mm(prec);
  auto w = predictor_weights_make<float>(c, false, 1);
  auto acts = predictor_acts_make<float>(c, K, W, false);
  const int64_t V = c.N * c.encoder_dim, Pq = unroll_proprio_floats(c), F = H + 1;
  std::vector<float> sv(static_cast<std::size_t>(K * F * V)), sp(static_cast<std::size_t>(K * F * std::max<int64_t>(Pq, 1)));
  std::vector<float> act(static_cast<std::size_t>(K * H * c.action_dim));
  uint64_t st = rng_key(7, 1);
  for (auto& x : sv) x = float(rng_normal(st));
  for (auto& x : sp) x = float(rng_normal(st));
  for (auto& x : act) x = float(rng_normal(st));
  UnrollScratch<float> scr;
  // warm-up: both window shapes (T = 1, 2) create their primitives
  predictor_unroll_forward(mm, acts, w, sv.data(), sp.data(), act.data(), K, std::min<int64_t>(H, W), W, scr);
  const double f0 = mm.stats.flops, t0 = now_s();
  predictor_unroll_forward(mm, acts, w, sv.data(), sp.data(), act.data(), K, H, W, scr);
  return {now_s() - t0, mm.stats.flops - f0};
}

double run_pytorch(const PredictorConfig& c, int64_t K, int64_t H, int64_t W, int threads, std::string& note) {
  const char* src = std::getenv("JWM_SOURCE_DIR");
  const std::string script = std::string(src ? src : JWM_SOURCE_DIR_DEFAULT) + "/tests/reference/bench_planner_ref.py";
  if (!std::ifstream(script)) {
    note = "no " + script;
    return -1;
  }
  const char* proprio = c.proprio == ProprioMode::none ? "none" : c.proprio == ProprioMode::feature ? "feature" : "token";
  const std::string cmd = fmt::format(
      "env -u OPENBLAS_CORETYPE -u OPENBLAS_L2_SIZE OMP_NUM_THREADS={} /usr/bin/python3 {} --variant {} --K {} --H {} "
      "--W {} --grid {} {} --E {} --P {} --depth {} --heads {} --mlp-hidden {} --A {} --Q {} --Qe {} --proprio {} "
      "--threads {} 2>/dev/null",
      threads, script, c.variant, K, H, W, c.grid_h, c.grid_w, c.encoder_dim, c.embed_dim, c.depth, c.heads, c.F,
      c.action_dim, c.proprio_dim, c.proprio_embed_dim, proprio, threads);
  std::string out;
  const int rc = subprocess_capture(cmd, out);
  if (rc != 0) {
    note = fmt::format("reference exited with status {}", rc);
    return -1;
  }
  try {
    const auto j = nlohmann::json::parse(out.substr(out.rfind('{')));
    note = j.value("blas", std::string(""));
    return j.at("s").get<double>();
  } catch (const std::exception& e) {
    note = std::string("unparsable reference output: ") + e.what();
    return -1;
  }
}

void bench_planner_run(const PlanBenchOpts& o) {
  const int threads = omp_get_max_threads();
  const Precision prec = precision_parse(o.precision);
  struct Case {
    std::string name;
    PredictorConfig cfg;
    int64_t K;
  };
  std::vector<Case> cases;
  if (o.cases == "all" || o.cases == "paper") cases.push_back({"paper", bench_paper_config("adaln"), o.paper_k});
  if (o.cases == "all" || o.cases == "cpu") {
    // the CPU-scale shape is the run config's predictor when one is given (what `jwm train` would train)
    const PredictorConfig cpu = o.config.empty() ? bench_cpu_config("adaln") : run_config_load(o.config, o.sets).predictor;
    cases.push_back({"cpu", cpu, o.cpu_k});
  }
  JWM_CHECK(o.sets.empty() || !o.config.empty(), "bench planner: --set needs --config");
  JWM_CHECK(!cases.empty(), "--case '{}': expected paper, cpu or all", o.cases);
  JWM_CHECK(o.horizon >= 1 && o.window >= 1 && o.paper_k >= 1 && o.cpu_k >= 1 && o.samples >= 1 && o.iterations >= 1,
            "bench planner: horizon, window, candidates, samples, iterations must be >= 1");
  auto log = [&](const std::string& s) {
    std::fprintf(o.json ? stderr : stdout, "%s\n", s.c_str());
    std::fflush(o.json ? stderr : stdout);
  };
  double peak = matmul_measure_peak_gflops(prec, 2048, 5);
  log(fmt::format("jwm bench planner: {} threads, {}; GEMM peak {:.1f} GFLOP/s (2048^3 oneDNN, best of 5)", threads,
                  precision_name(prec), peak));
  for (const auto& bc : cases) {
    const PredictorConfig& c = bc.cfg;
    JWM_CHECK(o.window <= c.frames - 1, "--window {}: expected <= {} for case {}", o.window, c.frames - 1, bc.name);
    peak = std::max(peak, matmul_measure_peak_gflops(prec, 2048, 3));
    const UnrollRun r = time_unroll(c, prec, bc.K, o.horizon, o.window);
    std::string note;
    const double torch_s = o.no_pytorch ? -1 : run_pytorch(c, bc.K, o.horizon, o.window, threads, note);
    const double gflops = r.flops / r.s / 1e9, frac = gflops / peak;
    const double plan_s = r.s * double(o.samples) / double(bc.K) * double(o.iterations);
    const double speedup = torch_s > 0 ? torch_s / r.s : -1;
    log(fmt::format("{}: {} | K={} H={} W^p={}: unroll {:.3f} s, {:.1f} GFLOP ({:.1f} GFLOP/s, {:.1f}% of peak), "
                    "{:.1f} candidate-steps/s; pytorch {}; replan (N={}, J={}) ≈ {:.1f} s",
                    bc.name, predictor_config_describe(c), bc.K, o.horizon, o.window, r.s, r.flops / 1e9, gflops,
                    100 * frac, double(bc.K * o.horizon) / r.s,
                    torch_s > 0 ? fmt::format("{:.3f} s ({:.1f}x)", torch_s, speedup) : "n/a (" + note + ")", o.samples,
                    o.iterations, plan_s));
    if (o.json) {
      nlohmann::json j{{"case", bc.name},
                       {"precision", precision_name(prec)},
                       {"threads", threads},
                       {"candidates", bc.K},
                       {"horizon", o.horizon},
                       {"window", o.window},
                       {"unroll_s", r.s},
                       {"gflop_per_unroll", r.flops / 1e9},
                       {"candidate_steps_per_s", double(bc.K * o.horizon) / r.s},
                       {"gflops", gflops},
                       {"peak_gflops", peak},
                       {"fraction_of_peak", frac},
                       {"pytorch_unroll_s", torch_s > 0 ? nlohmann::json(torch_s) : nlohmann::json(nullptr)},
                       {"speedup_vs_pytorch", speedup > 0 ? nlohmann::json(speedup) : nlohmann::json(nullptr)},
                       {"plan_s", plan_s},
                       {"plan_s_extrapolated_from", fmt::format("{} candidates x 1 iteration", bc.K)},
                       {"plan_tflop", r.flops / double(bc.K) * double(o.samples) * double(o.iterations) / 1e12}};
      if (torch_s <= 0 && !o.no_pytorch) j["pytorch_note"] = note;
      std::printf("%s\n", j.dump().c_str());
      std::fflush(stdout);
    }
  }
}

}  // namespace

void bench_planner_register(CLI::App& bench) {
  auto o = std::make_shared<PlanBenchOpts>();
  CLI::App* s = bench.add_subcommand("planner", "CEM unroll (paper and CPU-scale shapes) vs GEMM peak and a PyTorch CEM");
  s->add_option("--case", o->cases, "paper, cpu or all")->capture_default_str();
  s->add_option("--precision", o->precision, "fp32 or bf16")->capture_default_str();
  s->add_option("--paper-candidates", o->paper_k, "candidates measured at the paper shape")->capture_default_str()->check(cli_int_in(1, 1 << 20));
  s->add_option("--cpu-candidates", o->cpu_k, "candidates measured at the CPU-scale shape")->capture_default_str()->check(cli_int_in(1, 1 << 20));
  s->add_option("--horizon", o->horizon, "model steps per candidate (H)")->capture_default_str()->check(cli_int_in(1, 4096));
  s->add_option("--window", o->window, "predictor context window W^p")->capture_default_str()->check(cli_int_in(1, 4096));
  s->add_option("--samples", o->samples, "N for the plan_s extrapolation")->capture_default_str()->check(cli_int_in(1, 1 << 20));
  s->add_option("--iterations", o->iterations, "J for the plan_s extrapolation")->capture_default_str()->check(cli_int_in(1, 1000000));
  s->add_flag("--json", o->json, "one JSON object per case on stdout");
  s->add_flag("--no-pytorch", o->no_pytorch, "skip the PyTorch reference");
  s->add_option("--config", o->config, "run config whose predictor is the CPU-scale case (default: built-in D=256 shape)");
  s->add_option("--set", o->sets, "override a key of --config: --set predictor.grid_h=4 (repeatable)");
  s->callback([o] { bench_planner_run(*o); });
}

}  // namespace jwm
