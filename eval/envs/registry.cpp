// registry.cpp — name → environment and data-policy factories. Each environment's .cpp defines its
// env_make_<name>() and data_policy_<name>().
#include <fmt/format.h>
#include <fmt/ranges.h>

#include "base/check.h"
#include "eval/envs/env.h"
#include "eval/envs/policy.h"

namespace jwm {

std::unique_ptr<Env> env_make_wall();
std::unique_ptr<Env> env_make_pointmaze();
std::unique_ptr<Env> env_make_pusht();
std::unique_ptr<Env> env_make_tabletop();

std::vector<std::string> env_names() { return {"wall", "pointmaze", "pusht", "tabletop"}; }

std::unique_ptr<Env> env_make(const std::string& name) {
  if (name == "wall") return env_make_wall();
  if (name == "pointmaze") return env_make_pointmaze();
  if (name == "pusht") return env_make_pusht();
  if (name == "tabletop") return env_make_tabletop();
  JWM_FAIL("unknown environment '{}': expected one of {}", name, fmt::join(env_names(), ", "));
}

std::unique_ptr<DataPolicy> data_policy_make(const std::string& env, const DataPolicyOptions& o) {
  if (env == "wall") return data_policy_wall(o);
  if (env == "pointmaze") return data_policy_pointmaze(o);
  if (env == "pusht") return data_policy_pusht(o);
  if (env == "tabletop") return data_policy_tabletop(o);
  JWM_FAIL("unknown environment '{}': expected one of {}", env, fmt::join(env_names(), ", "));
}

int64_t data_policy_reference_episodes(const std::string& env) {
  // Reference dataset sizes (environments.md §1.6, §2.6, §3.6); tabletop is ours.
  if (env == "wall") return 1920;
  if (env == "pointmaze") return 2000;
  if (env == "pusht") return 18500;
  if (env == "tabletop") return 200;
  JWM_FAIL("unknown environment '{}': expected one of {}", env, fmt::join(env_names(), ", "));
}

}  // namespace jwm
