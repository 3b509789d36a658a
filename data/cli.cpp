// cli.cpp — the data library's subcommands.
#include "tools/cli.h"
namespace jwm {
void data_register_cli(CLI::App&) {}
}  // namespace jwm
