// cli.cpp — the planning subcommands: `jwm eval`, `jwm sweep`, `jwm rollout`, `jwm action-score`, `jwm landscape`
// (registered by eval/cli.cpp through plan_register_cli).
#include <fmt/format.h>
#include <fmt/ranges.h>
#include <yaml-cpp/yaml.h>

#include <glob.h>

#include <CLI/CLI.hpp>
#include <algorithm>
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <map>
#include <memory>

#include "model/threads.h"
#include "comm/comm.h"
#include "data/trajectory.h"
#include "eval/plan/action_score.h"
#include "eval/plan/checkpoint_eval.h"
#include "eval/plan/evaluate.h"
#include "eval/plan/landscape.h"
#include "eval/plan/oracle_model.h"
#include "eval/plan/plan_cli.h"
#include "eval/plan/rollout.h"
#include "base/check.h"
#include "base/file_atomic.h"
#include "base/file_identity.h"
#include "base/cli_checks.h"
#include "model/config.h"
#include "model/encoder_pyramid.h"

namespace jwm {

YAML::Node plan_load_eval_section(const std::string& config, const std::vector<std::string>& sets) {
  YAML::Node eval(YAML::NodeType::Map);
  if (!config.empty()) {
    const YAML::Node root = config_load_yaml(config);
    JWM_CHECK(root.IsMap() || root.IsNull(), "{}: expected a mapping of sections", config);
    if (root["eval"]) eval = YAML::Clone(root["eval"]);
  }
  for (const auto& kv : sets) {
    const auto eq = kv.find('=');
    JWM_CHECK(eq != std::string::npos && eq > 0, "--set '{}': expected key=value", kv);
    try {
      eval[kv.substr(0, eq)] = YAML::Load(kv.substr(eq + 1));
    } catch (const YAML::Exception& e) {
      JWM_FAIL("--set '{}': value is not YAML: {}", kv, e.what());
    }
  }
  return eval;
}

NormStats plan_reference_stats(const std::string& env) {
  const TaskStats& t = task_info(env).stats;
  NormStats s;
  s.action_mean = t.action_mean, s.action_std = t.action_std;
  s.proprio_mean = t.proprio_mean, s.proprio_std = t.proprio_std;
  s.note = "reference DATA_STATS for " + env;
  return s;
}

namespace {

constexpr const char* kTrustUnverifiedHelp =
    "read a checkpoint without checksums.json (written before checksums existed) with its own checks only; without "
    "this flag it is refused";
Unverified unverified(bool trust) { return trust ? Unverified::trust : Unverified::refuse; }

std::vector<std::string> split_list(const std::string& s, const char* what) {
  std::vector<std::string> out;
  std::size_t b = 0;
  while (b <= s.size()) {
    const std::size_t e = std::min(s.find(',', b), s.size());
    if (e > b) out.push_back(s.substr(b, e - b));
    b = e + 1;
  }
  JWM_CHECK(!out.empty(), "{} '{}': expected a comma-separated list", what, s);
  return out;
}

// The sweep directory name of each checkpoint: its basename, or — when two checkpoints share one (the `latest` of
// several runs: 'runs/*/checkpoints/latest') — its path with every '/' replaced by '_' (slurm/sweep.sbatch names
// its --out directories the same way). Names that still collide are an error: two cells must never share a
// directory (their records would be taken for each other's).
std::vector<std::string> sweep_cell_names(const std::vector<std::string>& ckpts) {
  namespace fs = std::filesystem;
  auto base = [](std::string p) {
    while (p.size() > 1 && p.back() == '/') p.pop_back();
    return fs::path(p).filename().string();
  };
  std::map<std::string, int> uses;
  for (const auto& ck : ckpts) ++uses[base(ck)];
  std::vector<std::string> names;
  std::map<std::string, std::string> owner;
  for (const auto& ck : ckpts) {
    std::string n = base(ck);
    if (uses[n] > 1) {
      n = ck;
      while (n.size() > 1 && n.back() == '/') n.pop_back();
      while (n.rfind("./", 0) == 0) n.erase(0, 2);
      while (!n.empty() && n[0] == '/') n.erase(0, 1);
      std::replace(n.begin(), n.end(), '/', '_');
    }
    JWM_CHECK(owner.emplace(n, ck).second, "--checkpoints: {} and {} would share the sweep directory '{}': expected "
              "checkpoints whose names or paths differ", owner[n], ck, n);
    names.push_back(n);
  }
  return names;
}

struct SweepOpts {
  std::string config, checkpoints, planners = "cem", objectives = "L2", alphas, out, encoder_weights;
  std::vector<std::string> sets;
  bool trust_unverified = false;
};

// The checkpoint directories --checkpoints matches, sorted.
std::vector<std::string> sweep_checkpoints(const std::string& pattern) {
  std::vector<std::string> ckpts;
  glob_t g{};
  const int rc = glob(pattern.c_str(), 0, nullptr, &g);
  JWM_CHECK(rc == 0 || rc == GLOB_NOMATCH, "--checkpoints '{}': glob failed", pattern);
  for (std::size_t i = 0; i < g.gl_pathc; ++i)
    if (std::filesystem::is_directory(g.gl_pathv[i])) ckpts.push_back(g.gl_pathv[i]);
  globfree(&g);
  JWM_CHECK(!ckpts.empty(), "--checkpoints '{}': no checkpoint directory matches", pattern);
  std::sort(ckpts.begin(), ckpts.end());
  return ckpts;
}

struct SweepCell {
  std::string ck, name, planner, dir;
  EvalConfig cfg;
};

// Every (checkpoint, planner, objective, α) cell with its config, all read before any episode runs: a bad
// planner, objective or key fails first.
std::vector<SweepCell> sweep_cells(const std::vector<std::string>& ckpts, const SweepOpts& o) {
  const YAML::Node base = plan_load_eval_section(o.config, o.sets);
  const auto planners = split_list(o.planners, "--planners"), objectives = split_list(o.objectives, "--objectives");
  std::vector<std::string> alphas = o.alphas.empty() ? std::vector<std::string>{""} : split_list(o.alphas, "--alphas");
  std::vector<SweepCell> cells;
  const std::vector<std::string> names = sweep_cell_names(ckpts);
  for (std::size_t k = 0; k < ckpts.size(); ++k)
    for (const auto& pl : planners)
      for (const auto& ob : objectives)
        for (const auto& al : alphas) {
          YAML::Node n = YAML::Clone(base);
          n["planner"] = pl, n["objective"] = ob;
          if (!al.empty()) n["alpha"] = YAML::Load(al);
          const std::string& ck = ckpts[k];
          SweepCell c{ck, names[k], pl, "", eval_config_from_yaml(n, fmt::format("sweep cell {} {} {} {}", ck, pl, ob, al))};
          c.dir = (std::filesystem::path(o.out) / c.name /
                   fmt::format("{}_{}_a{}", pl, objective_kind_name(c.cfg.objective.kind), c.cfg.objective.alpha))
                      .string();
          cells.push_back(std::move(c));
        }
  return cells;
}

// One cell's evaluation (resumed where its directory has records), saying on rank 0 when it was finished or
// partial before.
EvalSummary sweep_cell_run(Comm& comm, const SweepCell& cell, const SweepOpts& o) {
  const EvalConfig& cfg = cell.cfg;
  const char* ob = objective_kind_name(cfg.objective.kind);
  int64_t done = 0;
  if (comm.is_root())
    for (const auto& r : eval_read_records(cell.dir)) done += r.episode < cfg.episodes;
  comm_agree_file(comm, "--checkpoints", cell.ck + "/model.safetensors");
  PlanModel pm;
  comm_run_agreed(comm, [&] { pm = plan_model_load(cell.ck, cfg, o.encoder_weights, unverified(o.trust_unverified)); });
  EvalRunOptions ro;
  ro.out_dir = cell.dir, ro.model = pm.wm->describe(), ro.checkpoint = pm.checkpoint_id;
  const EvalSummary s = eval_run(comm, pm.cfg, *pm.wm, pm.stats, ro);  // refuses another checkpoint's cell
  // said after eval_run has matched the records to this checkpoint and config: a finished cell ran no episode
  // (eval_run skips every recorded one), a partial one resumed
  if (comm.is_root() && done >= cfg.episodes)
    std::fprintf(stderr, "sweep: %s %s %s a=%g: finished earlier (%lld episodes), skipped\n", cell.name.c_str(),
                 cell.planner.c_str(), ob, cfg.objective.alpha, (long long)done);
  else if (comm.is_root() && done > 0)
    std::fprintf(stderr, "sweep: %s %s %s a=%g: resumed, %lld of %lld episodes were done\n", cell.name.c_str(),
                 cell.planner.c_str(), ob, cfg.objective.alpha, (long long)done, (long long)cfg.episodes);
  return s;
}

// `jwm sweep`: every (checkpoint, planner, objective, α) cell as its own resumable evaluation.
void sweep_register(CLI::App& app) {
  auto o = std::make_shared<SweepOpts>();
  CLI::App* c = app.add_subcommand("sweep", "Evaluate checkpoints x planners x objectives (x alphas); resumable; CSV + Markdown table");
  c->add_option("--config", o->config, "YAML run config with an 'eval' section");
  c->add_option("--checkpoints", o->checkpoints, "checkpoint directories: a glob such as 'run/checkpoints/epoch-*'")->required();
  c->add_option("--planners", o->planners, "comma-separated: cem,cmaes,gd,adam")->capture_default_str();
  c->add_option("--objectives", o->objectives, "comma-separated: L1,L2")->capture_default_str();
  c->add_option("--alphas", o->alphas, "comma-separated proprio weights (default: the config's alpha)");
  c->add_option("--set", o->sets, "override one eval key (repeatable)");
  c->add_option("--encoder-weights", o->encoder_weights, "DINO encoder weights if the checkpoints need them");
  c->add_option("--out", o->out, "sweep directory")->required();
  c->add_flag("--trust-unverified", o->trust_unverified, kTrustUnverifiedHelp);
  c->callback([o] {
    MpiSession mpi(nullptr, nullptr);
    Comm comm;
    threads_per_rank_apply(comm.node_size());  // Note [Threads per rank]
    const std::vector<std::string> ckpts = sweep_checkpoints(o->checkpoints);
    for (const auto& ck : ckpts) {
      file_check_dir_not_input("--out", o->out, {"sweep.csv", "sweep.md"},
                               {{"--checkpoints", ck}, {"--config", o->config}, {"--encoder-weights", o->encoder_weights}});
      file_check_dir_disjoint("--out", o->out, "--checkpoints", ck);  // its cells would land inside the checkpoint
    }
    std::string csv = "checkpoint,planner,objective,alpha,episodes,success,success_se,end_dist,end_dist_se,plan_s\n";
    std::string md = "| checkpoint | planner | objective | α | episodes | success | end distance | plan s/episode |\n"
                     "|---|---|---|---|---|---|---|---|\n";
    for (const SweepCell& cell : sweep_cells(ckpts, *o)) {
      const EvalConfig& cfg = cell.cfg;
      const char* ob = objective_kind_name(cfg.objective.kind);
      const EvalSummary s = sweep_cell_run(comm, cell, *o);
      csv += fmt::format("{},{},{},{},{},{:.6f},{:.6f},{:.6f},{:.6f},{:.3f}\n", cell.ck, cell.planner, ob,
                         cfg.objective.alpha, s.episodes, s.success, s.success_se, s.end_dist, s.end_dist_se,
                         s.plan_seconds);
      md += fmt::format("| {} | {} | {} | {:g} | {} | {:.3f} ± {:.3f} | {:.3f} ± {:.3f} | {:.2f} |\n", cell.name,
                        cell.planner, ob, cfg.objective.alpha, s.episodes, s.success, s.success_se, s.end_dist,
                        s.end_dist_se, s.plan_seconds);
      if (comm.is_root())
        std::fprintf(stderr, "sweep: %s %s %s a=%g: success %.3f\n", cell.name.c_str(), cell.planner.c_str(), ob,
                     cfg.objective.alpha, s.success);
    }
    if (comm.is_root()) {
      for (const auto& [file, text] : {std::pair{"sweep.csv", csv}, std::pair{"sweep.md", md}})
        file_write_atomic((std::filesystem::path(o->out) / file).string(), text);
      std::printf("%s", md.c_str());
    }
  });
}

void rollout_register(CLI::App& app) {
  auto o = std::make_shared<RolloutOptions>();
  CLI::App* c = app.add_subcommand("rollout", "Open-loop unroll of given context embeddings and actions through a checkpoint");
  c->add_option("--checkpoint", o->checkpoint, "checkpoint directory")->required();
  c->add_option("--inputs", o->inputs, "HDF5 with z (B,N,E), q (B,Q) raw proprio, actions (B,L,A) normalized")->required();
  c->add_option("--out", o->out, "HDF5 to write: vis (B,L,N,E), prop (B,L,Pq)")->required();
  c->add_option("--window", o->window, "predictor context window W^p")->capture_default_str()->check(cli_int_in(1, 4096));
  c->add_flag("--trust-unverified", o->trust_unverified, kTrustUnverifiedHelp);
  c->callback([o] { rollout_run(*o); });
}

void action_score_register(CLI::App& app) {
  struct AsOpts {
    std::string checkpoint, data, out, encoder_weights;
    int64_t episodes = 64;
    uint64_t seed = 1;
    int64_t window = 2;
    double memory_mb = 2048;
    bool trust_unverified = false;
  };
  auto o = std::make_shared<AsOpts>();
  CLI::App* c = app.add_subcommand("action-score", "DROID-style offline action score of a checkpoint on a DROID-layout dataset");
  c->add_option("--checkpoint", o->checkpoint, "checkpoint directory")->required();
  c->add_option("--data", o->data, "validation trajectories (jwm import-droid output)")->required();
  c->add_option("--out", o->out, "output directory (action_score.csv)")->required();
  c->add_option("--episodes", o->episodes, "episodes")->capture_default_str()->check(cli_int_in(1, 10000000));
  c->add_option("--seed", o->seed, "clip-choice seed")->capture_default_str()->check(cli_int_in(0, INT64_MAX));
  c->add_option("--window", o->window, "predictor context window W^p")->capture_default_str()->check(cli_int_in(1, 4096));
  c->add_option("--encoder-weights", o->encoder_weights, "DINO encoder weights if the checkpoint needs them");
  c->add_flag("--trust-unverified", o->trust_unverified, kTrustUnverifiedHelp);
  c->callback([o] {
    MpiSession mpi(nullptr, nullptr);
    Comm comm;
    threads_per_rank_apply(comm.node_size());  // Note [Threads per rank]
    JWM_CHECK(o->episodes >= 1, "--episodes {}: expected >= 1", o->episodes);
    file_check_dir_not_input("--out", o->out, {"action_score.csv"},
                             {{"--checkpoint", o->checkpoint}, {"--data", o->data}, {"--encoder-weights", o->encoder_weights}});
    file_check_dir_disjoint("--out", o->out, "--checkpoint", o->checkpoint);
    ActionScoreConfig ac = action_score_defaults();
    ac.episodes = o->episodes, ac.seed = o->seed;
    EvalConfig ec = eval_config_defaults("tabletop-reach");  // only the model-building keys matter here
    ec.window = o->window, ec.memory_mb = o->memory_mb, ec.planner = ac.planner, ec.act_steps = 1, ec.horizon = ac.horizon;
    comm_agree_file(comm, "--checkpoint", o->checkpoint + "/model.safetensors");
    comm_agree_file(comm, "--data", o->data);
    PlanModel pm = plan_model_load(o->checkpoint, ec, o->encoder_weights, unverified(o->trust_unverified));
    TrajectoryReader val(o->data);
    const ActionScoreResult r = action_score_run(comm, *pm.wm, pm.stats, val, ac, o->out);
    if (comm.is_root())
      std::printf("action score %.2f (mean xyz error %.4f, orientation %.4f, closure %.4f over %zu episodes) -> %s/action_score.csv\n",
                  r.score, r.mean_err_xyz, r.mean_err_orientation, r.mean_err_closure, r.episodes.size(), o->out.c_str());
  });
}

}  // namespace

void plan_register_cli(CLI::App& app) {
  struct EvalOpts {
    std::string config, checkpoint, out, stats, env, encoder_weights;
    int grid = 8;
    std::vector<std::string> sets;
    bool oracle = false, no_progress = false, trust_unverified = false;
    int64_t stop_after = -1;
  };
  auto o = std::make_shared<EvalOpts>();
  CLI::App* c = app.add_subcommand("eval", "Plan on a simulated task with a checkpoint (or the oracle); any number of MPI ranks");
  c->add_option("--config", o->config, "YAML run config; its 'eval' section sets the task and planner");
  c->add_option("--checkpoint", o->checkpoint, "checkpoint directory (run/checkpoints/epoch-NNNN or .../latest)");
  c->add_flag("--oracle", o->oracle, "plan with the true dynamics rendered and encoded (no checkpoint)");
  c->add_option("--env", o->env, fmt::format("task when there is no config ({})", fmt::join(eval_env_names(), ", ")));
  c->add_option("--stats", o->stats, "normalization stats JSON for --oracle (default: the reference DATA_STATS)");
  c->add_option("--encoder-weights", o->encoder_weights, "DINO encoder weights (model.safetensors) if the checkpoint's encoder needs them");
  c->add_option("--out", o->out, "output directory (records, episodes.csv, eval.csv)")->required();
  c->add_option("--set", o->sets, "override one eval key: --set planner=cmaes --set episodes=12 (repeatable)");
  c->add_option("--stop-after", o->stop_after, "each rank stops after this many episodes (testing resumption)")
      ->check(cli_int_in(1, INT64_MAX, -1));
  c->add_flag("--quiet,--no-progress", o->no_progress, "no per-episode lines on stderr");
  c->add_flag("--trust-unverified", o->trust_unverified, kTrustUnverifiedHelp);
  c->add_option("--grid", o->grid, "--oracle: token grid of its pyramid encoder (grid x grid)")
      ->capture_default_str()->check(cli_int_in(1, 64));
  c->callback([o] {
    MpiSession mpi(nullptr, nullptr);
    Comm comm;
    threads_per_rank_apply(comm.node_size());  // Note [Threads per rank]
    YAML::Node n = plan_load_eval_section(o->config, o->sets);
    if (!o->env.empty()) n["env"] = o->env;
    const EvalConfig cfg = eval_config_from_yaml(n, o->config.empty() ? "eval" : o->config + ": eval");
    JWM_CHECK(o->oracle != !o->checkpoint.empty(), "eval: give exactly one of --checkpoint or --oracle");
    // By identity: --out naming the checkpoint (e.g. through checkpoints/latest) would write into it.
    file_check_dir_not_input("--out", o->out, {"eval_config.json", "episodes.csv", "eval.csv"},
                             {{"--checkpoint", o->checkpoint}, {"--config", o->config}, {"--stats", o->stats},
                              {"--encoder-weights", o->encoder_weights}, {"goal_dataset", cfg.goal_dataset}});
    file_check_dir_disjoint("--out", o->out, "--checkpoint", o->checkpoint);  // e.g. ck/sub/.. or ck/results
    EvalRunOptions ro;
    ro.out_dir = o->out, ro.progress = !o->no_progress, ro.stop_after = o->stop_after;
    std::unique_ptr<WorldModel> wm;
    NormStats st;
    EvalConfig run = cfg;
    if (o->oracle) {
      st = o->stats.empty() ? plan_reference_stats(cfg.env) : norm_stats_read(o->stats);
      PyramidConfig pc;
      pc.grid = o->grid;
      wm = oracle_model_make(cfg.env, pyramid_encoder_make(pc), st, cfg.frameskip, cfg.render_size);
    } else {
      comm_agree_file(comm, "--checkpoint", o->checkpoint + "/model.safetensors");
      PlanModel pm = plan_model_load(o->checkpoint, cfg, o->encoder_weights, unverified(o->trust_unverified));
      wm = std::move(pm.wm), st = pm.stats, run = pm.cfg;
      ro.checkpoint = pm.checkpoint_id;
    }
    if (o->oracle) ro.checkpoint = "oracle";
    if (!cfg.goal_dataset.empty()) comm_agree_file(comm, "goal_dataset", cfg.goal_dataset);
    ro.model = wm->describe();
    const EvalSummary s = eval_run(comm, run, *wm, st, ro);
    if (comm.is_root())
      std::printf("%s: success %.4f ± %.4f over %lld episodes; end distance %.4f ± %.4f; plan %.2f s/episode -> %s/eval.csv\n",
                  cfg.env.c_str(), s.success, s.success_se, (long long)s.episodes, s.end_dist, s.end_dist_se,
                  s.plan_seconds, o->out.c_str());
  });
  sweep_register(app);
  rollout_register(app);
  action_score_register(app);
  landscape_register_cli(app);  // eval/plan/landscape.cpp
}

}  // namespace jwm
