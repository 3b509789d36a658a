// registry.cpp — name → environment factory. Each environment's .cpp defines its env_make_<name>().
#include <fmt/format.h>
#include <fmt/ranges.h>

#include "base/check.h"
#include "eval/envs/env.h"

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

}  // namespace jwm
