// action_score.cpp — the DROID-style offline action score.
#include "eval/plan/action_score.h"

#include <fmt/format.h>

#include <algorithm>
#include <cmath>
#include <filesystem>

#include "base/file_atomic.h"
#include "base/rng.h"
#include "data/trajectory.h"
#include "base/check.h"

namespace jwm {

ActionScoreConfig action_score_defaults() {
  ActionScoreConfig c;
  c.planner.kind = PlannerKind::cem;
  c.planner.samples = 300, c.planner.elites = 10, c.planner.iterations = 15, c.planner.var_scale = 0.1;
  c.planner.max_norms = {0.1, 0.1, 0.1, 0.1, 0.1, 0.1, 0.75};
  c.objective.alpha = 0;
  return c;
}

std::array<double, 4> action_errors(const float* planned, const float* expert, int64_t H) {
  std::array<double, 7> delta{};
  for (int d = 0; d < 7; ++d) {
    double sp = 0, se = 0;
    for (int64_t t = 0; t < H; ++t) sp += planned[t * 7 + d], se += expert[t * 7 + d];
    delta[std::size_t(d)] = std::fabs(sp - se);
  }
  const double xyz = delta[0] + delta[1] + delta[2], rot = delta[3] + delta[4] + delta[5], g = delta[6];
  return {xyz, rot, g, xyz + rot + g};
}

double action_score_from_error(double mean_err_xyz) { return std::max(0.0, 800.0 * (0.1 - mean_err_xyz)); }

ActionScoreResult action_score_run(Comm& comm, WorldModel& wm, const NormStats& stats, const TrajectoryReader& val,
                                   const ActionScoreConfig& c, const std::string& out_dir) {
  planner_config_check(c.planner, "action score: planner");
  const WmDims d = wm.dims();
  const auto& info = val.info();
  JWM_CHECK(info.action_dim == 7 && info.proprio_dim == 7,
            "action score: dataset has action dim {} / proprio dim {}: expected a DROID-layout dataset (7 / 7)",
            info.action_dim, info.proprio_dim);
  JWM_CHECK(d.A == 7 && d.frameskip == 1, "action score: model action dim {} (frameskip {}): expected 7 (frameskip 1)",
            d.A, d.frameskip);
  JWM_CHECK(stats.action_mean.size() == 7 && stats.action_std.size() == 7,
            "action score: normalization has {} / {} action dims: expected 7", stats.action_mean.size(),
            stats.action_std.size());
  const int64_t need = c.horizon + 1;
  std::vector<int64_t> ok;
  for (int64_t i = 0; i < val.n_episodes(); ++i)
    if (val.episode_length(i) >= need) ok.push_back(i);
  JWM_CHECK(!ok.empty(), "action score: no episode has {} frames", need);
  const int H = info.height, W = info.width;
  std::vector<double> mine;  // (episode, traj, start, 4 errors) flattened
  for (int64_t e = comm.rank(); e < c.episodes; e += comm.size()) {
    uint64_t st = rng_key(c.seed, uint64_t(e), 0x44524f4944);  // "DROID"
    const int64_t traj = ok[std::size_t(rng_uniform_below(st, ok.size()))];
    const Episode ep = val.read_episode(traj, true);
    const int64_t s0 = int64_t(rng_uniform_below(st, uint64_t(ep.T - need + 1)));
    const std::size_t px = std::size_t(H) * W * 3;
    auto proprio = [&](int64_t t) { return std::vector<double>(ep.proprio.begin() + t * 7, ep.proprio.begin() + t * 7 + 7); };
    const WmFrame z0 = wm.encode(ep.frames.data() + std::size_t(s0) * px, H, W, proprio(s0));
    const WmFrame zg = wm.encode(ep.frames.data() + std::size_t(s0 + c.horizon) * px, H, W, proprio(s0 + c.horizon));
    PlanGradCost gc;
    if (wm.has_gradient()) gc = wm_grad_cost(wm, z0, zg, c.objective, c.horizon);
    const PlanResult pr =
        plan_run(c.planner, c.horizon, 7, wm_batch_cost(wm, z0, zg, c.objective, c.horizon), gc, rng_key(c.seed, uint64_t(e)));
    std::vector<float> planned(pr.actions);  // (H, 7): model units → raw
    for (std::size_t k = 0; k < planned.size(); ++k) planned[k] = planned[k] * stats.action_std[k % 7] + stats.action_mean[k % 7];
    const auto err = action_errors(planned.data(), ep.actions.data() + s0 * 7, c.horizon);
    mine.insert(mine.end(), {double(e), double(traj), double(s0), err[0], err[1], err[2], err[3]});
  }
  std::string blob(reinterpret_cast<const char*>(mine.data()), mine.size() * sizeof(double));
  ActionScoreResult r;
  for (const std::string& b : comm.allgather(blob)) {
    const double* v = reinterpret_cast<const double*>(b.data());
    for (std::size_t i = 0; i + 7 <= b.size() / sizeof(double); i += 7)
      r.episodes.push_back({int64_t(v[i]), int64_t(v[i + 1]), int64_t(v[i + 2]), {v[i + 3], v[i + 4], v[i + 5], v[i + 6]}});
  }
  std::sort(r.episodes.begin(), r.episodes.end(), [](auto& a, auto& b) { return a.episode < b.episode; });
  for (const auto& e : r.episodes) {
    r.mean_err_xyz += e.err[0], r.mean_err_orientation += e.err[1], r.mean_err_closure += e.err[2];
    r.mean_err_total += e.err[3];
  }
  const double n = double(std::max<std::size_t>(r.episodes.size(), 1));
  r.mean_err_xyz /= n, r.mean_err_orientation /= n, r.mean_err_closure /= n, r.mean_err_total /= n;
  r.score = action_score_from_error(r.mean_err_xyz);
  if (comm.is_root() && !out_dir.empty()) {
    std::filesystem::create_directories(out_dir);
    std::string t = "episode,traj,start,ep_end_dist_xyz,ep_end_dist_orientation,ep_end_dist_closure,ep_end_dist\n";
    for (const auto& e : r.episodes)
      t += fmt::format("{},{},{},{:.6f},{:.6f},{:.6f},{:.6f}\n", e.episode, e.traj, e.start, e.err[0], e.err[1], e.err[2], e.err[3]);
    t += fmt::format("# mean xyz {:.6f}, orientation {:.6f}, closure {:.6f}, total {:.6f}; action score {:.3f}\n",
                     r.mean_err_xyz, r.mean_err_orientation, r.mean_err_closure, r.mean_err_total, r.score);
    file_write_atomic((std::filesystem::path(out_dir) / "action_score.csv").string(), t);
  }
  return r;
}

}  // namespace jwm
