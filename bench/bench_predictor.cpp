// bench_predictor.cpp — `jwm bench predictor`: one training step (TrainStep::run with teacher forcing only) and
// one inference forward at the paper's Wall shapes and at the CPU-scale default, against
//   * this machine's GEMM peak, measured in the same run with a large oneDNN matmul per precision, and
//   * the PyTorch reference of the same architecture (tests/reference/bench_predictor_ref.py), same threads.
// FLOPs are counted, not estimated: MatmulCtx sums 2·M·N·K over every matmul the step executes (attention
// blocks above the frame-causal diagonal are never executed, so never counted). Elementwise work (LayerNorm,
// GELU, softmax, AdamW) is not counted as FLOPs but is inside the measured time.
#include <CLI/CLI.hpp>
#include <fmt/format.h>
#include <omp.h>
#include <sys/resource.h>
#include <unistd.h>

#include <algorithm>
#include <cstdio>
#include <cstdlib>
#include <cstring>
#include <fstream>
#include <functional>
#include <nlohmann/json.hpp>
#include <random>
#include <string>
#include <vector>

#include "base/cli_checks.h"
#include "base/check.h"
#include "base/clock.h"
#include "base/subprocess.h"
#include "bench/cli.h"
#include "comm/comm.h"
#include "model/attention_fused.h"
#include "model/layers.h"
#include "model/predictor.h"
#include "model/predictor_plan.h"
#include "trainer/step.h"
#include "bench/bench_util.h"

