// registry.h — one table of what differs between simulators and between evaluation tasks. Each environment's
// .cpp defines its row (env_info_<name>(), beside its Env) and registry.cpp lists the rows, so a new
// environment or task is one new file and one table row; nothing else switches on a task's name.
// defines: GoalSource, TaskBudget, TaskStats, ProbeTransform, ProbeTarget, TaskInfo, EnvInfo, env_registry, env_info, task_info,
//          eval_env_names, eval_env_make, eval_task_of_env
//
// The evaluation code reads its per-task facts from here: the goal source and the paper's budgets
// (eval_config_defaults), the success radius of the summary (eval_summarize), the coordinates of ep_end_dist
// (episode_run), the reference DATA_STATS of the oracle (plan_reference_stats) and the state targets of
// `jwm probe` (eval/probe/probe_targets.h). Behaviour (the success
// rule, the scripted expert) stays on Env as virtuals.
#pragma once
#include <cstdint>
#include <memory>
#include <string>
#include <vector>

#include "eval/envs/env.h"
#include "eval/envs/policy.h"

namespace jwm {

// Where an evaluation episode's goal comes from (jepa-wms-code.md §4.2).
enum class GoalSource {
  random_state,  // env.sample_init_goal(seed): Wall, PointMaze
  dset,          // a dataset segment's actions replayed from its first state: Push-T
  expert         // Env::expert_act run from the initial state for max_steps: tabletop reach tasks
};

// The task's planning protocol where the paper sets it per task (App. "Planning Optimization";
// jepa-wms-code.md §4, §6.2); eval_config_defaults copies it into the EvalConfig.
struct TaskBudget {
  int64_t episodes = 0;
  int max_steps = 0;            // M: env steps per episode
  int64_t act_steps = 0;        // m: model actions executed per plan
  int64_t planner_iterations = 0;  // J: CEM iterations / CMA-ES generations
};

// The reference's DATA_STATS for the task (environments.md), used by the oracle when no --stats is given.
struct TaskStats {
  std::vector<float> action_mean, action_std;    // (A_env)
  std::vector<float> proprio_mean, proprio_std;  // (Q)
};

// One state target of `jwm probe`: target = transform(state[index]).
enum class ProbeTransform { identity, sin, cos };
struct ProbeTarget {
  std::string name;  // CSV / plot label, e.g. "block_angle_sin"
  int index = 0;     // into the state vector (S)
  ProbeTransform transform = ProbeTransform::identity;
};

// One evaluation task (`eval.env`): a simulator in one configuration.
struct TaskInfo {
  std::string name;                  // eval.env: "wall", "tabletop-reach", ...
  std::unique_ptr<Env> (*make)();    // the simulator set up for this task
  GoalSource goal_source;            // the default goal source; expert only where the Env has an expert
  int dist_dims;                     // leading state coordinates of the success rule and of final_dist
  double success_dist;               // the success radius on those coordinates (EvalSummary::succ_dist)
  TaskBudget budget;
  TaskStats stats;
  std::vector<ProbeTarget> probe_targets;  // what `jwm probe` reads out of this task's states
};

// One simulator (`gen-data --env`) and the evaluation tasks run on it.
struct EnvInfo {
  std::string name;                  // EnvSpec::name: "wall", "pointmaze", "pusht", "tabletop"
  std::unique_ptr<Env> (*make)();
  std::unique_ptr<DataPolicy> (*data_policy)(const DataPolicyOptions&);
  int64_t reference_episodes;        // episodes of the reference dataset (what `jwm gen-data` writes by default)
  int state_dim;                     // EnvSpec::state_dim, known without building the simulator
  std::vector<TaskInfo> tasks;       // first: the task evaluated when only the environment is known
};

// Every row, in env_names() order.
const std::vector<EnvInfo>& env_registry();
// Throw jwm::Error naming the value and listing the expected names for an unknown name.
const EnvInfo& env_info(const std::string& env);
const TaskInfo& task_info(const std::string& task);

// Evaluation task names: every row's tasks, in table order (wall, pointmaze, pusht, tabletop-reach,
// tabletop-reach-wall).
std::vector<std::string> eval_env_names();
std::unique_ptr<Env> eval_env_make(const std::string& task);
// The task evaluated on a simulator's data when no task is named (its row's first: tabletop → tabletop-reach).
const std::string& eval_task_of_env(const std::string& env);

}  // namespace jwm
