// probe_targets.cpp — the per-task probe targets (the task table's, one row per task) and their evaluation on a
// state sequence.
#include "eval/probe/probe_targets.h"

#include <fmt/format.h>

#include <cmath>

#include "base/check.h"

namespace jwm {

const std::vector<ProbeTask>& probe_tasks() {
  // the task table's rows, in its order
  static const std::vector<ProbeTask> rows = [] {
    std::vector<ProbeTask> r;
    for (const EnvInfo& e : env_registry())
      for (const TaskInfo& t : e.tasks) r.push_back({t.name, e.name, e.state_dim, t.probe_targets});
    return r;
  }();
  return rows;
}

const ProbeTask& probe_task_find(const std::string& task, const std::string& env, int state_dim) {
  std::string names;
  const ProbeTask* row = nullptr;
  for (const ProbeTask& t : probe_tasks()) {
    names += (names.empty() ? "" : ", ") + t.task;
    if (!row && (task.empty() ? t.env == env : t.task == task)) row = &t;
  }
  if (task.empty())
    JWM_CHECK(row, "probe: no probe targets for env '{}' (the data's env): expected a dataset of one of the tasks {}",
              env, names);
  else
    JWM_CHECK(row, "--task '{}': unknown task: expected one of {}", task, names);
  JWM_CHECK(row->env == env, "--task {}: its targets are read from '{}' data, but the data's env is '{}'", row->task,
            row->env, env);
  JWM_CHECK(row->state_dim == state_dim, "probe: '{}' data has state_dim {}, the targets of task {} expect {}", env,
            state_dim, row->task, row->state_dim);
  return *row;
}

void probe_targets_compute(double* y, const ProbeTask& t, const float* state, int64_t T, int64_t S) {
  JWM_CHECK(S == t.state_dim, "probe: state has {} values per frame, task {} expects {}", S, t.task, t.state_dim);
  const int64_t K = int64_t(t.targets.size());
  for (int64_t i = 0; i < T; ++i)
    for (int64_t k = 0; k < K; ++k) {
      const ProbeTarget& g = t.targets[std::size_t(k)];
      const double v = state[i * S + g.index];
      JWM_CHECK(std::isfinite(v), "probe: state row {} value {} ({}) is not finite", i, g.index, g.name);
      y[i * K + k] = g.transform == ProbeTransform::sin ? std::sin(v) : g.transform == ProbeTransform::cos ? std::cos(v) : v;
    }
}

}  // namespace jwm
