// bench_loader.cpp — `jwm bench loader`: throughput of the prefetching training loader at paper shapes
// (batch 8, 4 frames × 256 tokens × 384 width fp32, frameskip 5) and its ratio to the predictor's
// consumption rate (loader batches/s × predictor step seconds; the issue requires ≥ 10).
//
// Cases (one JSON line each with --json):
//   memory  — MemorySliceSource: the assembly cost alone (gather + normalize + concatenate).
//   hdf5    — a synthetic HDF5 file written to a temp dir with the feature cache's per-episode layout
//             (/episodes/<i:06d>/features (T, N, E) float32, chunk = one frame), read frame by frame.
//             Just written, so it sits in the page cache: this is HDF5 overhead + memcpy, not disk speed.
//   cache   — a real feature cache (jwm cache's format, written by feature_cache_build from a synthetic
//             trajectory dataset and a synthetic encoder of the paper's token shape) through
//             FeatureCacheSliceSource; also page-cache resident.
//   file    — only with --cache PATH: an existing feature cache.
// Reference measured in the same run: memcpy bandwidth of one batch-sized buffer (mb_per_s_memcpy).
#include <CLI/CLI.hpp>
#include <unistd.h>

#include <chrono>
#include <cmath>
#include <cstring>
#include <cstdio>
#include <filesystem>
#include <memory>
#include <nlohmann/json.hpp>

#include "base/cli_checks.h"
#include "base/check.h"
#include "bench/cli.h"
#include "comm/comm.h"
#include "data/feature_cache.h"
#include "data/feature_cache_build.h"
#include "data/hdf5_util.h"
#include "data/loader.h"
#include "data/trajectory.h"

namespace jwm {

namespace {

namespace fs = std::filesystem;
using Clock = std::chrono::steady_clock;

struct BenchLoaderOpts {
  bool json = false;
  double step_ms = 4000;
  int batches = 40;
  int batch = 8, frames = 4, tokens = 256, width = 384, frameskip = 5;
  int episodes = 8;
  int64_t episode_len = 50;  // Wall trajectories
  int prefetch = 4;
  std::string cache;
};

float synth_value(int64_t i) { return static_cast<float>((i * 2654435761ull) % 65521) * (1.0f / 65521.0f) - 0.5f; }

void synth_episode(MemorySliceSource::Ep& e, int64_t ep, int64_t T, int N, int E, int A, int Q) {
  e.T = T;
  e.z.resize(static_cast<size_t>(T) * N * E);
  for (size_t i = 0; i < e.z.size(); ++i) e.z[i] = synth_value(static_cast<int64_t>(i) + ep * 7919);
  e.actions.resize(static_cast<size_t>(T) * A);
  for (size_t i = 0; i < e.actions.size(); ++i) e.actions[i] = synth_value(static_cast<int64_t>(i) * 31 + ep);
  e.proprio.resize(static_cast<size_t>(T) * Q);
  for (size_t i = 0; i < e.proprio.size(); ++i) e.proprio[i] = 30.0f * synth_value(static_cast<int64_t>(i) * 17 + ep);
}

// The synthetic feature file: features from HDF5 (data/hdf5_util.h, one frame per chunk as in the cache),
// actions/proprio kept in RAM (they are read once).
class Hdf5SynthSource final : public SliceSource {
 public:
  Hdf5SynthSource(const std::string& path, const MemorySliceSource& mem) : mem_(mem) {
    const int N = mem.tokens(), E = mem.width();
    {
      const h5::Loc f = h5::file_create(path);
      const h5::Loc g = h5::group_create(f, "episodes");
      std::vector<float> z;  // (T, N, E)
      for (int64_t ep = 0; ep < mem.n_episodes(); ++ep) {
        const int64_t T = mem.length(ep);
        z.resize(static_cast<size_t>(T) * N * E);
        std::vector<int64_t> all(T);
        for (int64_t t = 0; t < T; ++t) all[t] = t;
        mem.read_features(z.data(), ep, all.data(), static_cast<int>(T));
        const h5::Loc eg = h5::group_create(g, fmt::format("{:06d}", ep));
        h5::DsetSpec spec{h5::Dtype::f32, {hsize_t(T), hsize_t(N), hsize_t(E)}, {1, hsize_t(N), hsize_t(E)}, 0};
        h5::dset_write(eg, "features", spec, z.data());
      }
      h5::file_flush(f);
    }
    file_ = h5::file_open(path, false);
    const h5::Loc g = h5::group_open(file_, "episodes");
    for (int64_t ep = 0; ep < mem.n_episodes(); ++ep) groups_.push_back(h5::group_open(g, fmt::format("{:06d}", ep)));
  }
  int64_t n_episodes() const override { return mem_.n_episodes(); }
  int64_t length(int64_t ep) const override { return mem_.length(ep); }
  int tokens() const override { return mem_.tokens(); }
  int width() const override { return mem_.width(); }
  int action_dim() const override { return mem_.action_dim(); }
  int proprio_dim() const override { return mem_.proprio_dim(); }
  void read_features(float* out, int64_t ep, const int64_t* frames, int n) const override {
    h5::dset_read_rows(groups_.at(static_cast<size_t>(ep)), "features", h5::Dtype::f32,
                       std::vector<int64_t>(frames, frames + n), out);
  }
  void read_actions(float* out, int64_t ep) const override { mem_.read_actions(out, ep); }
  void read_proprio(float* out, int64_t ep) const override { mem_.read_proprio(out, ep); }

