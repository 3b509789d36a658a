// bench_util.h — pieces shared by the bench cases (defined in bench_predictor.cpp).
// defines: bench_paper_config, bench_cpu_config, bench_cpu_config_names, bench_cpu_config_path, BenchStat,
//          bench_stat, bench_verdict, bench_source_dir, bench_pytorch_run, bench_pytorch_predictor_args
#pragma once
#include <nlohmann/json.hpp>
#include <optional>
#include <string>
#include <vector>

#include "model/config.h"
#include "model/matmul.h"

namespace jwm {

// The paper's Wall JEPA-WM predictor (16×16 tokens, D = 400, depth 6) with the given variant.
PredictorConfig bench_paper_config(const std::string& variant);
// CPU-scale default: the built-in pyramid encoder's features (8×8 tokens, width 12) and a 256-wide predictor.
PredictorConfig bench_cpu_config(const std::string& variant);

// The CPU-scale run configs users train (configs/train/<name>.yaml), as bench cases by name.
std::vector<std::string> bench_cpu_config_names();
std::string bench_cpu_config_path(const std::string& name);
// The repository root: $JWM_SOURCE_DIR, else the source tree jwm was built from.
std::string bench_source_dir();
// Runs the PyTorch reference `script` (a path) with `args` in a child process on `threads` threads and returns
// the last JSON object it prints on stdout; nullopt, with `note` saying why, when the script is missing, exits
// non-zero or prints no JSON. OpenBLAS keeps its own kernel choice (Debian's torch uses the system BLAS: an
// honest baseline is not run with a tuning forced on it by the environment). The one runner of the benches.
std::optional<nlohmann::json> bench_pytorch_run(const std::string& script, const std::string& args, int threads,
                                                std::string& note);
// The predictor options of bench_predictor_ref.py and bench_planner_ref.py for c: "--variant … --proprio …".
std::string bench_pytorch_predictor_args(const PredictorConfig& c);

// Note [Interleaved peak]: at small shapes one case takes milliseconds and the machine's speed drifts between a peak
// measured once and the case measured later (another process, a frequency step), which printed fractions of peak
// above 1. Every bench that reports a fraction measures the peak and the case alternately, repetition by
// repetition, forms the fraction per repetition, and reports the median with the range. The fraction is formed by
// CPU time (bench_cpu_s): on a loaded machine a 0.5 ms call fits in one time slice while the ~10 ms peak GEMM is
// preempted, so wall-clock fractions came out at 1.0-1.24 in 10 of 10 runs at load 12; by CPU time the same runs
// are consistent. A fraction still above 1 is printed as n/a with the NOISY verdict, never as a number.
struct BenchStat {
  double median = 0, lo = 0, hi = 0;
  int n = 0;
};
BenchStat bench_stat(std::vector<double> v);
// "" when the repetitions are consistent; else the reason the figure is not to be trusted (a fraction above 1 in
// some repetition, or a range wider than half the median), to print beside it instead of a bare number.
std::string bench_verdict(const BenchStat& fraction);

// This process's CPU time (all threads), seconds. On a loaded machine a single-threaded case's CPU time is what it
// would take alone; wall time is what it took among the others. With T threads, CPU time includes OpenMP's waits,
// so a CPU-time fraction of peak errs low, never high.
double bench_cpu_s();
// The GEMM peak through the matmul path every case uses (a 1024^3 fp32/bf16 matmul_strided, best of `reps`), by
// wall time and by CPU time: GFLOP/s for each.
struct BenchPeak {
  double wall_gflops = 0, cpu_gflops = 0;
};
BenchPeak bench_peak_measure(Precision p, int reps = 2);

}  // namespace jwm
