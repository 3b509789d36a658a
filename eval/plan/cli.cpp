// cli.cpp — the planning subcommands: `jwm eval`, `jwm sweep`, `jwm rollout`, `jwm action-score`
// (registered by eval/cli.cpp through plan_register_cli).
#include <fmt/format.h>
#include <yaml-cpp/yaml.h>

#include <CLI/CLI.hpp>
#include <cstdio>
#include <memory>

#include "comm/comm.h"
#include "eval/plan/checkpoint_eval.h"
#include "eval/plan/evaluate.h"
#include "eval/plan/oracle_model.h"
#include "eval/plan/plan_cli.h"
#include "model/check.h"
#include "model/encoder_pyramid.h"

namespace jwm {

YAML::Node plan_load_eval_section(const std::string& config, const std::vector<std::string>& sets) {
  YAML::Node eval(YAML::NodeType::Map);
  if (!config.empty()) {
    YAML::Node root;
    try {
      root = YAML::LoadFile(config);
    } catch (const YAML::BadFile&) {
      JWM_FAIL("{}: cannot open config file", config);
    } catch (const YAML::Exception& e) {
      JWM_FAIL("{}: cannot parse YAML: {}", config, e.what());
    }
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
  NormStats s;
  if (env == "wall") {
    s.action_mean = {-0.005565f, 0.013198f}, s.action_std = {0.752333f, 0.746690f};
    s.proprio_mean = {31.89451f, 31.81402f}, s.proprio_std = {17.66352f, 17.27517f};
  } else if (env == "pointmaze") {
    s.action_mean = {7.821e-5f, 6.004e-4f}, s.action_std = {0.576913f, 0.577588f};
    s.proprio_mean = {1.813056f, 1.937713f, -0.003928f, -0.019778f};
    s.proprio_std = {1.005501f, 0.963009f, 1.680277f, 1.931931f};
  } else if (env == "pusht") {
    // the reference's PushT stats are for rel_action/100; our env action is already in units of 100 px
    s.action_mean = {-0.0087f, 0.0068f}, s.action_std = {0.2019f, 0.2002f};
    s.proprio_mean = {236.6155f, 264.5674f, -2.93032f, 2.54308f};
    s.proprio_std = {101.1202f, 87.0112f, 74.84556f, 74.14009f};
  } else {
    s = norm_stats_identity(7, 7);
  }
  s.note = "reference DATA_STATS for " + env;
  return s;
}

void plan_register_cli(CLI::App& app) {
  struct EvalOpts {
    std::string config, checkpoint, out, stats, env, encoder_weights;
    std::vector<std::string> sets;
    bool oracle = false, no_progress = false;
    int64_t stop_after = -1;
  };
  auto o = std::make_shared<EvalOpts>();
  CLI::App* c = app.add_subcommand("eval", "Plan on a simulated task with a checkpoint (or the oracle); any number of MPI ranks");
  c->add_option("--config", o->config, "YAML run config; its 'eval' section sets the task and planner");
  c->add_option("--checkpoint", o->checkpoint, "checkpoint directory (run/checkpoints/epoch-NNNN or .../latest)");
  c->add_flag("--oracle", o->oracle, "plan with the true dynamics rendered and encoded (no checkpoint)");
  c->add_option("--env", o->env, "task when there is no config (wall, pointmaze, pusht, tabletop-reach, tabletop-reach-wall)");
  c->add_option("--stats", o->stats, "normalization stats JSON for --oracle (default: the reference DATA_STATS)");
  c->add_option("--encoder-weights", o->encoder_weights, "DINO encoder weights (model.safetensors) if the checkpoint's encoder needs them");
  c->add_option("--out", o->out, "output directory (records, episodes.csv, eval.csv)")->required();
  c->add_option("--set", o->sets, "override one eval key: --set planner=cmaes --set episodes=12 (repeatable)");
  c->add_option("--stop-after", o->stop_after, "each rank stops after this many episodes (testing resumption)");
  c->add_flag("--no-progress", o->no_progress, "no per-episode lines on stderr");
  c->callback([o] {
    MpiSession mpi(nullptr, nullptr);
    Comm comm;
    YAML::Node n = plan_load_eval_section(o->config, o->sets);
    if (!o->env.empty()) n["env"] = o->env;
    const EvalConfig cfg = eval_config_from_yaml(n, o->config.empty() ? "eval" : o->config + ": eval");
    JWM_CHECK(o->oracle != !o->checkpoint.empty(), "eval: give exactly one of --checkpoint or --oracle");
    EvalRunOptions ro;
    ro.out_dir = o->out, ro.progress = !o->no_progress, ro.stop_after = o->stop_after;
    std::unique_ptr<WorldModel> wm;
    NormStats st;
    EvalConfig run = cfg;
    if (o->oracle) {
      st = o->stats.empty() ? plan_reference_stats(cfg.env) : norm_stats_read(o->stats);
      wm = oracle_model_make(cfg.env, pyramid_encoder_make(PyramidConfig{}), st, cfg.frameskip, cfg.render_size);
    } else {
      PlanModel pm = plan_model_load(o->checkpoint, cfg, o->encoder_weights);
      wm = std::move(pm.wm), st = pm.stats, run = pm.cfg;
    }
    ro.model = wm->describe();
    const EvalSummary s = eval_run(comm, run, *wm, st, ro);
    if (comm.is_root())
      std::printf("%s: success %.4f ± %.4f over %lld episodes; end distance %.4f ± %.4f; plan %.2f s/episode -> %s/eval.csv\n",
                  cfg.env.c_str(), s.success, s.success_se, (long long)s.episodes, s.end_dist, s.end_dist_se,
                  s.plan_seconds, o->out.c_str());
  });
}

}  // namespace jwm
