// planner.h — action-sequence optimizers of the MPC loop: CEM (the reference's CEMPlanner), diagonal CMA-ES
// (stand-in for the reference's Nevergrad NGOpt), gradient descent and Adam through the unroll.
// defines: PlannerKind, PlannerConfig, PlanResult, PlanBatchCost, PlanGradCost, planner_kind_parse,
//          planner_kind_name, plan_cem, plan_cmaes, plan_gradient, plan_run, planner_config_check
//
// All planners work in normalized model-action units (docs/planning.md). A candidate is an (L, A) sequence,
// L = plan length, A = model action dim; batches are (S, L, A), candidate-major. Every planner is deterministic
// in its seed and never reads global RNG state: Gaussian draws are base/rng.h's rng_normal on a stream keyed
// by (seed, planner).
#pragma once
#include <cstdint>
#include <functional>
#include <string>
#include <vector>

namespace jwm {

enum class PlannerKind { cem, cmaes, gd, adam };
PlannerKind planner_kind_parse(const std::string& s);  // "cem" | "cmaes" | "gd" | "adam"
const char* planner_kind_name(PlannerKind k);

struct PlannerConfig {
  PlannerKind kind = PlannerKind::cem;
  // sampling planners (paper simulated-task defaults)
  int64_t samples = 300;      // N: candidates per iteration (CMA-ES: population)
  int64_t elites = 10;        // K_e (CEM)
  int64_t iterations = 30;    // J (CEM, CMA-ES generations; CMA-ES budget = N·J)
  double var_scale = 1.0;     // σ0
  double momentum_mu = 0.0;   // CEM: μ ← (1−β_μ)·μ_elite + β_μ·μ
  double momentum_sigma = 0.0;
  // per model-action dim clip bound (A); empty = no clipping. The reference's max_norms per dim group.
  std::vector<double> max_norms;
  // gradient planners (reference GradientDescentPlanner / AdamPlanner)
  int64_t gd_iterations = 500;
  double lr = 1.0;
  double action_noise = 0.003;  // N(0, σ²) added after every update
  bool init_zeros = false;      // false: randn·var_scale (sample_type randn)
  double adam_beta1 = 0.9, adam_beta2 = 0.995, adam_eps = 1e-8;
  // The reference's AdamPlanner builds torch.optim.Adam but never calls step(): its update is the GD update.
  // true reproduces that ("adam" ≡ "gd"); false (default) is a real Adam step.
  bool adam_reference_quirk = false;
};

// Validates ranges (positive counts, elites ≤ samples, finite positive scales); throws naming the key.
void planner_config_check(const PlannerConfig& c, const std::string& where);

// cost (S) of candidates actions (S, L, A).
using PlanBatchCost = std::function<void(const float* actions, int64_t S, float* cost)>;
// Returns the cost of one candidate a (L, A) and writes its gradient grad (L, A).
using PlanGradCost = std::function<double(const float* a, float* grad)>;

struct PlanResult {
  std::vector<float> actions;         // (L, A): CEM/CMA-ES mean, GD/Adam final iterate
  std::vector<double> cost_per_iter;  // (iterations): lowest candidate cost of each iteration (GD: the cost)
  int64_t evaluations = 0;            // candidate sequences costed
};

PlanResult plan_cem(const PlannerConfig& c, int64_t L, int64_t A, const PlanBatchCost& cost, uint64_t seed);
PlanResult plan_cmaes(const PlannerConfig& c, int64_t L, int64_t A, const PlanBatchCost& cost, uint64_t seed);
PlanResult plan_gradient(const PlannerConfig& c, int64_t L, int64_t A, const PlanGradCost& cost, uint64_t seed);
// Dispatch on c.kind; grad may be empty for cem/cmaes.
PlanResult plan_run(const PlannerConfig& c, int64_t L, int64_t A, const PlanBatchCost& batch, const PlanGradCost& grad,
                    uint64_t seed);

}  // namespace jwm
