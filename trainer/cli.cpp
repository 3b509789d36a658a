// cli.cpp — the trainer library's subcommands (see trainer/cli.h): none until the distributed trainer lands.
#include "trainer/cli.h"

namespace jwm {

void trainer_register_cli(CLI::App&) {}

}  // namespace jwm
