// cli.cpp — the trainer library's subcommands.
#include "tools/cli.h"
namespace jwm {
void trainer_register_cli(CLI::App&) {}
}  // namespace jwm
