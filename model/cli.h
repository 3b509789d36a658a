// cli.h — the model library's subcommands, registered by the jwm executable (tools/jwm.cpp).
// defines: model_register_cli
//
// jwm model-info (predictor config → parameter table and arena sizes).
// Callbacks run inside CLI11's parse(), so main()'s handler turns their errors into one line.
#pragma once

namespace CLI {
class App;
}

namespace jwm {
void model_register_cli(CLI::App& app);
}  // namespace jwm
