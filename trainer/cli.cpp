// cli.cpp — the trainer library's subcommands (see trainer/cli.h): `jwm train` (trainer/train.h) and `jwm study`
// (trainer/study.h).
#include <fmt/format.h>
#include <yaml-cpp/yaml.h>

#include <cstdio>
#include <filesystem>
#include <nlohmann/json.hpp>

#include "base/check.h"
#include "base/file_identity.h"
#include "base/cli_checks.h"
#include "comm/comm.h"
#include "model/predictor.h"
#include "trainer/cli.h"
#include "model/threads.h"

#include <CLI/CLI.hpp>
#include "data/feature_cache.h"
#include "trainer/eval_ranks.h"
#include "trainer/study.h"
#include "trainer/train.h"

namespace jwm {

namespace {
struct TrainArgs {
  std::string config, run_dir;
  std::vector<std::string> sets;
  bool resume = false, debug = false, quiet = false, trust_unverified = false;
  int64_t stop_after_steps = -1;
  int eval_ranks = 0;
  std::string encoder_weights;
};

// Note [Launch agreement] (comm/comm.h): the options that shape a training job, first as given, then as resolved
// (config, eval section).
void train_agree_launch(const Comm& comm, const nlohmann::json& mine) {
  std::vector<std::pair<std::string, std::string>> kv;
  for (auto it = mine.begin(); it != mine.end(); ++it) kv.emplace_back(it.key(), it->dump());
  comm_agree_options(comm, "train", kv);
}

void train_cli_run(const TrainArgs& a) {
  MpiSession session(nullptr, nullptr);
  Comm comm;
  // Note [Threads per rank]; the layout is printed with the training line, once the inputs have been checked
  threads_per_rank_apply(comm.node_size());
  train_agree_launch(comm, {{"--eval-ranks", a.eval_ranks},
                            {"--resume", a.resume},
                            {"--debug", a.debug},
                            {"--stop-after-steps", a.stop_after_steps},
                            {"--run-dir", a.run_dir},
                            {"--config given", !a.config.empty()},
                            {"--encoder-weights", a.encoder_weights}});
  // checked before anything else, on every rank alike (the same arguments everywhere: agreed above)
  eval_ranks_check(a.eval_ranks, comm.size());
  RunConfig rc;
  YAML::Node eval_section;  // the config's `eval` section; a resumed run without --config: <run>/eval/config.json
  std::string eval_where;
  if (a.config.empty()) {
    JWM_CHECK(a.resume, "train: --config is required (only --resume may take the run directory's config.json)");
    const std::string cpath = a.run_dir + "/config.json";
    const std::string text = file_read_all("--resume without --config: run config", cpath);
    nlohmann::json j;
    try {
      j = nlohmann::json::parse(text);
    } catch (const std::exception& e) {
      JWM_FAIL("{}: corrupt JSON: {}", cpath, e.what());
    }
    JWM_CHECK(a.sets.empty(), "train: --set needs --config (a resumed run keeps its config)");
    rc = run_config_from_json(j, cpath);
    const std::string epath = a.run_dir + "/eval/config.json";
    if (a.eval_ranks > 0 && std::filesystem::exists(epath)) {
      try {
        eval_section = YAML::Load(file_read_all("evaluation config", epath));
      } catch (const YAML::Exception& e) {
        JWM_FAIL("{}: cannot parse: {}", epath, e.what());
      }
      eval_where = epath;
    }
  } else {
    const YAML::Node root = run_config_yaml(a.config, a.sets);
    rc = run_config_from_yaml(root, a.config);
    if (root["eval"]) eval_section = root["eval"];
    eval_where = a.config;
  }
  if (a.debug) run_config_apply_debug(rc);
  // By identity: a --config or data.cache that is one of the files the run writes would be overwritten.
  // (A resumed run reads config.json rather than writing it.)
  std::vector<std::string> written{"norm_stats.json", "train.jsonl", "val.jsonl", "epochs.csv", "epochs.jsonl"};
  if (!a.resume) written.push_back("config.json");
  file_check_dir_not_input("--run-dir", a.run_dir, written, {{"--config", a.config}, {"data.cache", rc.cache}});
  EvalRanksOptions eo;
  eo.ranks = a.eval_ranks, eo.encoder_weights = a.encoder_weights;
  if (a.eval_ranks > 0) {
    const std::string cache_env = FeatureCacheReader(rc.cache).info().env;
    eo.eval = eval_ranks_config(eval_section, cache_env, rc, eval_where.empty() ? "train" : eval_where);
  }
  {
    nlohmann::json ev = a.eval_ranks > 0 ? eval_config_to_json(eo.eval) : nlohmann::json();
    if (a.eval_ranks > 0) ev["memory_mb"] = eo.eval.memory_mb;
    train_agree_launch(comm, {{"the resolved config (--config, --set)", run_config_hash(rc)}, {"the eval section", ev}});
  }
  TrainOptions o;
  o.run_dir = a.run_dir;
  o.resume = a.resume;
  o.trust_unverified = a.trust_unverified;
  o.progress = !a.quiet;
  o.stop_after_steps = a.stop_after_steps;
  const TrainSummary s = train_with_eval_ranks(comm, rc, o, eo);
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
  t->add_flag("--trust-unverified", ta->trust_unverified,
              "--resume from a checkpoint without checksums.json (written before checksums existed): read it with "
              "its own checks only; without this flag it is refused");
  t->add_flag("--debug", ta->debug, "Shrink the run to seconds (depth <= 2, 2 epochs x 4 iterations, batch <= 4)");
  t->add_flag("--quiet,--no-progress", ta->quiet, "No progress output");
  t->add_option("--stop-after-steps", ta->stop_after_steps,
                "Testing: stop as if preempted after this many steps (checkpoint, exit 0)")
      ->check(cli_int_in(0, INT64_MAX, -1));
  t->add_option("--eval-ranks", ta->eval_ranks,
                 "The last K ranks evaluate each epoch's checkpoint (the config's eval section; default 8 episodes of "
                 "the cache's task) while the others train; rows in <run-dir>/eval/epochs.csv")
      ->capture_default_str();
  t->add_option("--encoder-weights", ta->encoder_weights,
                "DINO encoder weights for the evaluation ranks, if the cache's encoder needs them");
  t->callback([ta] { train_cli_run(*ta); });

  auto so = std::make_shared<StudyOptions>();
  CLI::App* st = app.add_subcommand(
      "study", "Train and evaluate a grid of configs x seeds from a study spec (configs/studies/), resumably; "
               "DIR/study.csv, findings.md and a bar chart per axis (docs/studies.md)");
  st->add_option("--spec", so->spec, "study spec YAML (base config, axes, seeds, evaluation, metrics)")->required();
  st->add_option("--out", so->out, "study directory (runs/, evals/, logs/, study.csv, findings.md, <axis>.png)");
  st->add_option("--cell", so->cell, "run only cell i (a Slurm array task: slurm/study.sbatch), then aggregate if "
                                     "every cell is done")
      ->check(cli_int_in(0, INT64_MAX, -1));
  st->add_flag("--count", so->count, "print the number of cells (trainings) and exit: the size of the job array");
  st->add_option("--launcher", so->launcher, "command prefix of each jwm train and jwm eval ({ranks}: the spec's "
                                             "train.ranks); under Slurm: 'srun --mpi=pmix --kill-on-bad-exit=1'")
      ->capture_default_str();
  st->add_option("--jwm", so->jwm, "the jwm executable the children run (default: this one)");
  st->callback([so] { study_run(*so); });

}

}  // namespace jwm
