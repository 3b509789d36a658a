// cli.cpp — the eval library's subcommands.
#include "tools/cli.h"
namespace jwm {
void eval_register_cli(CLI::App&) {}
}  // namespace jwm
