// landscape.cpp — the Wall energy landscape: lattice, costs, CSV, PNG and `jwm landscape`.
#include "eval/plan/landscape.h"

#include <fmt/format.h>

#include <algorithm>
#include <cmath>
#include <filesystem>
#include <nlohmann/json.hpp>
#include <opencv2/imgcodecs.hpp>
#include <opencv2/imgproc.hpp>

#include "base/check.h"
#include "base/cli_checks.h"
#include "base/file_atomic.h"
#include "base/file_identity.h"
#include "base/rank_stats.h"
#include "eval/plan/checkpoint_eval.h"
#include "eval/plan/episode.h"
#include "eval/plan/oracle_model.h"
#include "eval/plan/plan_cli.h"
#include "model/encoder_pyramid.h"

namespace jwm {

namespace {
void check_free(WallPos p, const char* what) {
  JWM_CHECK(std::isfinite(p.x) && std::isfinite(p.y) && !wall_in_solid(p.x, p.y),
            "{} ({}, {}): expected a free Wall position, x and y in ({}, {}) and not in the wall x in ({}, {}) outside "
            "the door y in [{}, {}]",
            what, p.x, p.y, kWallBorderLo, kWallBorderHi, kWallLeftFace, kWallRightFace, kWallDoorLo, kWallDoorHi);
}
}  // namespace

Landscape landscape_lattice(double step, WallPos goal) {
  JWM_CHECK(std::isfinite(step) && step >= 0.25 && step <= 8,
            "landscape: step {}: expected a lattice step in [0.25, 8] px", step);
  check_free(goal, "landscape: goal");
  Landscape L;
  L.goal = goal;
  // by index, not by accumulating step: the same lattice on every machine
  for (int64_t i = 0;; ++i) {
    const double v = kWallBorderLo + 1 + double(i) * step;
    if (v >= kWallBorderHi) break;
    L.xs.push_back(v), L.ys.push_back(v);
  }
  const std::size_t nx = L.xs.size(), ny = L.ys.size();
  L.free.assign(nx * ny, 0);
  L.geodesic.assign(nx * ny, NAN);
  for (std::size_t iy = 0; iy < ny; ++iy)
    for (std::size_t ix = 0; ix < nx; ++ix) {
      const WallPos p{L.xs[ix], L.ys[iy]};
      if (wall_in_solid(p.x, p.y)) continue;
      L.free[iy * nx + ix] = 1;
      L.geodesic[iy * nx + ix] = wall_geodesic(p, goal);
    }
  return L;
}

void landscape_costs(std::vector<double>* embed, std::vector<double>* pred, WorldModel& wm, const NormStats& stats,
                     const Landscape& L, const ObjectiveConfig& o, int R) {
  JWM_CHECK(embed, "landscape_costs: no output for the embedding cost");
  JWM_CHECK(R >= 8 && R <= 2048, "landscape: render size {}: expected 8..2048", R);
  const WmDims d = wm.dims();
  const int64_t V = d.N * d.E;
  std::unique_ptr<Env> env = eval_env_make("wall");
  const int Ae = env->spec().action_dim;
  JWM_CHECK(int64_t(stats.action_mean.size()) == Ae && d.A == int64_t(Ae) * d.frameskip,
            "landscape: model action dim {} (frameskip {}) and normalization with {} action dims do not fit Wall's {}",
            d.A, d.frameskip, stats.action_mean.size(), Ae);
  std::vector<uint8_t> rgb(std::size_t(R) * R * 3);  // (R, R, 3)
  auto observe = [&](WallPos p) {
    const double s[2] = {p.x, p.y};
    env->set_state(s);
    env->render(rgb.data(), R, R);
    const std::vector<double> q = env->proprio();
    wm.observe_state(env->state());
    return wm.encode(rgb.data(), R, R, q);
  };
  const WmFrame goal = observe(L.goal);
  // the zero env action in the model's normalized layout "(f d)": every one of the f slots (0 − μ)/σ
  std::vector<float> zero(std::size_t(d.A));  // (1, 1, A)
  for (int64_t k = 0; k < d.A; ++k) zero[std::size_t(k)] = float(-stats.action_mean[k % Ae] / stats.action_std[k % Ae]);
  std::vector<float> vis(static_cast<std::size_t>(V));                              // (1, 1, N·E)
  std::vector<float> prop(static_cast<std::size_t>(std::max<int64_t>(d.Pq, 1)));  // (1, 1, Pq)
  const std::size_t n = L.free.size();
  embed->assign(n, NAN);
  if (pred) pred->assign(n, NAN);
  for (std::size_t c = 0; c < n; ++c) {
    if (!L.free[c]) continue;
    const WmFrame z = observe({L.xs[c % L.xs.size()], L.ys[c / L.xs.size()]});
    (*embed)[c] = objective_cost(o, z.vis.data(), z.prop.data(), goal.vis.data(), goal.prop.data(), 1, V, d.Pq,
                                 nullptr, nullptr);
    if (!pred) continue;
    wm.unroll(z, zero.data(), 1, 1, true, vis.data(), prop.data());
    (*pred)[c] = objective_cost(o, vis.data(), prop.data(), goal.vis.data(), goal.prop.data(), 1, V, d.Pq, nullptr,
                                nullptr);
  }
}

double landscape_spearman(const Landscape& L, const std::vector<double>& v) {
  JWM_CHECK(v.size() == L.free.size(), "landscape: panel of {} cells, the lattice has {}", v.size(), L.free.size());
  std::vector<double> a, b;
  for (std::size_t c = 0; c < v.size(); ++c)
    if (L.free[c]) a.push_back(v[c]), b.push_back(L.geodesic[c]);
  return stats_spearman(a, b);
}

WallPos landscape_argmin(const Landscape& L, const std::vector<double>& v) {
  JWM_CHECK(v.size() == L.free.size(), "landscape: panel of {} cells, the lattice has {}", v.size(), L.free.size());
  std::size_t best = v.size();
  for (std::size_t c = 0; c < v.size(); ++c)
    if (L.free[c] && (best == v.size() || v[c] < v[best])) best = c;
  JWM_CHECK(best < v.size(), "landscape: no free cell");
  return {L.xs[best % L.xs.size()], L.ys[best / L.xs.size()]};
}

std::string landscape_csv(const Landscape& L) {
  std::string s = "x,y,free,geodesic,oracle_cost,model_cost,model_embed_cost\n";
  auto num = [](const std::vector<double>& v, std::size_t c) {
    return c < v.size() && std::isfinite(v[c]) ? fmt::format("{:.9g}", v[c]) : std::string("nan");
  };
  for (std::size_t c = 0; c < L.free.size(); ++c)
    s += fmt::format("{:g},{:g},{},{},{},{},{}\n", L.xs[c % L.xs.size()], L.ys[c / L.xs.size()], int(L.free[c]),
                     num(L.geodesic, c), num(L.oracle, c), num(L.model, c), num(L.model_embed, c));
  return s;
}

namespace {

void text(cv::Mat& img, const std::string& s, cv::Point at, double scale = 0.45, cv::Scalar col = {0, 0, 0}) {
  cv::putText(img, s, at, cv::FONT_HERSHEY_SIMPLEX, scale, col, 1, cv::LINE_AA);
}
// white with a dark outline: readable over any colour of the map
void text_outlined(cv::Mat& img, const std::string& s, cv::Point at) {
  cv::putText(img, s, at, cv::FONT_HERSHEY_SIMPLEX, 0.4, {0, 0, 0}, 3, cv::LINE_AA);
  cv::putText(img, s, at, cv::FONT_HERSHEY_SIMPLEX, 0.4, {255, 255, 255}, 1, cv::LINE_AA);
}

struct Panel {
  const std::vector<double>* v;
  std::string title, subtitle;
};

}  // namespace

std::string landscape_png(const Landscape& L) {
  const int nx = int(L.xs.size()), ny = int(L.ys.size());
  JWM_CHECK(nx >= 2 && ny >= 2 && L.free.size() == std::size_t(nx) * ny, "landscape: empty lattice");
  const double step = L.xs[1] - L.xs[0];
  const int c = std::max(2, int(std::lround(330.0 / nx)));  // pixels per lattice cell: ~330-px panels
  const int pw = nx * c, ph = ny * c, m = 18, head = 46, title = 40, bar = 12, below = 40;
  std::vector<Panel> panels;
  panels.push_back({&L.geodesic, "true distance around the wall", "geodesic through the door, px"});
  panels.push_back({&L.oracle, "oracle: the true frame's embedding",
                    fmt::format("rank corr. with the distance {:.3f}", landscape_spearman(L, L.oracle))});
  if (!L.model.empty())
    panels.push_back({&L.model, "learned: 1-step prediction, zero action",
                      fmt::format("rank corr. with the distance {:.3f}", landscape_spearman(L, L.model))});
  const int P = int(panels.size());
  cv::Mat img(head + title + ph + below + m, m + P * (pw + m), CV_8UC3, cv::Scalar(255, 255, 255));
  std::string hdr = fmt::format("Wall energy landscape: goal ({:.1f}, {:.1f})", L.goal.x, L.goal.y);
  if (L.start) hdr += fmt::format(", start ({:.1f}, {:.1f})", L.start->x, L.start->y);
  text(img, hdr, {m, 20}, 0.5);
  text(img, fmt::format("cost: {}; lattice step {:g} px", L.objective, step), {m, 40}, 0.45, {60, 60, 60});
  const cv::Scalar wall_col(90, 90, 90), door_col(255, 0, 255);  // BGR
  for (int p = 0; p < P; ++p) {
    const int ox = m + p * (pw + m), oy = head + title;
    const std::vector<double>& v = *panels[std::size_t(p)].v;
    JWM_CHECK(v.size() == L.free.size(), "landscape: panel '{}' has {} cells, the lattice {}",
              panels[std::size_t(p)].title, v.size(), L.free.size());
    double lo = INFINITY, hi = -INFINITY;
    for (std::size_t k = 0; k < v.size(); ++k)
      if (L.free[k] && std::isfinite(v[k])) lo = std::min(lo, v[k]), hi = std::max(hi, v[k]);
    if (!(hi > lo)) hi = lo + 1;  // a flat (or empty) panel: one colour
    cv::Mat g(ny, nx, CV_8UC1, cv::Scalar(0));
    for (int iy = 0; iy < ny; ++iy)
      for (int ix = 0; ix < nx; ++ix) {
        const double x = v[std::size_t(iy) * nx + ix];
        if (std::isfinite(x)) g.at<uint8_t>(iy, ix) = uint8_t(std::lround(255 * (x - lo) / (hi - lo)));
      }
    cv::Mat big, col;
    cv::resize(g, big, {pw, ph}, 0, 0, cv::INTER_NEAREST);
    cv::applyColorMap(big, col, cv::COLORMAP_VIRIDIS);
    for (int iy = 0; iy < ny; ++iy)
      for (int ix = 0; ix < nx; ++ix)
        if (!L.free[std::size_t(iy) * nx + ix] || !std::isfinite(v[std::size_t(iy) * nx + ix]))
          col(cv::Rect(ix * c, iy * c, c, c)).setTo(wall_col);
    col.copyTo(img(cv::Rect(ox, oy, pw, ph)));
    // world → pixel: lattice point i is the centre of cell i
    auto px = [&](double x, double y) {
      return cv::Point(ox + int(std::lround(((x - L.xs[0]) / step + 0.5) * c)),
                       oy + int(std::lround(((y - L.ys[0]) / step + 0.5) * c)));
    };
    // the door's opening, outlined between the wall's faces and the ends of its two blocks
    cv::rectangle(img, px(kWallLeftFace, kWallDoorLo), px(kWallRightFace, kWallDoorHi), door_col, 1, cv::LINE_AA);
    text_outlined(img, "door", px(kWallRightFace + 1.5, (kWallDoorLo + kWallDoorHi) / 2 + 1));
    cv::rectangle(img, cv::Rect(ox, oy, pw, ph), cv::Scalar(0, 0, 0), 1);
    if (L.start) {
      cv::circle(img, px(L.start->x, L.start->y), 6, {0, 0, 0}, 3, cv::LINE_AA);
      cv::circle(img, px(L.start->x, L.start->y), 6, {255, 255, 255}, 1, cv::LINE_AA);
    }
    cv::drawMarker(img, px(L.goal.x, L.goal.y), {0, 0, 0}, cv::MARKER_STAR, 16, 4, cv::LINE_AA);
    cv::drawMarker(img, px(L.goal.x, L.goal.y), {255, 255, 255}, cv::MARKER_STAR, 16, 1, cv::LINE_AA);
    text(img, panels[std::size_t(p)].title, {ox, head + 14});
    text(img, panels[std::size_t(p)].subtitle, {ox, head + 32}, 0.4, {60, 60, 60});
    // colour bar with its range
    cv::Mat ramp(1, 256, CV_8UC1), rampc, rampb;
    for (int k = 0; k < 256; ++k) ramp.at<uint8_t>(0, k) = uint8_t(k);
    cv::applyColorMap(ramp, rampc, cv::COLORMAP_VIRIDIS);
    cv::resize(rampc, rampb, {pw, bar}, 0, 0, cv::INTER_NEAREST);
    const int by = oy + ph + 8;
    rampb.copyTo(img(cv::Rect(ox, by, pw, bar)));
    const std::string lo_s = fmt::format("{:.3g}", lo), hi_s = fmt::format("{:.3g}", hi);
    text(img, lo_s, {ox, by + bar + 15}, 0.4);
    int base = 0;
    const cv::Size hs = cv::getTextSize(hi_s, cv::FONT_HERSHEY_SIMPLEX, 0.4, 1, &base);
    text(img, hi_s, {ox + pw - hs.width, by + bar + 15}, 0.4);
    text(img, "low  ->  high", {ox + pw / 2 - 40, by + bar + 15}, 0.4, {60, 60, 60});
  }
  text(img, "grey: wall; star: goal; circle: start; magenta: the door's opening", {m, img.rows - 8}, 0.4, {60, 60, 60});
  std::vector<uint8_t> buf;
  // the strongest zlib level: a docs-sized file (OpenCV's default favours speed)
  JWM_CHECK(cv::imencode(".png", img, buf, {cv::IMWRITE_PNG_COMPRESSION, 9}), "landscape: OpenCV cannot encode the PNG");
  return std::string(buf.begin(), buf.end());
}

void landscape_register_cli(CLI::App& app) {
  struct Opts {
    std::string config, checkpoint, out, encoder_weights;
    std::vector<std::string> sets;
    std::vector<double> goal;
    int64_t episode = 0;
    double step = 1;
    int grid = 8;
    bool trust_unverified = false;
  };
  auto o = std::make_shared<Opts>();
  CLI::App* c = app.add_subcommand(
      "landscape", "Wall energy landscape: planning cost over agent positions (learned, oracle) beside the true distance");
  c->add_option("--out", o->out, "output directory (landscape.csv, landscape.png, landscape.json)")->required();
  c->add_option("--checkpoint", o->checkpoint, "checkpoint directory: adds the learned model's panel");
  c->add_option("--config", o->config, "YAML run config; its 'eval' section sets seed, objective, alpha, window");
  c->add_option("--set", o->sets, "override one eval key: --set alpha=0 (repeatable)");
  c->add_option("--episode", o->episode, "goal (and start) of this evaluation episode (the eval seed's sampler)")
      ->capture_default_str()->check(cli_int_in(0, 10000000));
  c->add_option("--goal", o->goal, "goal position x,y instead of an episode's")->delimiter(',')->expected(2);
  c->add_option("--step", o->step, "lattice step in px")->capture_default_str()->check(cli_real_in(0.25, 8));
  c->add_option("--grid", o->grid, "token grid of the oracle's pyramid encoder (grid x grid)")
      ->capture_default_str()->check(cli_int_in(1, 64));
  c->add_option("--encoder-weights", o->encoder_weights, "DINO encoder weights if the checkpoint needs them");
  c->add_flag("--trust-unverified", o->trust_unverified,
              "read a checkpoint without checksums.json with its own checks only; without this flag it is refused");
  c->callback([o] {
    namespace fs = std::filesystem;
    YAML::Node n = plan_load_eval_section(o->config, o->sets);
    const std::string where = o->config.empty() ? "eval" : o->config + ": eval";
    if (!n["env"]) n["env"] = "wall";
    EvalConfig cfg = eval_config_from_yaml(n, where);
    JWM_CHECK(cfg.env == "wall", "{}: key 'env' = '{}': jwm landscape draws Wall only (its state is the agent's x, y)",
              where, cfg.env);
    file_check_dir_not_input("--out", o->out, {"landscape.csv", "landscape.png", "landscape.json"},
                             {{"--checkpoint", o->checkpoint}, {"--config", o->config},
                              {"--encoder-weights", o->encoder_weights}});
    file_check_dir_disjoint("--out", o->out, "--checkpoint", o->checkpoint);
    std::optional<WallPos> start;
    WallPos goal;
    if (!o->goal.empty()) {
      goal = {o->goal[0], o->goal[1]};
      check_free(goal, "--goal");
    } else {
      const WallInitGoal ig = wall_sample_init_goal(eval_episode_seed(cfg.seed, o->episode));
      goal = ig.goal, start = ig.start;
    }
    Landscape L = landscape_lattice(o->step, goal);
    L.start = start;
    L.objective = fmt::format("{} + {:g} x proprio (the planning objective)", objective_kind_name(cfg.objective.kind),
                              cfg.objective.alpha);
    const int R = cfg.render_size > 0 ? cfg.render_size : kWallImg;
    nlohmann::json j = {{"goal", {goal.x, goal.y}}, {"step", o->step}, {"lattice", {L.xs.size(), L.ys.size()}},
                        {"objective", objective_kind_name(cfg.objective.kind)}, {"alpha", cfg.objective.alpha},
                        {"render_size", R}};
    if (start) j["start"] = {start->x, start->y}, j["episode"] = o->episode, j["seed"] = cfg.seed;
    auto summary = [&](const std::vector<double>& v, const std::string& desc) {
      const WallPos a = landscape_argmin(L, v);
      return nlohmann::json{{"model", desc},
                            {"spearman_vs_geodesic", landscape_spearman(L, v)},
                            {"argmin", {a.x, a.y}},
                            {"argmin_to_goal_px", std::hypot(a.x - goal.x, a.y - goal.y)}};
    };
    {
      const NormStats st = plan_reference_stats("wall");
      PyramidConfig pc;
      pc.grid = o->grid;
      auto wm = oracle_model_make("wall", pyramid_encoder_make(pc), st, cfg.frameskip, R);
      L.oracle_desc = wm->describe();
      landscape_costs(&L.oracle, nullptr, *wm, st, L, cfg.objective, R);
      j["oracle"] = summary(L.oracle, L.oracle_desc);
    }
    if (!o->checkpoint.empty()) {
      PlanModel pm = plan_model_load(o->checkpoint, cfg, o->encoder_weights,
                                     o->trust_unverified ? Unverified::trust : Unverified::refuse);
      L.model_desc = pm.wm->describe();
      landscape_costs(&L.model_embed, &L.model, *pm.wm, pm.stats, L, pm.cfg.objective, R);
      j["model"] = summary(L.model, L.model_desc);
      j["model"]["checkpoint"] = pm.checkpoint_id;
      j["model_embed"] = summary(L.model_embed, L.model_desc + " (the observation's embedding, no prediction)");
    }
    fs::create_directories(o->out);
    const fs::path dir(o->out);
    file_write_atomic((dir / "landscape.csv").string(), landscape_csv(L));
    file_write_atomic((dir / "landscape.png").string(), landscape_png(L));
    file_write_atomic((dir / "landscape.json").string(), j.dump(2) + "\n");  // last: the run is complete
    std::printf("landscape: goal (%.2f, %.2f); oracle rank correlation with the geodesic distance %.4f, minimum %.2f px "
                "from the goal",
                goal.x, goal.y, j["oracle"]["spearman_vs_geodesic"].get<double>(),
                j["oracle"]["argmin_to_goal_px"].get<double>());
    if (j.contains("model"))
      std::printf("; learned %.4f, minimum %.2f px from the goal", j["model"]["spearman_vs_geodesic"].get<double>(),
                  j["model"]["argmin_to_goal_px"].get<double>());
    std::printf(" -> %s/landscape.png\n", o->out.c_str());
  });
}

}  // namespace jwm