 private:
  const MemorySliceSource& mem_;
  h5::Loc file_;
  std::vector<h5::Loc> groups_;  // /episodes/<ep>
};

// Deterministic features of the requested token grid and width from an 8×8 frame (cheap: the bench measures
// reading, not encoding).
class SynthEncoder final : public FrameEncoder {
 public:
  SynthEncoder(int grid, int width) {
    id_.name = "bench_synth";
    id_.weights_hash = fmt::format("builtin:grid={},width={}", grid, width);
    id_.resolution = 8;
    id_.grid_h = id_.grid_w = grid;
    id_.width = width;
  }
  const EncoderIdentity& identity() const override { return id_; }
  void encode(float* out, const uint8_t* rgb, int64_t B, int H, int W) override {
    const int64_t per = static_cast<int64_t>(id_.grid_h) * id_.grid_w * id_.width;  // (N, E) floats
    for (int64_t b = 0; b < B; ++b) {
      const int64_t seed = rgb[b * H * W * 3] + 256 * rgb[b * H * W * 3 + 1];
      for (int64_t i = 0; i < per; ++i) out[b * per + i] = synth_value(i + seed * 104729);
    }
  }

 private:
  EncoderIdentity id_;
};

std::string build_synth_cache(const std::string& dir, const BenchLoaderOpts& o, int grid) {
  const std::string data = dir + "/traj.h5", cache = dir + "/cache.h5";
  TrajectoryInfo info;
  info.env = "bench";
  info.control_hz = 10;
  info.provenance = "jwm bench loader (synthetic)";
  info.n_episodes = o.episodes;
  info.action_dim = 2;
  info.proprio_dim = 2;
  info.state_dim = 2;
  info.height = 8;
  info.width = 8;
  {
    TrajectoryWriter w(data, info);
    for (int64_t i = 0; i < o.episodes; ++i) {
      Episode ep;
      ep.T = o.episode_len;
      ep.frames.resize(static_cast<size_t>(ep.T) * 8 * 8 * 3);
      for (size_t k = 0; k < ep.frames.size(); ++k) ep.frames[k] = static_cast<uint8_t>((k * 7 + i * 13 + k / 192) & 255);
      ep.actions.resize(static_cast<size_t>(ep.T) * 2);
      ep.proprio.resize(static_cast<size_t>(ep.T) * 2);
      ep.state.resize(static_cast<size_t>(ep.T) * 2);
      for (size_t k = 0; k < ep.actions.size(); ++k) ep.actions[k] = synth_value(static_cast<int64_t>(k) + i);
      for (size_t k = 0; k < ep.proprio.size(); ++k) ep.proprio[k] = ep.state[k] = 30 * synth_value(static_cast<int64_t>(k) * 3 + i);
      w.write_episode(i, ep);
    }
    w.finalize();
  }
  Comm comm = Comm::self();  // a private cache in this process's temp dir, whatever mpirun started
  SynthEncoder enc(grid, o.width);
  FeatureCacheOptions fo;
  fo.data = data;
  fo.out = cache;
  fo.progress = false;
  fo.command = "jwm bench loader";
  feature_cache_build(comm, enc, fo);
  return cache;
}

struct CaseResult {
  double batches_per_s = 0, mb_per_s = 0;
  size_t batch_bytes = 0;
};

// Consumer does nothing but take batches, so this is the loader's ceiling (its thread is the bottleneck).
CaseResult bench_case(const SliceSource& src, const BenchLoaderOpts& o) {
  std::vector<int64_t> eps(static_cast<size_t>(src.n_episodes())), lens(eps.size());
  for (size_t i = 0; i < eps.size(); ++i) {
    eps[i] = static_cast<int64_t>(i);
    lens[i] = src.length(eps[i]);
  }
  const NormStats stats = norm_stats_compute(src, eps);
  SliceIndex idx(SliceMode::every_offset, SliceSpec{o.frames, o.frameskip}, eps, lens, 234);
  LoaderConfig cfg;
  cfg.sampler.global_batch = o.batch;
  cfg.sampler.seed = 234;
  cfg.prefetch = o.prefetch;
  Loader loader(src, idx, stats, cfg);
  for (int i = 0; i < 3; ++i) loader.recycle(loader.next());  // warm-up: buffers allocated, pages touched
  CaseResult r;
  const auto t0 = Clock::now();
  for (int i = 0; i < o.batches; ++i) {
    Batch b = loader.next();
    r.batch_bytes = b.bytes();
    loader.recycle(std::move(b));
  }
  const double s = std::chrono::duration<double>(Clock::now() - t0).count();
  r.batches_per_s = o.batches / s;
  r.mb_per_s = r.batches_per_s * static_cast<double>(r.batch_bytes) / 1e6;
  return r;
}

double bench_memcpy_mb_per_s(size_t bytes) {
  std::vector<char> a(bytes, 1), b(bytes, 0);
  const int reps = 20;
  std::memcpy(b.data(), a.data(), bytes);
  const auto t0 = Clock::now();
  for (int i = 0; i < reps; ++i) {
    a[i] = static_cast<char>(i);
    std::memcpy(b.data(), a.data(), bytes);
  }
  const double s = std::chrono::duration<double>(Clock::now() - t0).count();
  volatile char sink = b[bytes / 2];
  (void)sink;
  return reps * static_cast<double>(bytes) / 1e6 / s;
}

void bench_loader_run(const BenchLoaderOpts& o) {
  JWM_CHECK(o.step_ms > 0, "bench loader: --step-ms must be > 0, got {}", o.step_ms);
  JWM_CHECK(o.batches >= 1, "bench loader: --batches must be >= 1");
  const int A = 2, Q = 2;  // Wall env dims (model action dim = 2·frameskip)
  MemorySliceSource mem(o.tokens, o.width, A, Q);
  for (int ep = 0; ep < o.episodes; ++ep) {
    MemorySliceSource::Ep e;
    synth_episode(e, ep, o.episode_len, o.tokens, o.width, A, Q);
    mem.add(std::move(e));
  }
  const double step_s = o.step_ms / 1000.0;
  const size_t batch_bytes = static_cast<size_t>(o.batch) * o.frames *
                             (static_cast<size_t>(o.tokens) * o.width + A * o.frameskip + Q) * sizeof(float);
  const double memcpy_mb_s = bench_memcpy_mb_per_s(batch_bytes);

  auto report = [&](const char* name, const CaseResult& r) {
    const double ratio = r.batches_per_s * step_s;
    if (o.json) {
      nlohmann::json j;
      j["case"] = name;
      j["batches_per_s"] = r.batches_per_s;
      j["mb_per_s"] = r.mb_per_s;
      j["ratio_vs_predictor"] = ratio;
      j["step_ms"] = o.step_ms;
      j["batch_mb"] = r.batch_bytes / 1e6;
      j["mb_per_s_memcpy"] = memcpy_mb_s;
      j["fraction_of_memcpy"] = r.mb_per_s / memcpy_mb_s;
      j["shape"] = fmt::format("B={} T={} N={} E={} f={}", o.batch, o.frames, o.tokens, o.width, o.frameskip);
      std::printf("%s\n", j.dump().c_str());
    } else {
      std::printf("%-8s %10.1f batches/s %9.0f MB/s  (%.2f of memcpy %.0f MB/s)  ratio vs %.0f ms/step: %.0f%s\n", name,
                  r.batches_per_s, r.mb_per_s, r.mb_per_s / memcpy_mb_s, memcpy_mb_s, o.step_ms, ratio,
                  ratio >= 10 ? "" : "  (< 10: the trainer would wait on data)");
    }
    std::fflush(stdout);
  };

  if (!o.json)
    std::printf("loader at B=%d T=%d N=%d E=%d f=%d (%.1f MB/batch), %d episodes x %lld steps, prefetch %d\n", o.batch,
                o.frames, o.tokens, o.width, o.frameskip, batch_bytes / 1e6, o.episodes,
                static_cast<long long>(o.episode_len), o.prefetch);
  report("memory", bench_case(mem, o));

  const fs::path dir = fs::temp_directory_path() / fmt::format("jwm_bench_loader_{}", ::getpid());
  fs::create_directories(dir);
  try {
    std::fprintf(stderr, "bench loader: writing a %.0f MB synthetic HDF5 feature file to %s\n",
                 o.episodes * o.episode_len * o.tokens * static_cast<double>(o.width) * 4 / 1e6, dir.c_str());
    CaseResult r;
    {
      Hdf5SynthSource h5src((dir / "features.h5").string(), mem);
      r = bench_case(h5src, o);
    }
    report("hdf5", r);
    const int grid = static_cast<int>(std::lround(std::sqrt(static_cast<double>(o.tokens))));
    if (grid * grid == o.tokens) {
      std::fprintf(stderr, "bench loader: building a feature cache of the same shape with feature_cache_build\n");
      const std::string cache = build_synth_cache(dir.string(), o, grid);
      FeatureCacheReader reader(cache);
      FeatureCacheSliceSource src(reader);
      report("cache", bench_case(src, o));
    } else {
      std::fprintf(stderr, "bench loader: --tokens %d is not a square grid, skipping the cache case\n", o.tokens);
    }
    fs::remove_all(dir);
  } catch (...) {
    fs::remove_all(dir);
    throw;
  }

  if (!o.cache.empty()) {
    FeatureCacheReader reader(o.cache);
    FeatureCacheSliceSource src(reader);
    report("file", bench_case(src, o));
  }
}

}  // namespace

void bench_loader_register(CLI::App& bench) {
  auto o = std::make_shared<BenchLoaderOpts>();
  CLI::App* c = bench.add_subcommand("loader", "Training loader throughput at paper shapes vs the predictor's step time");
  c->add_flag("--json", o->json, "One JSON object per case on stdout");
  c->add_option("--step-ms", o->step_ms, "Predictor training step time to compare against (ms)")->capture_default_str()->check(cli_real_in(1e-3, 1e7));
  c->add_option("--batches", o->batches, "Timed batches per case")->capture_default_str()->check(cli_int_in(1, 1000000));
  c->add_option("--batch", o->batch, "Batch size (per rank)")->capture_default_str()->check(cli_int_in(1, 65536));
  c->add_option("--frames", o->frames, "Frames per slice (W+1)")->capture_default_str()->check(cli_int_in(2, 1024));
  c->add_option("--tokens", o->tokens, "Tokens per frame (N)")->capture_default_str()->check(cli_int_in(1, 65536));
  c->add_option("--width", o->width, "Feature width (E)")->capture_default_str()->check(cli_int_in(1, 65536));
  c->add_option("--frameskip", o->frameskip, "Frameskip f")->capture_default_str()->check(cli_int_in(1, 1000));
  c->add_option("--episodes", o->episodes, "Synthetic episodes")->capture_default_str()->check(cli_int_in(1, 1000000));
  c->add_option("--episode-len", o->episode_len, "Synthetic episode length")->capture_default_str()->check(cli_int_in(1, 10000000));
  c->add_option("--prefetch", o->prefetch, "Batches prefetched ahead")->capture_default_str()->check(cli_int_in(1, 1024));
  c->add_option("--cache", o->cache, "Also bench this feature cache (jwm cache output)");
  c->callback([o] {
    MpiSession mpi(nullptr, nullptr);  // feature_cache_build takes a Comm; works with and without mpirun
    Comm world;
    if (world.rank() == 0) bench_loader_run(*o);  // a single-process measurement: other ranks idle
  });
}

}  // namespace jwm
