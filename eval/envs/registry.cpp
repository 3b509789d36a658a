// registry.cpp — the table of environments and their evaluation tasks (registry.h). Each environment's .cpp
// defines its row, env_info_<name>(); adding one is that file and one line in env_registry().
#include "eval/envs/registry.h"

#include <fmt/format.h>
#include <fmt/ranges.h>

#include "base/check.h"

namespace jwm {

EnvInfo env_info_wall();
EnvInfo env_info_pointmaze();
EnvInfo env_info_pusht();
EnvInfo env_info_tabletop();

const std::vector<EnvInfo>& env_registry() {
  static const std::vector<EnvInfo> rows{env_info_wall(), env_info_pointmaze(), env_info_pusht(), env_info_tabletop()};
  return rows;
}

std::vector<std::string> env_names() {
  std::vector<std::string> names;
  for (const EnvInfo& e : env_registry()) names.push_back(e.name);
  return names;
}

const EnvInfo& env_info(const std::string& env) {
  for (const EnvInfo& e : env_registry())
    if (e.name == env) return e;
  JWM_FAIL("unknown environment '{}': expected one of {}", env, fmt::join(env_names(), ", "));
}

std::vector<std::string> eval_env_names() {
  std::vector<std::string> names;
  for (const EnvInfo& e : env_registry())
    for (const TaskInfo& t : e.tasks) names.push_back(t.name);
  return names;
}

const TaskInfo& task_info(const std::string& task) {
  for (const EnvInfo& e : env_registry())
    for (const TaskInfo& t : e.tasks)
      if (t.name == task) return t;
  JWM_FAIL("unknown evaluation task '{}': expected one of {}", task, fmt::join(eval_env_names(), ", "));
}

const std::string& eval_task_of_env(const std::string& env) {
  const EnvInfo& e = env_info(env);
  JWM_CHECK(!e.tasks.empty(), "environment '{}' has no evaluation task", env);
  return e.tasks.front().name;
}

std::unique_ptr<Env> env_make(const std::string& name) { return env_info(name).make(); }
std::unique_ptr<Env> eval_env_make(const std::string& task) { return task_info(task).make(); }

std::unique_ptr<DataPolicy> data_policy_make(const std::string& env, const DataPolicyOptions& o) {
  return env_info(env).data_policy(o);
}

int64_t data_policy_reference_episodes(const std::string& env) { return env_info(env).reference_episodes; }

// The Env default: no scripted expert (registry.cpp is the library's one shared .cpp).
std::vector<double> Env::expert_act(std::span<const double>) const {
  JWM_FAIL("env {} has no scripted expert (goal_source expert)", spec().name);
}

}  // namespace jwm
