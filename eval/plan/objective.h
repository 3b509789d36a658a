// objective.h — the planning objectives of the reference (planning/objectives.py): L2 or L1 distance of predicted
// visual tokens to the goal's, plus α × the same distance on the per-token proprio embedding; last step or sum.
// defines: ObjectiveKind, ObjectiveConfig, objective_kind_parse, objective_kind_name, objective_cost
#pragma once
#include <cstdint>
#include <string>

namespace jwm {

enum class ObjectiveKind { l2, l1 };
ObjectiveKind objective_kind_parse(const std::string& s);  // "L2" | "L1" (case-insensitive)
const char* objective_kind_name(ObjectiveKind k);          // "L2" | "L1"

struct ObjectiveConfig {
  ObjectiveKind kind = ObjectiveKind::l2;
  double alpha = 0.1;    // weight of the proprio term (JEPA-WM evals: 0.1; DROID: 0)
  bool sum_all = false;  // false: the last predicted frame only (sum_all_diffs = False in every config)
};

// Cost of one candidate's Lo predicted frames: vis (Lo, V) against goal_vis (V), prop (Lo, Pq) against goal_prop
// (Pq), V = N·E. Per frame c_t = mean_V d(vis_t − goal) + α·mean_Pq d(prop_t − goal_prop), d = (·)² (L2, an MSE
// with no square root) or |·| (L1). Returns c_{Lo−1} (sum_all = false) or Σ_t c_t over the Lo frames given.
// dvis (Lo, V) / dprop (Lo, Pq), when non-null, RECEIVE (+=) the gradient of the returned cost.
// Pq = 0 or α = 0 drops the proprio term. [ours] With sum_all the reference also adds the context frames'
// (action-independent) costs; we sum predicted frames only, which ranks candidates identically.
double objective_cost(const ObjectiveConfig& c, const float* vis, const float* prop, const float* goal_vis,
                      const float* goal_prop, int64_t Lo, int64_t V, int64_t Pq, float* dvis, float* dprop);

}  // namespace jwm
