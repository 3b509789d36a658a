// probe_targets.h — what `jwm probe` reads out of each task's simulator state: one row per task, each target named
// and defined as a function of the state vector stored in the dataset (data/trajectory.h `state`).
// defines: ProbeTask, probe_tasks, probe_task_find, probe_targets_compute
//
// The targets are the task table's (TaskInfo::probe_targets, ProbeTarget: eval/envs/registry.h), beside each
// environment's state layout (eval/envs/*.cpp, docs/environments/*.md).
#pragma once
#include <cstdint>
#include <string>
#include <vector>

#include "eval/envs/registry.h"

namespace jwm {

struct ProbeTask {
  std::string task;  // the planning task's name (jwm eval --env), e.g. "tabletop-reach"
  std::string env;   // the dataset's env (the cache's `env` attribute), e.g. "tabletop"
  int state_dim = 0; // S of that env's datasets
  std::vector<ProbeTarget> targets;
};

const std::vector<ProbeTask>& probe_tasks();

// The row named `task`, or when task is empty the first row whose env is `env`. One-line errors: an unknown task
// (listing the known ones), a task whose env is not `env` (the data would be another task's), a state_dim that
// differs from the row's.
const ProbeTask& probe_task_find(const std::string& task, const std::string& env, int state_dim);

// y (T, K) ← the row's K targets of each state row of `state` (T, S); S must be the row's state_dim.
void probe_targets_compute(double* y, const ProbeTask& t, const float* state, int64_t T, int64_t S);

}  // namespace jwm
