// bench_util.cpp — the statistics of interleaved repetitions (Note [Interleaved peak]) and the named cpu configs.
#include "bench/bench_util.h"

#include <fmt/format.h>

#include <time.h>

#include <algorithm>
#include <chrono>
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

double bench_cpu_s() {
  timespec t{};
  clock_gettime(CLOCK_PROCESS_CPUTIME_ID, &t);
  return double(t.tv_sec) + 1e-9 * double(t.tv_nsec);
}

BenchPeak bench_peak_measure(Precision p, int reps) {
  const int64_t n = 1024;
  std::vector<float> a(std::size_t(n * n)), b(std::size_t(n * n)), c(std::size_t(n * n));
  for (int64_t i = 0; i < n * n; ++i) a[std::size_t(i)] = b[std::size_t(i)] = 0.001f * float(i % 17);  // no denormals
  MatmulCtx mm(p);
  auto run = [&] { matmul_strided(mm, c.data(), 0, n, a.data(), 0, n, 1, b.data(), 0, n, 1, nullptr, 1, n, n, n, 1.0f, false); };
  run();  // primitive creation, pages
  BenchPeak pk;
  const double fl = 2.0 * double(n) * double(n) * double(n);
  for (int r = 0; r < reps; ++r) {
    const auto w0 = std::chrono::steady_clock::now();
    const double c0 = bench_cpu_s();
    run();
    const double cs = bench_cpu_s() - c0, ws = std::chrono::duration<double>(std::chrono::steady_clock::now() - w0).count();
    pk.wall_gflops = std::max(pk.wall_gflops, fl / ws / 1e9);
    if (cs > 0) pk.cpu_gflops = std::max(pk.cpu_gflops, fl / cs / 1e9);
  }
  return pk;
}

}  // namespace jwm
