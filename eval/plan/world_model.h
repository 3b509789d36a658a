// world_model.h — what the planners plan with: encode an observation, unroll candidate action sequences, and
// (optionally) backpropagate a cost through the unroll to the actions. Implemented by the trained predictor
// (predictor_model.h) and by the oracle (oracle_model.h: true dynamics, rendered and encoded).
// defines: WmFrame, WmDims, WorldModel, WmObjectiveGrad, wm_batch_cost, wm_grad_cost
//
// Embeddings are per frame: visual tokens (N, E) and a per-token proprio embedding of Pq floats
// ((N, Qe) for proprio = feature, (D) for proprio = token, the oracle's normalized proprio, or 0 for none) —
// exactly what EncPredWM.unroll feeds back from one predictor call to the next.
#pragma once
#include <cstdint>
#include <functional>
#include <span>
#include <string>
#include <vector>

#include "eval/plan/objective.h"
#include "model/matmul.h"
#include "eval/plan/planner.h"

namespace jwm {

struct WmFrame {
  std::vector<float> vis;   // (N, E)
  std::vector<float> prop;  // (Pq)
};

struct WmDims {
  int64_t N = 0, E = 0, Pq = 0;
  int64_t A = 0;           // model action dim = env action dim × frameskip
  int frameskip = 1;       // env actions per model action
  int64_t window = 1;      // W^p: frames the predictor sees per call
};

// d(cost)/d(outputs) of one candidate: vis (Lo, N·E), prop (Lo, Pq) → returns the cost, writes (+=) dvis, dprop.
using WmObjectiveGrad =
    std::function<double(const float* vis, const float* prop, int64_t Lo, float* dvis, float* dprop)>;

class WorldModel {
 public:
  virtual ~WorldModel() = default;
  virtual WmDims dims() const = 0;
  virtual std::string describe() const = 0;
  // One observation: rgb (h, w, 3) uint8, raw env proprio (Q). The proprio is normalized inside.
  virtual WmFrame encode(const uint8_t* rgb, int h, int w, std::span<const double> proprio) = 0;
  // The simulator state behind the observation last encoded; only the oracle uses it (true dynamics).
  virtual void observe_state(std::span<const double> state) {}
  // S candidates actions (S, L, A) (normalized model actions) from the context frame ctx. Writes the predicted
  // frames 1..L, or only frame L when last_only: vis (S, Lo, N, E), prop (S, Lo, Pq), Lo = last_only ? 1 : L.
  virtual void unroll(const WmFrame& ctx, const float* actions, int64_t S, int64_t L, bool last_only, float* vis,
                      float* prop) = 0;
  virtual bool has_gradient() const { return false; }
  // The matmul counters of the model's forward (FLOPs, calls), for the per-replan GFLOP/s; null if it has none.
  virtual const MatmulStats* matmul_stats() const { return nullptr; }
  // One candidate a (L, A): unroll, cost = obj(all L predicted frames), backpropagate through every predictor
  // call to the actions; grad (L, A) receives (+=) d cost / d a. Returns the cost.
  virtual double unroll_grad(const WmFrame& ctx, const float* a, int64_t L, const WmObjectiveGrad& obj, float* grad);
};

// The planners' cost callbacks for reaching `goal` from `ctx` under objective `o`.
PlanBatchCost wm_batch_cost(WorldModel& wm, const WmFrame& ctx, const WmFrame& goal, const ObjectiveConfig& o,
                            int64_t L);
PlanGradCost wm_grad_cost(WorldModel& wm, const WmFrame& ctx, const WmFrame& goal, const ObjectiveConfig& o, int64_t L);

}  // namespace jwm
