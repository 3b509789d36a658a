// plan_cli.h — pieces of the planning commands shared by `jwm eval`, `jwm sweep` and the trainer's eval ranks.
// defines: plan_load_eval_section, plan_reference_stats, plan_register_cli
#pragma once
#include <yaml-cpp/yaml.h>

#include <CLI/CLI.hpp>
#include <string>
#include <vector>

#include "data/norm_stats.h"

namespace jwm {

// The 'eval' section of a YAML run config (empty map when config is "" or has none), with `key=value`
// overrides applied (values parsed as YAML).
YAML::Node plan_load_eval_section(const std::string& config, const std::vector<std::string>& sets);
// The reference's DATA_STATS for a task (environments.md), for the oracle; tabletop/DROID: identity.
NormStats plan_reference_stats(const std::string& env);
void plan_register_cli(CLI::App& app);

}  // namespace jwm
