// world_model.cpp — the planners' cost callbacks over a WorldModel.
#include "eval/plan/world_model.h"

#include <memory>

#include "base/check.h"

namespace jwm {

double WorldModel::unroll_grad(const WmFrame&, const float*, int64_t, const WmObjectiveGrad&, float*) {
  JWM_FAIL("world model {} has no gradient path (plan with cem or cmaes)", describe());
}

PlanBatchCost wm_batch_cost(WorldModel& wm, const WmFrame& ctx, const WmFrame& goal, const ObjectiveConfig& o,
                            int64_t L) {
  const WmDims d = wm.dims();
  const int64_t V = d.N * d.E, Lo = o.sum_all ? L : 1;
  // buffers live in the callback so a replan's iterations reuse them
  auto vis = std::make_shared<std::vector<float>>();
  auto prop = std::make_shared<std::vector<float>>();
  return [&wm, &ctx, &goal, o, L, V, Lo, d, vis, prop](const float* a, int64_t S, float* cost) {
    vis->resize(std::size_t(S * Lo * V));
    prop->resize(std::size_t(S * Lo * std::max<int64_t>(d.Pq, 1)));
    wm.unroll(ctx, a, S, L, !o.sum_all, vis->data(), prop->data());
#pragma omp parallel for schedule(static)
    for (int64_t s = 0; s < S; ++s)
      cost[s] = float(objective_cost(o, vis->data() + s * Lo * V, prop->data() + s * Lo * d.Pq, goal.vis.data(),
                                     goal.prop.data(), Lo, V, d.Pq, nullptr, nullptr));
  };
}

PlanGradCost wm_grad_cost(WorldModel& wm, const WmFrame& ctx, const WmFrame& goal, const ObjectiveConfig& o,
                          int64_t L) {
  const WmDims d = wm.dims();
  const int64_t V = d.N * d.E;
  return [&wm, &ctx, &goal, o, L, V, d](const float* a, float* grad) {
    WmObjectiveGrad obj = [&](const float* vis, const float* prop, int64_t Lo, float* dvis, float* dprop) {
      // the last frame only (or all): objective_cost indexes from the end
      return objective_cost(o, vis, prop, goal.vis.data(), goal.prop.data(), Lo, V, d.Pq, dvis, dprop);
    };
    return wm.unroll_grad(ctx, a, L, obj, grad);
  };
}

}  // namespace jwm
