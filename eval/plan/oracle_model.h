// oracle_model.h — the oracle "world model": true simulator dynamics, rendered and encoded by a frozen encoder,
// standing in for the predictor. It checks planners, objectives and the episode loop independently of training
// (tests/eval/plan/test_oracle.cpp: CEM at the paper Wall budget).
// defines: oracle_model_make
#pragma once
#include <memory>
#include <string>

#include "data/norm_stats.h"
#include "eval/plan/world_model.h"
#include "model/encoder.h"

namespace jwm {

// env_name: eval_env_names(); stats: the action/proprio normalization the planner's actions are in; the
// proprio embedding is the normalized proprio (Pq = Q). render_size ≤ 0: the env's native size.
std::unique_ptr<WorldModel> oracle_model_make(const std::string& env_name, std::unique_ptr<FrameEncoder> encoder,
                                              const NormStats& stats, int frameskip, int render_size);

}  // namespace jwm
