// bench_util.h — pieces shared by the bench cases (defined in bench_predictor.cpp).
// defines: bench_paper_config, bench_cpu_config, bench_cpu_config_names, bench_cpu_config_path, BenchStat,
//          bench_stat, bench_verdict, bench_source_dir
#pragma once
#include <string>
#include <vector>

#include "model/config.h"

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

// Note [Interleaved peak]: at small shapes one case takes milliseconds and the machine's speed drifts between a peak
// measured once and the case measured later (another process, a frequency step), which printed fractions of peak
// above 1. Every bench that reports a fraction measures the peak and the case alternately, repetition by
// repetition, forms the fraction per repetition, and reports the median with the range.
struct BenchStat {
  double median = 0, lo = 0, hi = 0;
  int n = 0;
};
BenchStat bench_stat(std::vector<double> v);
// "" when the repetitions are consistent; else the reason the figure is not to be trusted (a fraction above 1 in
// some repetition, or a range wider than half the median), to print beside it instead of a bare number.
std::string bench_verdict(const BenchStat& fraction);

}  // namespace jwm
