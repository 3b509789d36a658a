// jwm.cpp — the `jwm` command: one executable, one subcommand per capability.
// Each library declares its subcommands in <lib>/cli.h and registers them here, the top of the layering;
// main() maps errors to a one-line message and a non-zero exit code.
#include <CLI/CLI.hpp>
#include <cstdio>
#include <exception>

#include "bench/cli.h"
#include "data/cli.h"
#include "eval/cli.h"
#include "model/cli.h"
#include "trainer/cli.h"

int main(int argc, char** argv) {
  CLI::App app{"jwm: JEPA world models on CPU clusters (train over MPI, plan with CEM)"};
  app.require_subcommand(1);
  app.set_help_all_flag("--help-all", "Show help for every subcommand");
  // Bottom-up, so `jwm --help` lists model, data, eval, trainer, then bench commands.
  jwm::model_register_cli(app);
  jwm::data_register_cli(app);
  jwm::eval_register_cli(app);
  jwm::trainer_register_cli(app);
  jwm::bench_register_cli(app);
  try {
    app.parse(argc, argv);
  } catch (const CLI::ParseError& e) {
    return app.exit(e);
  } catch (const std::exception& e) {
    std::fprintf(stderr, "jwm: error: %s\n", e.what());
    return 1;
  }
  return 0;
}
