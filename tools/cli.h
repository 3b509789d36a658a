// cli.h — subcommand registration. Each function adds its library's subcommands to the app; the callbacks
// run inside CLI11's parse() so main()'s handler catches their errors.
#pragma once
#include <CLI/CLI.hpp>

namespace jwm {
void bench_register_cli(CLI::App& app);    // bench/cli.cpp: jwm bench {predictor,encoder,loader,envs}
void data_register_cli(CLI::App& app);     // data/cli.cpp: jwm cache, ...
void eval_register_cli(CLI::App& app);     // eval/cli.cpp: jwm gen-data, jwm env-replay, ...
void trainer_register_cli(CLI::App& app);  // trainer/cli.cpp: jwm train, ...

inline void cli_register_all(CLI::App& app) {
  bench_register_cli(app);
  data_register_cli(app);
  eval_register_cli(app);
  trainer_register_cli(app);
}
}  // namespace jwm
