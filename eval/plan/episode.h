// episode.h — one planning episode on a simulated task: goal source, MPC loop, success and distance; the typed
// evaluation config with the paper's per-task defaults (the task table: eval/envs/registry.h).
// defines: EvalConfig, eval_config_defaults, eval_config_from_yaml, eval_config_to_json, eval_config_check,
//          eval_episode_seed, episode_run,
//          (EpisodeRecord and its JSON line: eval/plan/episode_record.h; GoalSource, eval_env_names,
//          eval_env_make: eval/envs/registry.h)
#pragma once
#include <yaml-cpp/yaml.h>

#include <cstdint>
#include <memory>
#include <nlohmann/json.hpp>
#include <string>
#include <vector>

#include "data/norm_stats.h"
#include "eval/envs/env.h"
#include "eval/envs/registry.h"
#include "eval/plan/episode_record.h"
#include "eval/plan/objective.h"
#include "eval/plan/planner.h"
#include "eval/plan/world_model.h"

namespace jwm {

class TrajectoryReader;

struct EvalConfig {
  std::string env = "wall";
  int64_t episodes = 96;
  uint64_t seed = 1;                 // meta.seed
  GoalSource goal_source = GoalSource::random_state;
  std::string goal_dataset;          // dset: trajectory dataset (.h5) of validation episodes
  int frameskip = 5;                 // f (a checkpoint's own frameskip overrides it)
  int goal_H = 6;                    // dset/expert goal: f·goal_H env steps ahead
  int max_steps = 30;                // M: env steps per episode
  int64_t horizon = 6;               // H: model actions per plan
  int64_t act_steps = 6;             // m: model actions executed per plan (num_act_stepped)
  int64_t window = 2;                // W^p: predictor context window
  PlannerConfig planner;             // N, K_e, J, σ0, ...
  ObjectiveConfig objective;         // L2, α = 0.1, last step
  int render_size = -1;              // observation size (-1: the env's native render size)
  double memory_mb = 2048;           // planning-activation budget per rank (candidate chunking)
  std::string video_dir;             // non-empty: one MP4 per episode (observation | goal) and a cost PNG
};

// The paper's planning hyperparameters for a task: its registry row's goal source and budget (TaskInfo) over
// the defaults above. Throws naming the task and the expected names for an unknown one.
EvalConfig eval_config_defaults(const std::string& env);
// The `eval:` section of a run config: `env` first picks the defaults, every other key overrides one.
// Unknown keys, wrong types and out-of-range values are errors naming `where` and the key.
EvalConfig eval_config_from_yaml(const YAML::Node& n, const std::string& where);
nlohmann::json eval_config_to_json(const EvalConfig& c);
void eval_config_check(const EvalConfig& c, const std::string& where);

// Episode seed from the global episode index only: the reference's ep_seed = (s² + ep·s) mod (2³²−2) with
// s = meta.seed, i.e. its rank-0 formula for every episode (the reference shifts s by rank, Q13).
uint32_t eval_episode_seed(uint64_t seed, int64_t episode);


// Runs global episode `episode`. goals: the goal dataset for GoalSource::dset (else null).
EpisodeRecord episode_run(const EvalConfig& c, WorldModel& wm, Env& env, const NormStats& stats, int64_t episode,
                          const TrajectoryReader* goals);

}  // namespace jwm
