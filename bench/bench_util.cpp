// bench_util.cpp — the statistics of interleaved repetitions (Note [Interleaved peak]), the named cpu configs and
// the one runner of the PyTorch references.
#include "bench/bench_util.h"

#include <fmt/format.h>

#include <time.h>

#include <algorithm>
#include <chrono>
#include <cstdlib>
#include <filesystem>

#include "base/check.h"
#include "base/subprocess.h"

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

std::optional<nlohmann::json> bench_pytorch_run(const std::string& script, const std::string& args, int threads,
                                                std::string& note) {
  if (!std::filesystem::exists(script)) {
    note = "no " + script;
    return std::nullopt;
  }
  const std::string cmd = fmt::format(
      "env -u OPENBLAS_CORETYPE -u OPENBLAS_L2_SIZE OMP_NUM_THREADS={} /usr/bin/python3 '{}' {}", threads, script, args);
  std::string out;
  const int rc = subprocess_capture(cmd, out);
  if (rc != 0) {
    note = rc == -1 ? "cannot run " + cmd : fmt::format("reference exited with status {}: {}", rc, cmd);
    return std::nullopt;
  }
  const std::size_t pos = out.rfind('{');
  try {
    if (pos == std::string::npos) throw std::runtime_error("no JSON object in its output");
    return nlohmann::json::parse(out.substr(pos));
  } catch (const std::exception& e) {
    note = std::string("unparsable reference output: ") + e.what();
    return std::nullopt;
  }
}

std::string bench_pytorch_predictor_args(const PredictorConfig& c) {
  const char* proprio = c.proprio == ProprioMode::none ? "none" : c.proprio == ProprioMode::feature ? "feature" : "token";
  return fmt::format("--variant {} --grid {} {} --E {} --P {} --depth {} --heads {} --mlp-hidden {} --A {} --Q {} --Qe {} "
                     "--proprio {}",
                     c.variant, c.grid_h, c.grid_w, c.encoder_dim, c.embed_dim, c.depth, c.heads, c.F, c.action_dim,
                     c.proprio_dim, c.proprio_embed_dim, proprio);
}

}  // namespace jwm
