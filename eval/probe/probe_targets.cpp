// probe_targets.cpp — the per-task probe targets (one row per task) and their evaluation on a state sequence.
#include "eval/probe/probe_targets.h"

#include <fmt/format.h>

#include <cmath>

#include "base/check.h"

namespace jwm {

const std::vector<ProbeTask>& probe_tasks() {
  using P = ProbeTransform;
  // State layouts: Wall (2) dot x, y; PointMaze (4) qpos x, y, qvel x, y; Push-T (7) agent x, y, block x, y, block
  // angle in [0, 2π), agent vx, vy; tabletop (30) qpos (hand x y z, ...), qvel, wall flag. The block angle is read
  // as sin and cos: the raw angle wraps at 2π, which no smooth readout can follow.
  static const std::vector<ProbeTask> rows = {
      {"wall", "wall", 2, {{"x", 0}, {"y", 1}}},
      {"pointmaze", "pointmaze", 4, {{"x", 0}, {"y", 1}, {"vx", 2}, {"vy", 3}}},
      {"pusht", "pusht", 7,
       {{"agent_x", 0}, {"agent_y", 1}, {"block_x", 2}, {"block_y", 3}, {"block_angle_sin", 4, P::sin},
        {"block_angle_cos", 4, P::cos}}},
      {"tabletop-reach", "tabletop", 30, {{"hand_x", 0}, {"hand_y", 1}, {"hand_z", 2}}},
      {"tabletop-reach-wall", "tabletop", 30, {{"hand_x", 0}, {"hand_y", 1}, {"hand_z", 2}}},
  };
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