namespace jwm {

struct BenchCase {
  std::string name;
  PredictorConfig cfg;
  int64_t B, T;
  std::string why;
  std::string shape = "";  // plan cases: which model shape (paper, cpu)
};

PredictorConfig bench_paper_config(const std::string& variant) {
  PredictorConfig c;  // defaults are the paper's Wall JEPA-WM
  c.variant = variant;
  predictor_config_finalize(c, "bench paper config");
  return c;
}

// CPU-scale default: the features of the built-in `pyramid` encoder (8×8 tokens, 4× fewer than 16×16, width 12)
// and a 256-wide predictor, so one training step of batch 8 is a third of a second on 2 cores while keeping
// depth 6, the frame-causal window of 4 frames and the same conditioning.
PredictorConfig bench_cpu_config(const std::string& variant) {
  PredictorConfig c;
  c.variant = variant;
  c.grid_h = c.grid_w = 8;
  c.encoder_dim = 12;
  c.embed_dim = 240;
  c.proprio_embed_dim = 16;
  c.heads = 8;
  predictor_config_finalize(c, "bench cpu config");
  return c;
}

namespace {


int64_t rss_peak_kib() {
  std::ifstream f("/proc/self/status");
  std::string line;
  while (std::getline(f, line))
    if (line.rfind("VmHWM:", 0) == 0) return std::stoll(line.substr(6));
  return 0;
}

std::vector<float> randu(std::size_t n, uint64_t seed, float scale) {
  std::mt19937_64 g(seed);
  std::normal_distribution<float> d(0.0f, scale);
  std::vector<float> v(n);
  for (auto& x : v) x = d(g);
  return v;
}

struct Measured {
  double ms = 0, gflops = 0, flops_per_iter = 0;
  double rss_mib = 0, analytic_mib = 0;
  // the split, as means over every timed call (so the parts add up to mean_ms and none is negative: the matmul and
  // attention clocks run inside the call's clock)
  double mean_ms = 0, matmul_ms = 0, attention_ms = 0;
  // per repetition: this case's GFLOP/s over the peak measured just before it, by CPU time (peak: CPU-time
  // GFLOP/s); and the same by wall time (median call against the peak's wall time)
  BenchStat fraction, peak, wall_fraction;
  int64_t chunk = 0;        // plan cases: candidates per chunk
  std::string arenas;
};

// Fixed random predictor inputs for a case: z (B, T, N, E), a (B, T, A), q (B, T, Q).
struct BenchInputs {
  std::vector<float> z, a, q;
  explicit BenchInputs(const BenchCase& bc)
      : z(randu(std::size_t(bc.B * bc.T * bc.cfg.N * bc.cfg.encoder_dim), 2, 1.0f)),
        a(randu(std::size_t(bc.B * bc.T * bc.cfg.action_dim), 3, 1.0f)),
        q(randu(std::size_t(bc.B * bc.T * bc.cfg.proprio_dim), 4, 1.0f)) {}
};

// One warm-up call (creates every primitive), then `reps` repetitions, each a GEMM peak measurement followed by
// `iters` timed calls (Note [Interleaved peak], bench/bench_util.h): the median time over all calls, the fraction of
// peak per repetition (its calls' CPU time against the CPU time of its own peak), and the split as means over every
// call.
template <class F>
Measured time_median(MatmulCtx& mm, int iters, F&& call, int reps = 5) {
  call();
  const double f0 = mm.stats.flops, s0 = mm.stats.seconds, a0 = mm.stats.attention_seconds;
  std::vector<double> times, fracs, peaks, wall_fracs;
  for (int r = 0; r < reps; ++r) {
    const BenchPeak pk = bench_peak_measure(mm.precision);
    peaks.push_back(pk.cpu_gflops);
    const double fr0 = mm.stats.flops, c0 = bench_cpu_s();
    std::vector<double> rt;
    for (int i = 0; i < iters; ++i) {
      const double t0 = now_s();
      call();
      rt.push_back(now_s() - t0);
    }
    const double cpu = bench_cpu_s() - c0, fl = mm.stats.flops - fr0;
    // by CPU time: a call that fits in one time slice and a peak GEMM that is preempted would give a wall-clock
    // fraction above 1 on a loaded machine (measured: 1.0-1.24 for the 0.5 ms inference case at load 12)
    fracs.push_back(cpu > 0 && pk.cpu_gflops > 0 ? fl / cpu / 1e9 / pk.cpu_gflops : 0.0);
    wall_fracs.push_back(fl / iters / bench_stat(rt).median / 1e9 / pk.wall_gflops);
    times.insert(times.end(), rt.begin(), rt.end());
  }
  const int n = reps * iters;
  Measured m;
  m.ms = bench_stat(times).median * 1e3;
  double total = 0;
  for (double t : times) total += t;
  m.mean_ms = total / n * 1e3;
  m.flops_per_iter = (mm.stats.flops - f0) / n;
  m.gflops = m.flops_per_iter / (m.ms * 1e-3) / 1e9;
  m.matmul_ms = (mm.stats.seconds - s0) / n * 1e3;
  m.attention_ms = (mm.stats.attention_seconds - a0) / n * 1e3;
  m.fraction = bench_stat(fracs), m.peak = bench_stat(peaks), m.wall_fraction = bench_stat(wall_fracs);
  return m;
}

// The training step is trainer/step.h's TrainStep::run — the function `jwm train` runs — with teacher forcing
// only (rollout_steps = 1), as the PyTorch reference step, on one rank: forward + loss + backward + clip + AdamW.
Measured run_train(const BenchCase& bc, Precision prec, int iters) {
  const auto& c = bc.cfg;
  RunConfig rc;
  rc.predictor = c;
  rc.data.train.frames = int(bc.T);
  rc.training.rollout_steps = 1;
  rc.training.precision = prec;
  rc.optim.global_batch = bc.B;
  auto w = predictor_weights_make<float>(c, true, 1);
  const Comm self = Comm::self();
  TrainStep step(self, rc, w, bc.B);
  const BenchInputs in(bc);
  Batch b;
  b.B = bc.B, b.T = int(bc.T), b.N = int(c.N), b.E = int(c.encoder_dim), b.A = int(c.action_dim), b.Q = int(c.proprio_dim);
  b.z = in.z, b.a = in.a, b.q = in.q;
  int64_t k = 0;
  Measured m = time_median(step.matmul(), iters, [&] { step.run(b, k++, 1000); });
  m.analytic_mib = (double(w.table.total) * 4 + double(step.activation_floats())) * 4.0 / (1024.0 * 1024.0);
  m.arenas = predictor_arena_summary(c, w.table.total, true, true, step.activation_floats(), "training");
  return m;
}

Measured run_infer(const BenchCase& bc, Precision prec, int iters) {
  const auto& c = bc.cfg;
  const int64_t B = bc.B, T = bc.T;
  MatmulCtx mm(prec);
  auto w = predictor_weights_make<float>(c, false, 1);
  auto acts = predictor_acts_make<float>(c, B, T, false);
  const BenchInputs in(bc);
  Measured m = time_median(mm, iters, [&] { predictor_forward(mm, acts, w, in.z.data(), in.a.data(), in.q.data(), B, T); });
  m.analytic_mib = (double(w.table.total) + double(acts.arena.size())) * 4.0 / (1024.0 * 1024.0);
  m.arenas = predictor_arena_summary(c, w.table.total, false, false, int64_t(acts.arena.size()),
                                     fmt::format("inference (B={})", B).c_str());
  return m;
}

// Planning shape: K = bc.B candidates of bc.T frames through plan_forward_run (Note [Planning chunks]).
Measured run_plan(const BenchCase& bc, Precision prec, int iters, int64_t chunk) {
  const auto& c = bc.cfg;
  const int64_t K = bc.B, T = bc.T;
  MatmulCtx mm(prec);
  auto w = predictor_weights_make<float>(c, false, 1);
  auto pf = plan_forward_make<float>(c, K, T, chunk);
  const BenchInputs in(bc);
  std::vector<float> vis(std::size_t(K * T * c.N * c.encoder_dim));
  std::vector<float> prop(std::size_t(K * T * std::max<int64_t>(c.N * c.proprio_embed_dim, c.D)));
  Measured m = time_median(mm, iters, [&] {
    plan_forward_run(mm, pf, w, in.z.data(), in.a.data(), in.q.data(), K, vis.data(), prop.data());
  });
  m.chunk = pf.chunk;
  m.analytic_mib = (double(w.table.total) + double(pf.acts.arena.size())) * 4.0 / (1024.0 * 1024.0);
  m.arenas = predictor_arena_summary(c, w.table.total, false, false, int64_t(pf.acts.arena.size()),
                                     fmt::format("planning chunk (B={})", pf.chunk).c_str());
  return m;
}

// Runs the PyTorch reference in a child process; returns its median ms or a negative value with a reason.
double run_pytorch(const BenchCase& bc, const std::string& mode, int iters, int threads, std::string& note) {
  const auto j = bench_pytorch_run(bench_source_dir() + "/tests/reference/bench_predictor_ref.py",
                                   fmt::format("{} --B {} --T {} --mode {} --iters {} --warmup {} --threads {}",
                                               bench_pytorch_predictor_args(bc.cfg), bc.B, bc.T, mode, iters,
                                               iters > 1 ? 1 : 0, threads),
                                   threads, note);
  if (!j || !j->contains("ms")) return -1;
  note = j->value("blas", std::string(""));
  return j->at("ms").get<double>();
}

// `--case attn`: the attention alone at the paper's and the CPU-scale per-rank shapes, fused kernel against the
// reference (oneDNN head-group products + softmax, probabilities stored), forward (training: lse / probabilities
// kept) and backward, best of `iters` (the minimum: on a shared machine the best run is the least disturbed).
void bench_attention(int iters, const std::vector<Precision>& precs, double* peak, bool json,
                     const std::function<void(const std::string&)>& log) {
  struct Shape {
    const char* name;
    int64_t B, H, T, S, Dh;
  };
  for (const Shape& sh : {Shape{"paper", 8, 16, 4, 256, 25}, Shape{"cpu", 8, 8, 4, 64, 32}}) {
    const int64_t L = sh.T * sh.S, n = sh.B * sh.H * L * sh.Dh;
    const auto q = randu(std::size_t(n), 5, 1.0f), k = randu(std::size_t(n), 6, 1.0f), v = randu(std::size_t(n), 7, 1.0f),
               dout = randu(std::size_t(n), 8, 1.0f);
    std::vector<float> o(static_cast<std::size_t>(n)), lse(std::size_t(sh.B * sh.H * L)), g(std::size_t(3 * n), 0.0f),
        prob(std::size_t(attention_prob_size(sh.B, sh.H, sh.T, sh.S, true))),
        scratch(std::size_t(attention_scratch_size(sh.H, sh.T, sh.S)));
    for (Precision p : precs) {
      for (const char* impl : {"fused", "reference"}) {
        const bool fused = std::string(impl) == "fused";
        MatmulCtx mm(p);
        auto fwd = [&] {
          if (fused)
            attention_fused_forward(mm, o.data(), lse.data(), q.data(), k.data(), v.data(), sh.B, sh.H, sh.T, sh.S, sh.Dh, true);
          else
            attention_forward(mm, o.data(), prob.data(), q.data(), k.data(), v.data(), sh.B, sh.H, sh.T, sh.S, sh.Dh, true, true);
        };
        auto bwd = [&] {
          if (fused)
            attention_fused_backward(mm, g.data(), g.data() + n, g.data() + 2 * n, dout.data(), o.data(), lse.data(),
                                     q.data(), k.data(), v.data(), sh.B, sh.H, sh.T, sh.S, sh.Dh, true);
          else
            attention_backward(mm, g.data(), g.data() + n, g.data() + 2 * n, scratch.data(), dout.data(), prob.data(),
                               q.data(), k.data(), v.data(), sh.B, sh.H, sh.T, sh.S, sh.Dh, true);
        };
        for (int pass = 0; pass < 2; ++pass) {
          const std::function<void()> call = pass == 0 ? std::function<void()>(fwd) : std::function<void()>(bwd);
          fwd();
          call();  // warm-up (primitives, scratch)
          double best = 1e30, fl = 0;
          for (int i = 0; i < iters; ++i) {
            if (pass == 1) fwd();
            const double f0 = mm.stats.flops, t0 = now_s();
            call();
            best = std::min(best, now_s() - t0);
            fl = mm.stats.flops - f0;
          }
          const double gf = fl / best / 1e9;
          const char* what = pass == 0 ? "forward" : "backward";
          log(fmt::format("attn/{:<5} {:<8} {:<5} {:<9} {:>9.1f} ms {:>8.1f} GFLOP/s {:>6.1f}% of peak", sh.name, what,
                          precision_name(p), impl, best * 1e3, gf, 100 * gf / peak[int(p)]));
          if (json) {
            nlohmann::json j{{"case", "attn"}, {"shape", sh.name}, {"pass", what}, {"precision", precision_name(p)},
                             {"impl", impl}, {"threads", omp_get_max_threads()}, {"ms", best * 1e3}, {"gflops", gf},
                             {"gflop_per_iter", fl / 1e9}, {"peak_gflops", peak[int(p)]}, {"bf16_native", matmul_bf16_native()},
                             {"fraction_of_peak", gf / peak[int(p)]}};
            std::printf("%s\n", j.dump().c_str());
            std::fflush(stdout);
          }
        }
      }
    }
  }
}

struct Opts {
  std::string cases = "all", precisions = "fp32,bf16", variant = "adaln", config;
  int64_t batch = 8;
  int64_t plan_candidates = 300, plan_window = 2, plan_chunk = 0;
  int iters = 3, torch_iters = 1;
  bool json = false, no_pytorch = false;
  bool mem_probe = false;  // internal: one training step in this fresh process, print peak RSS (KiB)
};

// Peak RSS of one training step, measured in a fresh child process so earlier cases cannot inflate it.
double probe_train_rss_mib(const std::string& case_name, const std::string& variant, Precision p, const std::string& config,
                           int64_t batch) {
  std::string cmd = fmt::format("/proc/{}/exe bench predictor --mem-probe --case {} --variant {} --precision {} --batch {}{}",
                                getpid(), case_name == "config" ? "all" : case_name, variant, precision_name(p), batch,
                                config.empty() ? "" : " --config " + config);
  std::string out;
  if (subprocess_capture(cmd, out) != 0) return -1;
  try {
    return std::stod(out) / 1024.0;
  } catch (...) {
    return -1;
  }
}

using BenchLog = std::function<void(const std::string&)>;

// The cases `--case` (or `--config`) names, in the order they are run and printed.
std::vector<BenchCase> bench_predictor_cases(const Opts& o) {
  std::vector<BenchCase> cases;
  if (o.cases == "all" || o.cases == "paper")
    cases.push_back({"paper", bench_paper_config(o.variant), 8, 4, "Wall JEPA-WM per-rank shapes"});
  if (o.cases == "all" || o.cases == "cpu") cases.push_back({"cpu", bench_cpu_config(o.variant), 8, 4, "CPU-scale default"});
  if (o.cases == "all" || o.cases.rfind("plan", 0) == 0) {
    JWM_CHECK(o.plan_candidates >= 1, "--plan-candidates {}: expected >= 1", o.plan_candidates);
    JWM_CHECK(o.plan_window >= 1 && o.plan_window <= 4, "--plan-window {}: expected 1..4", o.plan_window);
    JWM_CHECK(o.plan_chunk >= 0, "--plan-chunk {}: expected >= 0 (0: default)", o.plan_chunk);
    for (const char* shape : {"paper", "cpu"})
      if (o.cases == "all" || o.cases == "plan" || o.cases == std::string("plan-") + shape)
        cases.push_back({"plan", std::string(shape) == "paper" ? bench_paper_config(o.variant) : bench_cpu_config(o.variant),
                       o.plan_candidates, o.plan_window, "CEM candidates through a planning window, inference only",
                       shape});
  }
  if (!o.config.empty()) {
    PredictorConfig c = predictor_config_load(o.config);
    cases.assign(1, {"config", c, o.batch, c.frames, o.config});
  }
  // the CPU-scale configs users train, by name (--case wall_cpu), or all of them (--case configs); batch --batch
  for (const std::string& name : bench_cpu_config_names())
    if (o.cases == name || o.cases == "configs") {
      const std::string path = bench_cpu_config_path(name);
      const PredictorConfig c = predictor_config_load(path);
      cases.push_back({name, c, o.batch, c.frames, path});
    }
  JWM_CHECK(!cases.empty() || o.cases == "attn", "--case '{}': expected paper, cpu, plan, attn, all, configs or one of {}", o.cases,
            fmt::join(bench_cpu_config_names(), ", "));
  return cases;
}

std::vector<Precision> bench_predictor_precisions(const Opts& o) {
  std::vector<Precision> precs;
  for (const char* p : {"fp32", "bf16"})
    if (o.precisions.find(p) != std::string::npos) precs.push_back(precision_parse(p));
  JWM_CHECK(!precs.empty(), "--precision '{}': expected fp32, bf16 or fp32,bf16", o.precisions);
  return precs;
}

// The GEMM peak per precision, measured once at start-up (the header of the table; the fractions use the peak
// re-measured next to each case). peak[int(p)] is written for every p in precs.
void bench_predictor_log_peaks(const Opts& o, const std::vector<Precision>& precs, double* peak, const BenchLog& log) {
  for (Precision p : precs) {
    peak[int(p)] = matmul_measure_peak_gflops(p, 2048, 5);
    log(fmt::format("GEMM peak ({}): {:.1f} GFLOP/s  [2048^3 oneDNN matmul, best of 5]{}", precision_name(p), peak[int(p)],
                    p == Precision::bf16 && !matmul_bf16_native() ? "  (no bf16 kernels on this CPU: bf16 is emulated in fp32)" : ""));
  }
  log(fmt::format("(fraction of peak: per repetition of {} calls against a 1024^3 peak measured just before it, by "
                  "CPU time; median and range over 5 repetitions, Note [Interleaved peak])", o.iters));
}

// One case, mode and precision timed; a training step's peak RSS comes from a fresh child process.
Measured bench_predictor_measure(const Opts& o, const BenchCase& bc, const std::string& mode, Precision p) {
  const bool plan = bc.name == "plan";
  // the peak is re-measured next to every case and the best seen is used: a transient load on a
  // shared machine must not make a case look closer to the peak than it is
  Measured m = plan ? run_plan(bc, p, o.iters, o.plan_chunk)
               : mode == "train" ? run_train(bc, p, o.iters)
                                 : run_infer(bc, p, o.iters);
  if (mode == "train") m.rss_mib = probe_train_rss_mib(bc.name, o.variant, p, o.config, o.batch);
  return m;
}

// The table rows of one measurement and, with --json, its JSON line on stdout. torch_ms <= 0: no reference
// (note says why).
void bench_predictor_report(const Opts& o, const BenchCase& bc, const std::string& mode, Precision p, const Measured& m,
                            double torch_ms, const std::string& note, int threads, const BenchLog& log) {
  const bool plan = bc.name == "plan";
  const std::string label = plan ? "plan/" + bc.shape : bc.name;
  const std::string verdict = bench_verdict(m.fraction);
  const bool impossible = m.fraction.median > 1.0;  // printed as n/a: never an impossible figure
  const double frac = m.fraction.median;
  const double speedup = torch_ms > 0 ? torch_ms / m.ms : -1;
  log(fmt::format("{:<6} {:<6} {:<5} {:>10.2f} {:>10.1f} {:>8} {:>12} {:>9} {:>10.3f}", label, mode,
                  precision_name(p), m.ms, m.gflops,
                  impossible ? std::string("n/a") : fmt::format("{:.1f}%", 100 * frac),
                  torch_ms > 0 ? fmt::format("{:.0f}", torch_ms) : std::string("n/a"),
                  speedup > 0 ? fmt::format("{:.1f}x", speedup) : std::string("n/a"), m.flops_per_iter / 1e9));
  const double elem_ms = m.mean_ms - m.matmul_ms - m.attention_ms;
  JWM_CHECK(elem_ms >= -1e-9 * m.mean_ms, "bench: a negative split ({} ms) is a bug of the bench", elem_ms);
  log(fmt::format("       fraction of peak by CPU time {} (range {:.1f}-{:.1f}% over {} repetitions; CPU-time peak "
                  "{:.1f} GFLOP/s, range {:.1f}-{:.1f}); by wall time {:.1f}% (range {:.1f}-{:.1f}%){}",
                  impossible ? std::string("n/a") : fmt::format("{:.1f}%", 100 * m.fraction.median),
                  100 * m.fraction.lo, 100 * m.fraction.hi, m.fraction.n, m.peak.median, m.peak.lo, m.peak.hi,
                  100 * m.wall_fraction.median, 100 * m.wall_fraction.lo, 100 * m.wall_fraction.hi,
                  verdict.empty() ? "" : "  " + verdict));
  log(fmt::format("       split (means over every call, {:.2f} ms): oneDNN matmuls {:.2f} ms ({:.0f}%), fused "
                  "attention {:.2f} ms ({:.0f}%), elementwise and copies {:.2f} ms ({:.0f}%){}",
                  m.mean_ms, m.matmul_ms, 100 * m.matmul_ms / m.mean_ms, m.attention_ms,
                  100 * m.attention_ms / m.mean_ms, elem_ms, 100 * elem_ms / m.mean_ms,
                  plan ? fmt::format("; {} candidates per chunk", m.chunk) : ""));
  log("       arenas: " + m.arenas);
  if (mode == "train")
    log(fmt::format("       memory: peak RSS of a training step (fresh process) {:.0f} MiB; analytic arenas (params+grads+AdamW m,v + "
                    "training activations) {:.0f} MiB; ratio {:.2f}",
                    m.rss_mib, m.analytic_mib, m.rss_mib / m.analytic_mib));
  if (!o.json) return;
  nlohmann::json j{{"case", bc.name},
                   {"mode", mode},
                   {"precision", precision_name(p)},
                   {"variant", o.variant},
                   {"threads", threads},
                   {"ms", m.ms},
                   {"gflops", m.gflops},
                   {"gflop_per_iter", m.flops_per_iter / 1e9},
                   {"peak_gflops", m.peak.median}, {"bf16_native", matmul_bf16_native()},
                   {"peak_gflops_range", {m.peak.lo, m.peak.hi}},
                   {"fraction_of_peak", impossible ? nlohmann::json(nullptr) : nlohmann::json(frac)},
                   {"fraction_of_peak_wall", m.wall_fraction.median},
                   {"fraction_of_peak_wall_range", {m.wall_fraction.lo, m.wall_fraction.hi}},
                   {"fraction_of_peak_clock", "cpu"},
                   {"fraction_of_peak_range", {m.fraction.lo, m.fraction.hi}},
                   {"noisy", !verdict.empty()},
                   {"mean_ms", m.mean_ms},
                   {"pytorch_ms", torch_ms > 0 ? nlohmann::json(torch_ms) : nlohmann::json(nullptr)},
                   {"speedup_vs_pytorch", speedup > 0 ? nlohmann::json(speedup) : nlohmann::json(nullptr)},
                   {"analytic_mib", m.analytic_mib},
                   {"matmul_ms", m.matmul_ms},
                   {"attention_ms", m.attention_ms},
                   {"elementwise_ms", elem_ms},
                   {"elementwise_share", elem_ms / m.mean_ms},
                   {"batch", bc.B},
                   {"frames", bc.T}};
  if (plan) j["shape"] = bc.shape, j["chunk"] = m.chunk;
  if (mode == "train") j["peak_rss_mib"] = m.rss_mib;
  if (torch_ms <= 0 && !o.no_pytorch) j["pytorch_note"] = plan ? "not run at planning shapes" : note;
  std::printf("%s\n", j.dump().c_str());
  std::fflush(stdout);
}

void bench_predictor_run(const Opts& o) {
  MpiSession session(nullptr, nullptr);  // TrainStep reduces over a Comm (here MPI_COMM_SELF)
  const int threads = omp_get_max_threads();
  const std::vector<BenchCase> cases = bench_predictor_cases(o);
  const std::vector<Precision> precs = bench_predictor_precisions(o);
  if (o.mem_probe) {
    JWM_CHECK(cases.size() >= 1, "--mem-probe needs one case");
    run_train(cases[0], precs.at(0), 1);
    std::printf("%lld\n", (long long)rss_peak_kib());
    return;
  }
  // with --json, stdout carries only the JSON lines: the table goes to stderr
  const BenchLog log = [&](const std::string& s) {
    if (!o.json) std::fprintf(stdout, "%s\n", s.c_str());
    else std::fprintf(stderr, "%s\n", s.c_str());
    std::fflush(o.json ? stderr : stdout);
  };
  log(fmt::format("jwm bench predictor: variant {}, {} threads, median of {} iterations", o.variant, threads, o.iters));
  double peak[2];
  bench_predictor_log_peaks(o, precs, peak, log);
  if (o.cases == "attn") {
    bench_attention(o.iters, precs, peak, o.json, log);
    return;
  }
  log(fmt::format("{:<6} {:<6} {:<5} {:>10} {:>10} {:>8} {:>12} {:>9} {:>10}", "case", "mode", "prec", "ms", "GFLOP/s",
                  "of peak", "pytorch ms", "speedup", "GFLOP/iter"));
  for (const auto& bc : cases) {
    log(fmt::format("# {}: {} (B={}, T={}; {})", bc.name, predictor_config_describe(bc.cfg), bc.B, bc.T, bc.why));
    const bool plan = bc.name == "plan";
    for (const std::string mode : {"train", "infer"}) {
      if (plan && mode == "train") continue;
      std::string note;
      double torch_ms = -1;
      // the reference takes minutes at planning shapes: it is compared on the paper and cpu cases only
      if (!o.no_pytorch && !plan) torch_ms = run_pytorch(bc, mode, o.torch_iters, threads, note);
      for (Precision p : precs)
        bench_predictor_report(o, bc, mode, p, bench_predictor_measure(o, bc, mode, p), torch_ms, note, threads, log);
      if (torch_ms <= 0 && !o.no_pytorch && !plan) log("       pytorch reference unavailable: " + note);
    }
  }
}

}  // namespace

void bench_predictor_register(CLI::App& bench) {
  auto o = std::make_shared<Opts>();
  CLI::App* s = bench.add_subcommand("predictor", "Predictor training step and inference forward vs GEMM peak and PyTorch");
  s->add_option("--case", o->cases, "paper, cpu, plan (plan-paper, plan-cpu), all, attn (the attention alone), configs (every configs/train/*_cpu.yaml) or one of them by name: wall_cpu, pointmaze_cpu, pusht_cpu, tabletop_cpu, droid_cpu")->capture_default_str();
  s->add_option("--plan-candidates", o->plan_candidates, "plan case: candidates")->capture_default_str()->check(cli_int_in(1, 1 << 20));
  s->add_option("--plan-window", o->plan_window, "plan case: frames")->capture_default_str()->check(cli_int_in(1, 4096));
  s->add_option("--plan-chunk", o->plan_chunk, "plan case: candidates per chunk (0: plan_chunk_default)")
      ->capture_default_str()
      ->check(cli_int_in(0, 1 << 20));
  s->add_option("--precision", o->precisions, "fp32, bf16 or fp32,bf16")->capture_default_str();
  s->add_option("--variant", o->variant, "predictor variant")->capture_default_str();
  s->add_option("--config", o->config, "benchmark the 'predictor' section of this YAML config instead (case 'config')");
  s->add_option("--batch", o->batch, "batch for --config")->capture_default_str()->check(cli_int_in(1, 1 << 16));
  s->add_option("--iters", o->iters, "timed iterations per case (median reported)")->capture_default_str()->check(cli_int_in(1, 1000000));
  s->add_option("--torch-iters", o->torch_iters, "timed iterations of the PyTorch reference")->capture_default_str()->check(cli_int_in(1, 1000000));
  s->add_flag("--no-pytorch", o->no_pytorch, "skip the PyTorch reference");
  s->add_flag("--json", o->json, "one JSON object per measured case on stdout (table goes to stderr)");
  s->add_flag("--mem-probe", o->mem_probe, "internal: run one training step of the first case and print peak RSS")
      ->group("");
  s->callback([o] { bench_predictor_run(*o); });
}

}  // namespace jwm
