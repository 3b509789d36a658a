// cli.h — the trainer library's subcommands, registered by the jwm executable (tools/jwm.cpp).
// defines: trainer_register_cli
//
// `jwm train` (trainer/train.h): data-parallel training over MPI; one process is the debug run.
// Callbacks run inside CLI11's parse(), so main()'s handler turns their errors into one line.
#pragma once

namespace CLI {
class App;
}

namespace jwm {
void trainer_register_cli(CLI::App& app);
}  // namespace jwm
