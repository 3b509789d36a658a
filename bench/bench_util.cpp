// bench_util.cpp — the statistics of interleaved repetitions (Note [Interleaved peak]) and the named cpu configs.
#include "bench/bench_util.h"

#include <fmt/format.h>

#include <algorithm>
#include <cstdlib>

#include "base/check.h"

namespace jwm {

std::vector<std::string> bench_cpu_config_names() {
  return {"wall_cpu", "pointmaze_cpu", "pusht_cpu", "tabletop_cpu", "droid_cpu"};
}

std::string bench_source_dir() {
  if (const char* e = std::getenv("JWM_SOURCE_DIR")) return e;
  return JWM_SOURCE_DIR_DEFAULT;
}

std::string bench_cpu_config_path(const std::string& name) {
  const auto names = bench_cpu_config_names();
  JWM_CHECK(std::find(names.begin(), names.end(), name) != names.end(), "bench case '{}': expected one of {}", name,
            fmt::join(names, ", "));
  return bench_source_dir() + "/configs/train/" + name + ".yaml";
}

BenchStat bench_stat(std::vector<double> v) {
  JWM_CHECK(!v.empty(), "bench: no repetitions to summarize");
  std::sort(v.begin(), v.end());
  BenchStat s;
  s.n = int(v.size());
  s.lo = v.front(), s.hi = v.back();
  s.median = v.size() % 2 ? v[v.size() / 2] : 0.5 * (v[v.size() / 2 - 1] + v[v.size() / 2]);
  return s;
}

std::string bench_verdict(const BenchStat& f) {
  if (f.median > 1.0)
    return fmt::format("NOISY: the median fraction of peak {:.2f} is above 1 (the machine's speed changed between "
                       "peak and case); not a figure", f.median);
  if (f.hi > 1.0)
    return fmt::format("noisy: {:.0f}% in the slowest-peak repetition is above 100%; the median is kept, its range "
                       "is wide", 100 * f.hi);
  if (f.hi - f.lo > 0.5 * f.median)
    return fmt::format("noisy: range {:.0f}-{:.0f}% is wider than half the median; rerun on a quiet machine",
                       100 * f.lo, 100 * f.hi);
  return "";
}

}  // namespace jwm
