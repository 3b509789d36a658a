// cli.cpp — `jwm bench <case>`; each bench_<case>.cpp registers its own sub-subcommand.
#include "bench/cli.h"

#include <CLI/CLI.hpp>

namespace jwm {
void bench_register_cli(CLI::App& app) {
  CLI::App* bench = app.add_subcommand("bench", "Speed and memory benchmarks (ratios vs references measured in the same run)");
  bench->require_subcommand(1);
  bench_predictor_register(*bench);
  bench_encoder_register(*bench);
  bench_loader_register(*bench);
  bench_envs_register(*bench);
  bench_train_register(*bench);
  bench_planner_register(*bench);
  bench_comm_register(*bench);
}
}  // namespace jwm
