// cli.cpp — `jwm bench <case>`; each bench_<case>.cpp registers its own sub-subcommand.
#include "tools/cli.h"

namespace jwm {
void bench_predictor_register(CLI::App& bench);  // bench_predictor.cpp
void bench_encoder_register(CLI::App& bench);    // bench_encoder.cpp
void bench_loader_register(CLI::App& bench);     // bench_loader.cpp
void bench_envs_register(CLI::App& bench);       // bench_envs.cpp
void bench_planner_register(CLI::App& bench);    // bench_planner.cpp

void bench_register_cli(CLI::App& app) {
  CLI::App* bench = app.add_subcommand("bench", "Speed and memory benchmarks (ratios vs references measured in the same run)");
  bench->require_subcommand(1);
  bench_predictor_register(*bench);
  bench_encoder_register(*bench);
  bench_loader_register(*bench);
  bench_envs_register(*bench);
  bench_planner_register(*bench);
}
}  // namespace jwm
