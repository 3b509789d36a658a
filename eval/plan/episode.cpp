// episode.cpp — goal sources, the MPC loop and the evaluation config (docs/planning.md "Episodes").
#include "eval/plan/episode.h"

#include <fmt/format.h>
#include <fmt/ranges.h>

#include <algorithm>
#include <chrono>
#include <cmath>
#include <filesystem>
#include <opencv2/imgcodecs.hpp>
#include <opencv2/imgproc.hpp>
#include <opencv2/videoio.hpp>
#include <set>

#include "base/file_atomic.h"
#include "base/rng.h"
#include "data/trajectory.h"
#include "model/config.h"
#include "model/config_fields.h"
#include "base/check.h"

namespace jwm {

namespace {
const char* goal_source_name(GoalSource g) {
  return g == GoalSource::random_state ? "random_state" : g == GoalSource::dset ? "dset" : "expert";
}
}  // namespace

namespace {
void check_env_name(const std::string& env, const std::string& where) {
  const auto names = eval_env_names();
  JWM_CHECK(std::find(names.begin(), names.end(), env) != names.end(), "{}: key 'env' = '{}': expected one of {}",
            where, env, fmt::join(names, ", "));
}
}  // namespace

EvalConfig eval_config_defaults(const std::string& env) {
  check_env_name(env, "eval config");
  const TaskInfo& t = task_info(env);
  EvalConfig c;
  c.env = env;
  c.goal_source = t.goal_source;
  c.episodes = t.budget.episodes, c.max_steps = t.budget.max_steps, c.act_steps = t.budget.act_steps;
  c.planner.iterations = t.budget.planner_iterations;
  return c;
}

void eval_config_check(const EvalConfig& c, const std::string& where) {
  check_env_name(c.env, where);
  // Upper bounds: sizes are multiplied into buffer lengths; far beyond any real run, far from overflow.
  JWM_CHECK(c.episodes >= 1 && c.episodes <= 10000000, "{}: episodes = {}: expected 1..10^7", where, c.episodes);
  JWM_CHECK(c.frameskip >= 1 && c.frameskip <= 1000, "{}: frameskip = {}: expected 1..1000", where, c.frameskip);
  JWM_CHECK(c.goal_H >= 1 && c.goal_H <= 1000000, "{}: goal_H = {}: expected 1..10^6", where, c.goal_H);
  JWM_CHECK(c.max_steps >= 1 && c.max_steps <= 10000000, "{}: max_steps = {}: expected 1..10^7", where, c.max_steps);
  JWM_CHECK(c.horizon >= 1 && c.horizon <= 4096, "{}: horizon = {}: expected 1..4096", where, c.horizon);
  JWM_CHECK(c.act_steps >= 1 && c.act_steps <= c.horizon, "{}: act_steps = {}: expected 1..horizon ({})", where,
            c.act_steps, c.horizon);
  JWM_CHECK(c.window >= 1 && c.window <= 4096, "{}: window = {}: expected 1..4096", where, c.window);
  JWM_CHECK(std::isfinite(c.memory_mb) && c.memory_mb > 0 && c.memory_mb <= 1e8, "{}: memory_mb = {}: expected (0, 1e8]",
            where, c.memory_mb);
  JWM_CHECK(std::isfinite(c.objective.alpha) && c.objective.alpha >= 0, "{}: alpha = {}: expected finite >= 0", where,
            c.objective.alpha);
  JWM_CHECK(c.render_size == -1 || (c.render_size >= 8 && c.render_size <= 2048),
            "{}: render_size = {}: expected -1 (native) or 8..2048", where, c.render_size);
  if (c.goal_source == GoalSource::dset)
    JWM_CHECK(!c.goal_dataset.empty(), "{}: goal_source dset needs key 'goal_dataset' (a trajectory .h5)", where);
  if (c.goal_source == GoalSource::expert) {
    // only a task whose row has the expert (its default goal source) may use it: the others' Env has none
    std::vector<std::string> with_expert;
    for (const std::string& name : eval_env_names())
      if (task_info(name).goal_source == GoalSource::expert) with_expert.push_back(name);
    JWM_CHECK(task_info(c.env).goal_source == GoalSource::expert,
              "{}: goal_source expert exists for the tasks with a scripted expert only ({}), not '{}'", where,
              fmt::join(with_expert, ", "), c.env);
  }
  planner_config_check(c.planner, where + ": planner");
}

namespace {
// The eval section's schema (docs/planning.md): one row per key but `env`, which picks the defaults the other
// keys override (eval_config_from_yaml reads it first). betas: adam_betas, two values (checked after reading).
std::vector<ConfigField> eval_fields(EvalConfig& c, std::vector<double>& betas) {
  PlannerConfig& p = c.planner;
  auto init_name = [](bool zeros) { return zeros ? "zeros" : "randn"; };
  return {{"", "env", &c.env},
          {"", "episodes", &c.episodes},
          {"", "seed", &c.seed},
          {"", "goal_source",
           config_choice(&c.goal_source, {GoalSource::random_state, GoalSource::dset, GoalSource::expert},
                         goal_source_name)},
          {"", "goal_dataset", &c.goal_dataset},
          {"", "frameskip", &c.frameskip},
          {"", "goal_H", &c.goal_H},
          {"", "max_steps", &c.max_steps},
          {"", "horizon", &c.horizon},
          {"", "act_steps", &c.act_steps},
          {"", "window", &c.window},
          {"", "planner",
           config_choice(&p.kind, {PlannerKind::cem, PlannerKind::cmaes, PlannerKind::gd, PlannerKind::adam},
                         planner_kind_name)},
          {"", "samples", &p.samples},
          {"", "elites", &p.elites},
          {"", "iterations", &p.iterations},
          {"", "var_scale", &p.var_scale},
          {"", "momentum_mu", &p.momentum_mu},
          {"", "momentum_sigma", &p.momentum_sigma},
          {"", "max_norms", &p.max_norms},
          {"", "gd_iterations", &p.gd_iterations},
          {"", "lr", &p.lr},
          {"", "action_noise", &p.action_noise},
          {"", "init", config_choice(&p.init_zeros, {false, true}, init_name)},
          {"", "adam_betas", &betas},
          {"", "adam_eps", &p.adam_eps},
          {"", "adam_reference_quirk", &p.adam_reference_quirk},
          {"", "objective",
           config_choice(&c.objective.kind, {ObjectiveKind::l2, ObjectiveKind::l1}, objective_kind_name, true)},
          {"", "alpha", &c.objective.alpha},
          {"", "sum_all", &c.objective.sum_all},
          {"", "render_size", &c.render_size},
          // budgets and side outputs: they do not change the results, so they are not part of the record
          {"", "memory_mb", &c.memory_mb, false},
          {"", "video_dir", &c.video_dir, false}};
}
}  // namespace

EvalConfig eval_config_from_yaml(const YAML::Node& n, const std::string& where) {
  JWM_CHECK(n && n.IsMap(), "{}: expected a mapping of eval keys", where);
  EvalConfig c;
  std::vector<double> betas;
  {  // env first: it picks the defaults
    EvalConfig e;
    const auto fs = eval_fields(e, betas);
    for (const auto& kv : n)
      if (config_key(kv.first, where) == "env") config_field_set(fs[0], kv.second, where);
    c = eval_config_defaults(e.env);
  }
  betas = {c.planner.adam_beta1, c.planner.adam_beta2};
  config_fields_read(eval_fields(c, betas), n, "", where, {"env"});
  JWM_CHECK(betas.size() == 2, "{}: key 'adam_betas': expected two values, got {}", where, betas.size());
  c.planner.adam_beta1 = betas[0], c.planner.adam_beta2 = betas[1];
  eval_config_check(c, where);
  return c;
}

nlohmann::json eval_config_to_json(const EvalConfig& cc) {
  EvalConfig c = cc;
  std::vector<double> betas{c.planner.adam_beta1, c.planner.adam_beta2};
  return config_fields_to_json(eval_fields(c, betas));
}

uint32_t eval_episode_seed(uint64_t seed, int64_t episode) {
  const unsigned __int128 s = seed, m = 4294967294u;  // 2³² − 2
  return uint32_t((s * s + (unsigned __int128)(uint64_t)episode * s) % m);
}

namespace {

struct Obs {
  std::vector<uint8_t> rgb;  // (R, R, 3)
  std::vector<double> proprio, state;
};

Obs observe(Env& env, int R) {
  Obs o;
  o.rgb.resize(std::size_t(R) * R * 3);
  env.render(o.rgb.data(), R, R);
  o.proprio = env.proprio();
  o.state = env.state();
  return o;
}

// Sets env to the episode's initial state and returns the goal observation (GoalSource rules, jepa-wms-code.md §4.2).
Obs episode_set_goal(const EvalConfig& c, Env& env, uint32_t ep_seed, const TrajectoryReader* goals, int R) {
  switch (c.goal_source) {
    case GoalSource::random_state: {
      env.reset(ep_seed);
      const EpisodeInit ig = env.sample_init_goal(ep_seed);
      env.set_state(ig.goal_state);
      Obs g = observe(env, R);
      env.set_state(ig.init_state);
      return g;
    }
    case GoalSource::dset: {
      JWM_CHECK(goals, "goal_source dset: no goal dataset opened");
      const int64_t need = int64_t(c.frameskip) * c.goal_H + 1;
      std::vector<int64_t> ok;
      for (int64_t i = 0; i < goals->n_episodes(); ++i)
        if (goals->episode_length(i) >= need) ok.push_back(i);
      JWM_CHECK(!ok.empty(), "{}: no episode has the {} frames a goal segment needs (frameskip {} x goal_H {} + 1)",
                c.goal_dataset, need, c.frameskip, c.goal_H);
      uint64_t st = rng_key(ep_seed, 0x44534554);  // "DSET"
      const int64_t ep = ok[std::size_t(rng_uniform_below(st, ok.size()))];
      const Episode e = goals->read_episode(ep, false);
      const int64_t off = int64_t(rng_uniform_below(st, uint64_t(e.T - need + 1)));
      const int S = env.spec().state_dim, A = env.spec().action_dim;
      JWM_CHECK(int64_t(e.state.size()) == e.T * S && int64_t(e.actions.size()) == e.T * A,
                "{}: episode {} has state/action widths that do not match env {}", c.goal_dataset, ep, c.env);
      const std::vector<double> s0(e.state.begin() + off * S, e.state.begin() + (off + 1) * S);
      env.set_state(s0);
      const std::vector<double> init = env.state();
      for (int64_t t = off; t < off + need - 1; ++t) {
        const std::vector<double> a(e.actions.begin() + t * A, e.actions.begin() + (t + 1) * A);
        env.step(a);
      }
      Obs g = observe(env, R);
      env.set_state(init);
      return g;
    }
    case GoalSource::expert: {
      const EpisodeInit ig = env.sample_init_goal(ep_seed);
      env.set_state(ig.init_state);
      for (int t = 0; t < c.max_steps; ++t) env.step(env.expert_act(ig.goal_state));
      Obs g = observe(env, R);
      env.set_state(ig.init_state);
      return g;
    }
  }
  JWM_FAIL("unknown goal source");
}

// The episode video: every panel at least kVideoScale× and kVideoMinPanel px wide, label strips of kVideoStrip px
// (even sizes: MPEG-4 needs them), kVideoFps frames per second — a 30-step Wall episode plays for 3 s.
constexpr int kVideoScale = 4, kVideoMinPanel = 256, kVideoStrip = 24;
constexpr double kVideoFps = 10;

void write_cost_png(const std::string& path, const std::vector<std::vector<double>>& costs) {
  const int W = 480, H = 320, m = 30;
  cv::Mat img(H, W, CV_8UC3, cv::Scalar(255, 255, 255));
  double lo = INFINITY, hi = -INFINITY;
  size_t n = 1;
  for (const auto& c : costs)
    for (double v : c)
      if (std::isfinite(v) && v > 0) lo = std::min(lo, std::log10(v)), hi = std::max(hi, std::log10(v)), n = std::max(n, c.size());
  if (!(hi > lo)) hi = lo + 1;
  cv::rectangle(img, {m, m / 2}, {W - m / 2, H - m}, cv::Scalar(0, 0, 0));
  for (size_t r = 0; r < costs.size(); ++r) {
    const cv::Scalar col(200 * (r % 3 == 0), 120 * (r % 3 == 1), 220 * (r % 3 == 2));
    for (size_t i = 1; i < costs[r].size(); ++i) {
      auto pt = [&](size_t k) {
        const double v = std::log10(std::max(costs[r][k], 1e-30));
        return cv::Point(m + int(double(k) / double(std::max<size_t>(n - 1, 1)) * (W - 1.5 * m)),
                         H - m - int((v - lo) / (hi - lo) * (H - 1.5 * m)));
      };
      cv::line(img, pt(i - 1), pt(i), col, 2);
    }
  }
  cv::putText(img, fmt::format("log10 cost {:.2f}..{:.2f} vs iteration", lo, hi), {m, H - 8}, cv::FONT_HERSHEY_SIMPLEX,
              0.45, cv::Scalar(0, 0, 0));
  JWM_CHECK(cv::imwrite(path, img), "{}: cannot write PNG", path);
}

}  // namespace

EpisodeRecord episode_run(const EvalConfig& c, WorldModel& wm, Env& env, const NormStats& stats, int64_t episode,
                          const TrajectoryReader* goals) {
  using clk = std::chrono::steady_clock;
  const auto t_ep = clk::now();
  const WmDims d = wm.dims();
  const int Ae = env.spec().action_dim;
  JWM_CHECK(d.A == int64_t(Ae) * c.frameskip, "episode: model action dim {} != env action dim {} x frameskip {}", d.A,
            Ae, c.frameskip);
  JWM_CHECK(int(stats.action_mean.size()) == Ae, "episode: normalization has {} action dims, env {} has {}",
            stats.action_mean.size(), c.env, Ae);
  const int R = c.render_size > 0 ? c.render_size : env.spec().render_size;
  EpisodeRecord rec;
  rec.episode = episode;
  rec.seed = eval_episode_seed(c.seed, episode);
  const Obs goal = episode_set_goal(c, env, rec.seed, goals, R);
  rec.goal_state = goal.state;
  rec.init_state = env.state();
  const WmFrame goal_z = wm.encode(goal.rgb.data(), R, R, goal.proprio);

  const bool video = !c.video_dir.empty();
  cv::VideoWriter vw;
  std::filesystem::path mp4, mp4_tmp;
  // Σ Δ² with one fused multiply-add per term: what the compiler contracted the loop to (-march=native) when the
  // coordinate count was a switch on the task name; written out, the records no longer depend on that choice.
  const int dist_dims = task_info(c.env).dist_dims;
  auto goal_dist = [&](const std::vector<double>& s) {
    double dd = 0;
    for (int k = 0; k < dist_dims; ++k) {
      const double e = s[std::size_t(k)] - goal.state[std::size_t(k)];
      dd = std::fma(e, e, dd);
    }
    return std::sqrt(dd);
  };
  // The video a person can watch (docs/planning.md "Pictures"): observation | goal, each upscaled kVideoScale×
  // nearest-neighbour (no blur: the pixels the model saw), a header naming the halves and a footer with the
  // step, the distance to the goal and the plan being executed; one frame per env step at kVideoFps.
  const int scale = std::max(kVideoScale, (kVideoMinPanel + R - 1) / R), P = R * scale;
  const int vw_w = 2 * P, vw_h = P + 2 * kVideoStrip;
  auto video_frame = [&](const Obs& o, int64_t step, const std::string& plan) {
    cv::Mat both(R, 2 * R, CV_8UC3);
    cv::Mat l(R, R, CV_8UC3, const_cast<uint8_t*>(o.rgb.data())), r(R, R, CV_8UC3, const_cast<uint8_t*>(goal.rgb.data()));
    l.copyTo(both(cv::Rect(0, 0, R, R)));
    r.copyTo(both(cv::Rect(R, 0, R, R)));
    cv::cvtColor(both, both, cv::COLOR_RGB2BGR);
    cv::Mat frame(vw_h, vw_w, CV_8UC3, cv::Scalar(255, 255, 255)), big;
    cv::resize(both, big, {vw_w, P}, 0, 0, cv::INTER_NEAREST);
    big.copyTo(frame(cv::Rect(0, kVideoStrip, vw_w, P)));
    cv::line(frame, {P, kVideoStrip}, {P, kVideoStrip + P - 1}, cv::Scalar(255, 255, 255), 2);
    auto put = [&](const std::string& t, int x, int y, cv::Scalar col) {
      cv::putText(frame, t, {x, y}, cv::FONT_HERSHEY_SIMPLEX, 0.5, col, 1, cv::LINE_AA);
    };
    const cv::Scalar ink(0, 0, 0), green(0, 140, 0);
    put("observation", 8, kVideoStrip - 8, ink);
    put("goal", P + 8, kVideoStrip - 8, ink);
    const bool reached = env.success(goal.state);
    put(fmt::format("step {}/{}  distance to goal {:.2f}{}", step, c.max_steps, goal_dist(o.state),
                    reached ? "  (success)" : ""),
        8, vw_h - 8, reached ? green : ink);
    int base = 0;
    const cv::Size ts = cv::getTextSize(plan, cv::FONT_HERSHEY_SIMPLEX, 0.5, 1, &base);
    put(plan, vw_w - ts.width - 8, vw_h - 8, ink);
    vw.write(frame);
  };
  if (video) {
    std::filesystem::create_directories(c.video_dir);
    mp4 = std::filesystem::path(c.video_dir) / fmt::format("episode_{:06d}.mp4", episode);
    mp4_tmp = mp4.string() + ".partial.mp4";  // (OpenCV picks the container from the extension)
    vw.open(mp4_tmp.string(), cv::VideoWriter::fourcc('m', 'p', '4', 'v'), kVideoFps, cv::Size(vw_w, vw_h));
    JWM_CHECK(vw.isOpened(), "{}: OpenCV cannot open an mp4v video writer", mp4_tmp.string());
  }

  int64_t steps_left = c.max_steps, replan = 0;
  std::vector<double> a(static_cast<std::size_t>(Ae));
  while (steps_left > 0) {
    // plan_steps_left = max((steps_left + 1)·action_skip // frameskip, 1) (unroll_agent, action_skip = 1)
    const int64_t plan_left = std::max<int64_t>((steps_left + 1) / c.frameskip, 1);
    const int64_t L = std::min(c.horizon, plan_left);
    const Obs o = observe(env, R);
    if (video && replan == 0) video_frame(o, 0, "start");  // later replans observe the last step's frame
    const WmFrame z = wm.encode(o.rgb.data(), R, R, o.proprio);
    wm.observe_state(o.state);
    const uint64_t pseed = rng_key(rec.seed, uint64_t(replan), 0x504c414e);  // "PLAN"
    const auto t0 = clk::now();
    PlanBatchCost bc = wm_batch_cost(wm, z, goal_z, c.objective, L);
    PlanGradCost gc;
    if (wm.has_gradient()) gc = wm_grad_cost(wm, z, goal_z, c.objective, L);
    const PlanResult pr = plan_run(c.planner, L, d.A, bc, gc, pseed);
    rec.plan_seconds += std::chrono::duration<double>(clk::now() - t0).count();
    rec.costs.push_back(pr.cost_per_iter);
    // execute the first m model actions: "(t (f d)) → ((t f) d)", denormalize a·σ + μ, one env step each
    const int64_t m = std::min(c.act_steps, L);
    for (int64_t t = 0; t < m && steps_left > 0; ++t)
      for (int k = 0; k < c.frameskip && steps_left > 0; ++k) {
        const float* src = pr.actions.data() + t * d.A + int64_t(k) * Ae;
        for (int j = 0; j < Ae; ++j) a[std::size_t(j)] = double(src[j]) * stats.action_std[j] + stats.action_mean[j];
        env.step(a);
        --steps_left;
        if (video) video_frame(observe(env, R), c.max_steps - steps_left, fmt::format("plan {}", replan + 1));
      }
    ++replan;
  }
  const Obs fin = observe(env, R);
  if (video) {
    vw.release();
    file_publish(mp4_tmp.string(), mp4.string());
    write_cost_png((std::filesystem::path(c.video_dir) / fmt::format("episode_{:06d}_cost.png", episode)).string(),
                   rec.costs);
  }
  rec.final_state = fin.state;
  rec.success = env.success(goal.state);
  rec.final_dist = goal_dist(fin.state);
  rec.episode_seconds = std::chrono::duration<double>(clk::now() - t_ep).count();
  return rec;
}

}  // namespace jwm
