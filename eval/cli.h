// cli.h — the eval library's subcommands, registered by the jwm executable (tools/jwm.cpp).
// defines: eval_register_cli
//
// jwm gen-data (datasets), jwm env-replay; the planning commands of eval/plan/ (jwm eval, sweep, rollout,
// action-score) through plan_register_cli.
// Callbacks run inside CLI11's parse(), so main()'s handler turns their errors into one line.
#pragma once

namespace CLI {
class App;
}

namespace jwm {
void eval_register_cli(CLI::App& app);
}  // namespace jwm
