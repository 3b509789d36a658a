// cli.h — the data library's subcommands, registered by the jwm executable (tools/jwm.cpp).
// defines: data_register_cli
//
// jwm cache (feature cache), jwm import-droid.
// Callbacks run inside CLI11's parse(), so main()'s handler turns their errors into one line.
#pragma once

namespace CLI {
class App;
}

namespace jwm {
void data_register_cli(CLI::App& app);
}  // namespace jwm
