// bench_encoder.cpp — `jwm bench encoder`: frozen-encoder throughput, and the hidden measurement behind the
// default encoder choice (`jwm bench encoder-monotonicity`, see docs/encoders.md).
//
// encoder: DINOv2 ViT-S/14 at 224 px with random weights in the real shapes (written to a temporary
//   model.safetensors and loaded through the real loader), frames/s over uint8 frames → patch tokens
//   (preprocessing included). FLOPs = Σ 2·M·N·K over the matmuls the forward executes (patch embedding,
//   qkv, q·kᵀ, P·v, proj, fc1, fc2 — softmax/LayerNorm/GELU not counted). References in the same run: the
//   GEMM peak of a large oneDNN fp32 matmul (matmul_measure_peak_gflops) and the same model in PyTorch
//   (tests/reference/dino_ref.py --bench, run with OPENBLAS_CORETYPE / OPENBLAS_L2_SIZE unset).
//   JSON keys per case: case, frames_per_s, gflops, fraction_of_peak, speedup_vs_pytorch.
//
// encoder-monotonicity: on Wall frames (eval/envs/wall_sim.h renderer), for goals drawn by the evaluation
//   sampler and dot positions on a lattice of free space, the Spearman rank correlation of
//   ‖e(x) − e(goal)‖ against ‖p − p_goal‖, the same restricted to near (< 10 px) and far (> 12 px) pairs, and the far
//   contrast (mean distance at 30–45 px over mean distance at 12–20 px, minus 1; 0 = flat).
#include <CLI/CLI.hpp>
#include <omp.h>

#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <filesystem>
#include <functional>
#include <nlohmann/json.hpp>
#include <numeric>
#include <string>
#include <vector>

#include "base/cli_checks.h"
#include "base/check.h"
#include "base/rank_stats.h"
#include "bench/bench_util.h"
#include "bench/cli.h"
#include "eval/envs/wall_sim.h"
#include "model/encoder.h"
#include "model/encoder_dino.h"
#include "model/encoder_pyramid.h"
#include "model/matmul.h"
#include "model/safetensors.h"

