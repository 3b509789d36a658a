// cli.cpp — the trainer library's subcommands: `jwm train` (trainer/train.h) and `jwm model-info` (config →
// parameter table and arena sizes).
#include <fmt/format.h>
#include <yaml-cpp/yaml.h>

#include <cstdio>
#include <fstream>
#include <nlohmann/json.hpp>

#include "base/check.h"
#include "comm/comm.h"
#include "model/predictor.h"
#include "tools/cli.h"
#include "trainer/train.h"

namespace jwm {

namespace {
struct ModelInfoOpts {
  std::string config;
  int64_t batch = 8, candidates = 300, window = 2;
  bool tensors = false;
};

void model_info_run(const ModelInfoOpts& o) {
  YAML::Node root;
  try {
    root = YAML::LoadFile(o.config);
  } catch (const YAML::BadFile&) {
    JWM_FAIL("{}: cannot open config file", o.config);
  } catch (const YAML::Exception& e) {
    JWM_FAIL("{}: cannot parse YAML: {}", o.config, e.what());
  }
  JWM_CHECK(root["predictor"], "{}: missing section 'predictor'", o.config);
  const PredictorConfig c = predictor_config_from_yaml(root["predictor"], o.config + ": predictor");
  JWM_CHECK(o.window >= 1 && o.window <= c.frames, "--window {}: expected 1..frames ({})", o.window, c.frames);
  const ParamTable t = predictor_param_table(c);
  std::printf("predictor: %s\n", predictor_config_describe(c).c_str());
  std::printf("parameters: %lld (%zu tensors, %zu blocks)\n", (long long)t.total, t.entries.size(),
              t.block_begin.size() - 1);
  if (o.tensors)
    for (const auto& e : t.entries) {
      std::string shape;
      for (auto s : e.shape) shape += (shape.empty() ? "" : ", ") + std::to_string(s);
      std::printf("  %-52s (%s)%s offset %lld\n", e.name.c_str(), shape.c_str(), e.decay ? " decay" : "",
                  (long long)e.offset);
    }
  // sizes only: build the activation tables without touching the predictor weights
  auto tr = predictor_acts_make<float>(c, o.batch, c.frames, true, /*allocate=*/false);
  std::printf("training   (B=%lld, T=%lld): %s\n", (long long)o.batch, (long long)c.frames,
              predictor_arena_summary(c, t.total, true, true, tr.floats, "training").c_str());
  for (const auto& s : tr.slots)
    std::printf("    %-28s %10.1f MiB\n", s.name.c_str(), double(s.floats) * 4 / (1024.0 * 1024.0));
  auto pl = predictor_acts_make<float>(c, o.candidates, o.window, false, /*allocate=*/false);
  std::printf("planning   (K=%lld, window=%lld): %s\n", (long long)o.candidates, (long long)o.window,
              predictor_arena_summary(c, t.total, false, false, pl.floats, "planning").c_str());
}
struct TrainArgs {
  std::string config, run_dir;
  std::vector<std::string> sets;
  bool resume = false, debug = false, quiet = false;
  int64_t stop_after_steps = -1;
};

void train_cli_run(const TrainArgs& a) {
  MpiSession session(nullptr, nullptr);
  Comm comm;
  RunConfig rc;
  if (a.config.empty()) {
    JWM_CHECK(a.resume, "train: --config is required (only --resume may take the run directory's config.json)");
    const std::string cpath = a.run_dir + "/config.json";
    std::ifstream f(cpath);
    JWM_CHECK(f, "{}: cannot open (no --config given)", cpath);
    nlohmann::json j;
    try {
      j = nlohmann::json::parse(f);
    } catch (const std::exception& e) {
      JWM_FAIL("{}: corrupt JSON: {}", cpath, e.what());
    }
    JWM_CHECK(a.sets.empty(), "train: --set needs --config (a resumed run keeps its config)");
    rc = run_config_from_json(j, cpath);
  } else {
    rc = run_config_load(a.config, a.sets);
  }
  if (a.debug) run_config_apply_debug(rc);
  TrainOptions o;
  o.run_dir = a.run_dir;
  o.resume = a.resume;
  o.progress = !a.quiet;
  o.stop_after_steps = a.stop_after_steps;
  const TrainSummary s = train_run(comm, rc, o);
  if (comm.is_root() && !a.quiet)
    std::printf("%s after %lld steps, last loss %.6g, checkpoint %s\n", s.preempted ? "stopped" : "done",
                (long long)s.global_step, s.last_loss, s.last_checkpoint.c_str());
}

}  // namespace

void trainer_register_cli(CLI::App& app) {
  auto ta = std::make_shared<TrainArgs>();
  CLI::App* t = app.add_subcommand("train", "Train the predictor on a feature cache (data-parallel under mpirun; "
                                            "one process = debug run)");
  t->add_option("--config", ta->config, "YAML run config (sections predictor, data, optimization, training)");
  t->add_option("--set", ta->sets, "Override one key: section.key=value (repeatable)");
  t->add_option("--run-dir", ta->run_dir, "Run directory (config, logs, checkpoints)")->required();
  t->add_flag("--resume", ta->resume, "Continue from <run-dir>/checkpoints/latest");
  t->add_flag("--debug", ta->debug, "Shrink the run to seconds (depth <= 2, 2 epochs x 4 iterations, batch <= 4)");
  t->add_flag("--quiet", ta->quiet, "No progress output");
  t->add_option("--stop-after-steps", ta->stop_after_steps,
                "Testing: stop as if preempted after this many steps (checkpoint, exit 0)");
  t->callback([ta] { train_cli_run(*ta); });

  auto o = std::make_shared<ModelInfoOpts>();
  CLI::App* s = app.add_subcommand("model-info", "Print a predictor config's parameter table and arena sizes");
  s->add_option("--config", o->config, "YAML run config with a 'predictor' section")->required();
  s->add_option("--batch", o->batch, "training batch per rank")->capture_default_str();
  s->add_option("--candidates", o->candidates, "CEM candidates evaluated at once")->capture_default_str();
  s->add_option("--window", o->window, "predictor context window at planning time")->capture_default_str();
  s->add_flag("--tensors", o->tensors, "list every tensor with shape, decay flag and offset");
  s->callback([o] { model_info_run(*o); });
}

}  // namespace jwm
