// action_score.h — the DROID-style offline protocol (jepa-wms-code.md §4.10): plan from frame 0 of a validation
// clip to its frame 3 and compare the summed planned actions with the summed recorded ones.
// defines: ActionScoreConfig, ActionScoreEpisode, ActionScoreResult, action_score_defaults, action_errors,
//          action_score_from_error, action_score_run
#pragma once
#include <array>
#include <cstdint>
#include <string>
#include <vector>

#include "comm/comm.h"
#include "data/norm_stats.h"
#include "eval/plan/planner.h"
#include "eval/plan/world_model.h"

namespace jwm {

class TrajectoryReader;

struct ActionScoreConfig {
  int64_t episodes = 64;
  uint64_t seed = 1;
  int64_t horizon = 3;        // H: clip of H + 1 frames (4 frames at 4 fps), goal = frame H
  PlannerConfig planner;      // CEM, N 300, K 10, J 15, σ0 0.1, max_norms 0.1 (dims 0–5), 0.75 (gripper)
  ObjectiveConfig objective;  // L2, α = 0
};
ActionScoreConfig action_score_defaults();

// Δ_d = |Σ_t planned_t,d − Σ_t expert_t,d| over H steps of 7-d actions (raw units):
// {xyz = Σ_{d<3} Δ_d, orientation = Σ_{3≤d<6} Δ_d, closure = Δ_6, total = their sum}.
std::array<double, 4> action_errors(const float* planned, const float* expert, int64_t H);
// Action Score = max(0, 800·(0.1 − mean xyz error)).
double action_score_from_error(double mean_err_xyz);

struct ActionScoreEpisode {
  int64_t episode = 0, traj = 0, start = 0;
  std::array<double, 4> err{};  // xyz, orientation, closure, total
};
struct ActionScoreResult {
  std::vector<ActionScoreEpisode> episodes;  // sorted by episode
  double mean_err_xyz = 0, mean_err_orientation = 0, mean_err_closure = 0, mean_err_total = 0;
  double score = 0;
};

// Episodes spread over ranks by index (e ≡ rank mod size); clip choice from (seed, e) only, so results do not
// depend on the rank count. val: a DROID-layout trajectory dataset (jwm import-droid: 4 fps, 7-d pose proprio,
// pose-difference actions, never normalized). The planner works in the model's normalized action units
// (WorldModel::unroll); the planned actions are denormalized, a·σ + μ with the checkpoint's stats (7 action dims;
// identity for a DROID-trained model, as in the reference), before they are compared with the recorded raw
// actions of the clip's steps start .. start + H − 1. Rank 0 writes <out_dir>/action_score.csv when out_dir is
// non-empty.
ActionScoreResult action_score_run(Comm& comm, WorldModel& wm, const NormStats& stats, const TrajectoryReader& val,
                                   const ActionScoreConfig& c, const std::string& out_dir);

}  // namespace jwm