namespace jwm {
namespace {

namespace fs = std::filesystem;
using Clock = std::chrono::steady_clock;

// ---------------------------------------------------------------------------------------------------------
// encoder throughput

struct BenchEncOpts {
  bool json = false, no_pytorch = false;
  int batch = 8, reps = 3, threads = 2;
  std::string source_dir = bench_source_dir();
};

double dinov2_flops_per_frame(const DinoArch& a, int res) {
  const double g = res / a.patch, N = g * g, L = 1 + a.registers + N, D = a.width, F = a.mlp;
  const double K = 3.0 * a.patch * a.patch;
  const double per_layer = 2 * L * D * 3 * D + 2 * L * L * D + 2 * L * L * D + 2 * L * D * D + 2 * L * D * F + 2 * L * F * D;
  return 2 * N * K * D + a.depth * per_layer;
}

// A model.safetensors with every tensor of the architecture, N(0, 1/fan_in) (LayerNorm/LayerScale ~1).
void write_random_dino(const std::string& path, const DinoArch& a) {
  std::vector<std::vector<float>> data;
  std::vector<StWrite> w;
  uint64_t s = 12345;
  auto u = [&] {
    s = s * 6364136223846793005ULL + 1442695040888963407ULL;
    return static_cast<double>(s >> 11) / 9007199254740992.0;
  };
  for (const auto& [name, shape] : dino_expected_tensors(a)) {
    int64_t n = 1;
    for (int64_t d : shape) n *= d;
    std::vector<float> v(n);
    const bool ones = name.find("lambda1") != std::string::npos ||
                      (name.find("norm") != std::string::npos && name.find("weight") != std::string::npos);
    const double fan = shape.size() > 1 ? static_cast<double>(n / shape[0]) : 1.0;
    for (auto& x : v) x = ones ? 1.0f : static_cast<float>((u() * 2 - 1) * std::sqrt(3.0 / fan));
    data.push_back(std::move(v));
    w.push_back({name, "F32", shape, data.back().data(), n * 4});
  }
  safetensors_write(path, w, {{"format", "pt"}});
}

nlohmann::json run_pytorch(const BenchEncOpts& o) {
  const std::string script = o.source_dir + "/tests/reference/dino_ref.py";
  JWM_CHECK(fs::exists(script), "bench encoder: PyTorch reference '{}' not found (set --source-dir)", script);
  std::string note;
  auto j = bench_pytorch_run(script, fmt::format("--bench {} {} {}", o.batch, o.reps, o.threads), o.threads, note);
  JWM_CHECK(j, "bench encoder: PyTorch reference: {}", note);
  return *j;
}

void bench_encoder_run(const BenchEncOpts& o) {
  omp_set_num_threads(o.threads);
  const DinoArch a = dino_arch("dinov2_vits14");
  const int res = 224;
  const std::string path = (fs::temp_directory_path() / fmt::format("jwm_bench_dinov2_vits14_{}.safetensors", getpid())).string();
  std::fprintf(stderr, "bench encoder: writing random %s weights (%s)\n", a.name.c_str(), path.c_str());
  write_random_dino(path, a);
  std::unique_ptr<FrameEncoder> enc;
  try {
    enc = dino_encoder_make(a, path, res);
  } catch (...) {
    fs::remove(path);
    throw;
  }
  fs::remove(path);
  const int B = o.batch;
  std::vector<uint8_t> frames(static_cast<size_t>(B) * res * res * 3);
  for (size_t i = 0; i < frames.size(); ++i) frames[i] = static_cast<uint8_t>((i * 2654435761u) >> 24);
  std::vector<float> out(static_cast<size_t>(B) * 256 * 384);
  enc->encode(out.data(), frames.data(), B, res, res);  // warm-up: primitive creation
  double best = 1e30;
  for (int r = 0; r < o.reps; ++r) {
    const auto t0 = Clock::now();
    enc->encode(out.data(), frames.data(), B, res, res);
    best = std::min(best, std::chrono::duration<double>(Clock::now() - t0).count());
    std::fprintf(stderr, "bench encoder: jwm rep %d/%d %.1f frames/s\n", r + 1, o.reps, B / best);
  }
  std::fprintf(stderr, "bench encoder: measuring the oneDNN fp32 GEMM peak\n");
  const double peak = matmul_measure_peak_gflops(Precision::fp32, 2048, 3);
  const double flops = dinov2_flops_per_frame(a, res);
  const double fps = B / best, gf = fps * flops / 1e9;
  double pt_fps = 0, pt_gf = 0;
  if (!o.no_pytorch) {
    std::fprintf(stderr, "bench encoder: running the PyTorch reference\n");
    const nlohmann::json pt = run_pytorch(o);
    pt_fps = pt.at("frames_per_s").get<double>();
    pt_gf = pt_fps * flops / 1e9;
  }
  const double speedup = pt_fps > 0 ? fps / pt_fps : 0.0;
  // libgomp reads this at start-up only; on a shared machine "passive" avoids spinning threads stealing
  // the cores (measured 2.3x on this box under load), so the figure depends on it: record it.
  const char* wp = std::getenv("OMP_WAIT_POLICY");
  const std::string wait_policy = wp ? wp : "unset";
  if (o.json) {
    nlohmann::json j = {{"case", "dinov2_vits14_224"}, {"frames_per_s", fps}, {"gflops", gf},
                        {"fraction_of_peak", gf / peak}, {"speedup_vs_pytorch", speedup}, {"peak_gflops", peak},
                        {"batch", B}, {"threads", o.threads}, {"flops_per_frame", flops},
                        {"omp_wait_policy", wait_policy}};
    std::printf("%s\n", j.dump().c_str());
    if (!o.no_pytorch) {
      nlohmann::json p = {{"case", "dinov2_vits14_224_pytorch"}, {"frames_per_s", pt_fps}, {"gflops", pt_gf},
                          {"fraction_of_peak", pt_gf / peak}, {"speedup_vs_pytorch", 1.0}, {"peak_gflops", peak},
                          {"batch", B}, {"threads", o.threads}, {"omp_wait_policy", wait_policy}};
      std::printf("%s\n", p.dump().c_str());
    }
  } else {
    std::printf("DINOv2 ViT-S/14 @224, batch %d, %d threads, OMP_WAIT_POLICY %s, %.2f GFLOP/frame (2·M·N·K over executed matmuls)\n",
                B, o.threads, wait_policy.c_str(), flops / 1e9);
    std::printf("  oneDNN fp32 GEMM peak   %8.1f GFLOP/s\n", peak);
    std::printf("  jwm                     %8.2f frames/s  %8.1f GFLOP/s  %5.1f%% of peak\n", fps, gf, 100 * gf / peak);
    if (!o.no_pytorch)
      std::printf("  PyTorch %-15s %8.2f frames/s  %8.1f GFLOP/s  %5.1f%% of peak   (jwm speedup %.2fx)\n", "", pt_fps,
                  pt_gf, 100 * pt_gf / peak, speedup);
  }
}

// ---------------------------------------------------------------------------------------------------------
// monotonicity of embedding distance vs true distance on Wall frames

struct MonoOpts {
  bool json = false;
  int goals = 32;
  double step = 2.0;
};

void monotonicity_run(const MonoOpts& o) {
  // Dot positions on a lattice of the free space of both rooms (and the door), inside the sampler's range.
  std::vector<WallPos> pos;
  for (double y = 7.4; y <= 56.6; y += o.step)
    for (double x = 7.4; x <= 56.6; x += o.step)
      if (!wall_in_solid(x, y)) pos.push_back({x, y});
  std::vector<WallPos> goal;
  for (int g = 0; g < o.goals; ++g) goal.push_back(wall_sample_init_goal(static_cast<uint32_t>(g)).goal);
  const int S = kWallImg;
  const int64_t P = static_cast<int64_t>(pos.size()), G = static_cast<int64_t>(goal.size());
  std::vector<uint8_t> frames((P + G) * S * S * 3);  // (P + G, 65, 65, 3): lattice then goals
  for (int64_t i = 0; i < P + G; ++i) wall_render_native(frames.data() + i * S * S * 3, i < P ? pos[i] : goal[i - P]);
  std::fprintf(stderr, "encoder-monotonicity: %lld positions x %lld goals\n", static_cast<long long>(P),
               static_cast<long long>(G));

  struct Cand {
    std::string name;
    std::function<std::unique_ptr<FrameEncoder>()> make;  // null: raw pixels
  };
  auto pyr = [](int grid, std::vector<float> sig, float pw) {
    return [=] {
      PyramidConfig c;
      c.grid = grid, c.sigmas = sig, c.gain_power = pw;
      return pyramid_encoder_make(c);
    };
  };
  const std::vector<Cand> cands = {
      {"raw_pixels_65", nullptr},
      {"pyramid g8 s2-16 p0", pyr(8, {2, 4, 8, 16}, 0)},
      {"pyramid g8 s2-16 p1", pyr(8, {2, 4, 8, 16}, 1)},
      {"pyramid g8 s2-16 p2", pyr(8, {2, 4, 8, 16}, 2)},
      {"pyramid g8 s2-16 p3", pyr(8, {2, 4, 8, 16}, 3)},
      {"pyramid g8 s2-32 p2", pyr(8, {2, 4, 8, 16, 32}, 2)},
      {"pyramid g4 s2-16 p2", pyr(4, {2, 4, 8, 16}, 2)},
      {"pyramid g16 s2-16 p2", pyr(16, {2, 4, 8, 16}, 2)},
      {"random_vit", [] { return random_vit_encoder_make(RandomVitConfig{}); }},
  };
  for (const Cand& c : cands) {
    const auto t0 = Clock::now();
    int64_t dim = S * S * 3;
    std::vector<float> emb;
    std::string id = "raw 65x65x3 /255";
    if (c.make) {
      auto enc = c.make();
      dim = static_cast<int64_t>(enc->identity().grid_h) * enc->identity().grid_w * enc->identity().width;
      emb.resize((P + G) * dim);
      enc->encode(emb.data(), frames.data(), P + G, S, S);
      id = enc->identity().describe();
    } else {
      emb.resize((P + G) * dim);
      for (size_t i = 0; i < emb.size(); ++i) emb[i] = frames[i] / 255.0f;
    }
    const double enc_s = std::chrono::duration<double>(Clock::now() - t0).count();
    double rho = 0, rho_far = 0, rho_near = 0, contrast = 0;
    for (int64_t g = 0; g < G; ++g) {
      const float* eg = emb.data() + (P + g) * dim;
      std::vector<double> de(P), dt(P), de_far, dt_far, de_near, dt_near;
      double near_sum = 0, far_sum = 0;
      int near_n = 0, far_n = 0;
      for (int64_t i = 0; i < P; ++i) {
        const float* ei = emb.data() + i * dim;
        double s2 = 0;
        for (int64_t k = 0; k < dim; ++k) s2 += (ei[k] - eg[k]) * static_cast<double>(ei[k] - eg[k]);
        de[i] = std::sqrt(s2);
        dt[i] = std::hypot(pos[i].x - goal[g].x, pos[i].y - goal[g].y);
        if (dt[i] > 12) de_far.push_back(de[i]), dt_far.push_back(dt[i]);
        if (dt[i] < 10) de_near.push_back(de[i]), dt_near.push_back(dt[i]);
        if (dt[i] >= 12 && dt[i] <= 20) near_sum += de[i], ++near_n;
        if (dt[i] >= 30 && dt[i] <= 45) far_sum += de[i], ++far_n;
      }
      rho += stats_spearman(de, dt) / G;
      rho_far += stats_spearman(de_far, dt_far) / G;
      rho_near += stats_spearman(de_near, dt_near) / G;
      if (near_n && far_n) contrast += (far_sum / far_n) / (near_sum / near_n) / G;
    }
    contrast -= 1.0;
    if (o.json) {
      nlohmann::json j = {{"case", c.name},         {"spearman", rho},        {"spearman_far", rho_far}, {"spearman_near", rho_near},
                          {"far_contrast", contrast}, {"dim", dim},            {"positions", P},
                          {"goals", G},              {"encode_s", enc_s},      {"identity", id}};
      std::printf("%s\n", j.dump().c_str());
    } else {
      std::printf("%-22s dim %6lld  spearman %.3f  near(<10px) %.3f  far(>12px) %.3f  far_contrast %+.3f  (%.2f s)\n",
                  c.name.c_str(), static_cast<long long>(dim), rho, rho_near, rho_far, contrast, enc_s);
    }
    std::fflush(stdout);
  }
}

}  // namespace

void bench_encoder_register(CLI::App& bench) {
  auto o = std::make_shared<BenchEncOpts>();
  CLI::App* s = bench.add_subcommand("encoder", "DINOv2-S/14 @224 frames/s and fraction of GEMM peak vs PyTorch");
  s->add_flag("--json", o->json, "one JSON object per case on stdout");
  s->add_option("--batch", o->batch, "frames per encode call")->check(cli_int_in(1, 4096));
  s->add_option("--reps", o->reps, "timed repetitions (best is reported)")->check(cli_int_in(1, 1000000));
  s->add_option("--threads", o->threads, "OpenMP threads for jwm and PyTorch")->check(cli_int_in(1, 1024));
  s->add_flag("--no-pytorch", o->no_pytorch, "skip the PyTorch reference");
  s->add_option("--source-dir", o->source_dir, "repository root (for tests/reference/dino_ref.py)");
  s->callback([o] { bench_encoder_run(*o); });

  auto m = std::make_shared<MonoOpts>();
  CLI::App* t = bench.add_subcommand("encoder-monotonicity", "Embedding vs true distance on Wall frames (docs/encoders.md)");
  t->group("");  // hidden: a measurement for the docs, not a speed benchmark
  t->add_flag("--json", m->json, "one JSON object per candidate encoder on stdout");
  t->add_option("--goals", m->goals, "goals drawn by the Wall evaluation sampler (seeds 0..goals-1)")->check(cli_int_in(1, 1000000));
  t->add_option("--step", m->step, "lattice step of dot positions, px")->check(cli_real_in(0.01, 65));
  t->callback([m] { monotonicity_run(*m); });
}

}  // namespace jwm
