// jwm.cpp — the `jwm` command: one executable, one subcommand per capability.
// Each library declares its subcommands in <lib>/cli.h and registers them here, the top of the layering;
// main() maps errors to a one-line message and a non-zero exit code.
#include <CLI/CLI.hpp>
#include <cstdio>
#include <cstdlib>
#include <exception>

#include "base/check.h"
#include "base/stop_signals.h"
#include "bench/cli.h"
#include "data/cli.h"
#include "eval/cli.h"
#include "model/cli.h"
#include "trainer/cli.h"

int main(int argc, char** argv) {
  // before MPI, OpenMP or the loader start a thread: they all inherit the blocked stop signals
  jwm::stop_signals_route();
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
    // --help and friends exit 0 through CLI11; every real parse error is one line, like the others.
    if (e.get_exit_code() == 0) return app.exit(e);
    std::fprintf(stderr, "jwm: error: %s\n", jwm::error_one_line(e.what()).c_str());
    return e.get_exit_code();
  } catch (const std::exception& e) {
    // jwm::Error is one line already; anything else (a library's exception) may quote raw input
    std::fprintf(stderr, "jwm: error: %s\n", jwm::error_one_line(e.what()).c_str());
    std::fflush(nullptr);
    // Every rank raised this one together: meet the others before exiting, or mpirun, seeing this rank exit
    // non-zero, may kill them before they print theirs.
    if (const auto* a = dynamic_cast<const jwm::AgreedError*>(&e); a && a->settle) a->settle();
    // Skip atexit handlers: after a failed write (full disk) HDF5 keeps a half-closed file in its ID table
    // and its library shutdown segfaults on it (H5F__close_cb). Everything worth keeping is flushed.
    std::_Exit(1);
  }
  return 0;
}
