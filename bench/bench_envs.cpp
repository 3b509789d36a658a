// bench_envs.cpp — `jwm bench envs [--json] [--steps N]`: environment steps per second, physics only
// ("step") and with a native-size render after every step ("step+render"), per environment. The ratio
// is against the same environment's "step" case measured in the same run. Environments that are not
// implemented yet are skipped with a note on stderr.
#include <CLI/CLI.hpp>
#include <fmt/format.h>

#include <chrono>
#include <cstdio>
#include <nlohmann/json.hpp>
#include <random>
#include <tuple>

#include "base/cli_checks.h"
#include "base/check.h"
#include "bench/cli.h"
#include "eval/envs/env.h"

namespace jwm {
namespace {

double bench_env_rate(Env& env, int64_t steps, bool with_render) {
  const EnvSpec& sp = env.spec();
  std::mt19937_64 gen(1);
  std::uniform_real_distribution<double> u(-1, 1);
  std::vector<double> a(sp.action_dim);
  std::vector<uint8_t> rgb(static_cast<size_t>(sp.render_size) * sp.render_size * 3);  // (R, R, 3)
  env.reset(0);
  if (with_render) env.render(rgb.data(), sp.render_size, sp.render_size);  // context creation not timed
  const auto t0 = std::chrono::steady_clock::now();
  for (int64_t t = 0; t < steps; ++t) {
    // Episodes of the evaluation length, so long random walks do not pin the state in a corner.
    if (t > 0 && t % std::max(1, sp.max_episode_steps) == 0) env.reset(static_cast<uint64_t>(t));
    for (auto& x : a) x = u(gen);
    env.step(a);
    if (with_render) env.render(rgb.data(), sp.render_size, sp.render_size);
  }
  const double s = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
  return steps / std::max(s, 1e-9);
}

}  // namespace

void bench_envs_register(CLI::App& bench) {
  auto json = std::make_shared<bool>(false);
  auto steps = std::make_shared<int64_t>(2000);
  CLI::App* c = bench.add_subcommand("envs", "Environment steps/s with and without rendering, per environment");
  c->add_flag("--json", *json, "one JSON object per case on stdout");
  c->add_option("--steps", *steps, "environment steps per case")->capture_default_str()->check(cli_int_in(1, 1000000000));
  c->callback([json, steps] {
    JWM_CHECK(*steps > 0, "bench envs: --steps {}: expected a positive count", *steps);
    if (!*json) std::printf("%-10s %-12s %14s %10s\n", "env", "mode", "steps/s", "vs step");
    for (const auto& name : env_names()) {
      std::unique_ptr<Env> env;
      try {
        env = env_make(name);
      } catch (const std::exception& e) {
        std::fprintf(stderr, "bench envs: skipping %s: %s\n", name.c_str(), e.what());
        continue;
      }
      const double step = bench_env_rate(*env, *steps, false);
      // Rendering is 10–1000× slower than stepping for some envs: fewer steps keep the case short.
      const int64_t rsteps = std::max<int64_t>(50, *steps / 10);
      const double render = bench_env_rate(*env, rsteps, true);
      for (auto [mode, rate, n] : {std::tuple{"step", step, *steps}, {"step+render", render, rsteps}}) {
        if (*json) {
          nlohmann::json j = {{"case", name},           {"mode", mode},
                              {"steps_per_s", rate},    {"ratio_vs_step", rate / step},
                              {"steps", n},             {"render_size", env->spec().render_size}};
          std::printf("%s\n", j.dump().c_str());
        } else {
          std::printf("%-10s %-12s %14.1f %10.3f\n", name.c_str(), mode, rate, rate / step);
        }
      }
      std::fflush(stdout);
    }
  });
}

}  // namespace jwm
