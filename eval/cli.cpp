// cli.cpp — the eval library's subcommands: `jwm gen-data`, `jwm env-replay`, and the planning commands of plan/.
#include <CLI/CLI.hpp>
#include <fmt/format.h>

#include <memory>

#include "comm/comm.h"
#include "base/cli_checks.h"
#include "eval/cli.h"
#include "eval/datagen/datagen.h"
#include "eval/plan/plan_cli.h"
#include "eval/replay.h"

namespace jwm {

void eval_register_cli(CLI::App& app) {
  plan_register_cli(app);
  {
    auto o = std::make_shared<DatagenOptions>();
    auto quiet = std::make_shared<bool>(false);
    CLI::App* c = app.add_subcommand("gen-data", "Generate a trajectory dataset (random policy / scripted expert); MPI-parallel over episodes");
    c->add_option("--env", o->env, "wall | pointmaze | pusht | tabletop")->required();
    c->add_option("--out", o->out, "output .h5 file (or a directory for --format droid)")->required();
    c->add_option("--format", o->format, "h5 (trajectory format) or droid (tabletop only)")->capture_default_str();
    c->add_option("--episodes", o->episodes, "number of episodes (-1: the reference size)")->capture_default_str()->check(cli_int_in(1, 10000000, -1));
    c->add_option("--steps", o->steps, "frames per episode (-1: the env's reference length)")->capture_default_str()->check(cli_int_in(2, 1000000, -1));
    c->add_option("--seed", o->seed, "dataset seed")->capture_default_str()->check(cli_int_in(0, INT64_MAX));
    c->add_option("--render-size", o->render_size, "square frame size (-1: the env's native size)")->capture_default_str()->check(cli_int_in(1, 2048, -1));
    c->add_option("--noise", o->noise, "scripted-expert action noise (-1: the env's default schedule)")->capture_default_str()->check(cli_real_in(0, 1000, -1));
    c->add_flag("--quiet,--no-progress", *quiet, "No progress bar");
    c->callback([o, quiet] {
      MpiSession mpi(nullptr, nullptr);
      Comm comm;
      DatagenOptions opts = *o;
      opts.progress = !*quiet && comm.is_root();
      datagen_run(comm, opts);
    });
  }
  {
    auto o = std::make_shared<ReplayOptions>();
    auto init = std::make_shared<std::string>();
    auto seed = std::make_shared<int64_t>(-1);
    CLI::App* c = app.add_subcommand("env-replay", "Step an environment through a CSV of actions; write visited states (CSV) and frames");
    c->add_option("--env", o->env, "environment name")->required();
    c->add_option("--init-state", *init, "initial state \"x,y,...\" (the env's full state)");
    c->add_option("--seed", *seed, "start from env.reset(seed) instead of --init-state")->check(cli_int_in(0, INT64_MAX));
    c->add_option("--actions", o->actions_csv, "CSV, one env action per row (optional header)")->required();
    c->add_option("--out", o->out_csv, "states CSV to write")->required();
    c->add_option("--frames", o->frames_mp4, "also write the frames as an mp4 video");
    c->add_option("--frames-dir", o->frames_dir, "also write the frames as PNGs into this directory");
    c->add_option("--render-size", o->render_size, "square frame size (-1: native)")->capture_default_str()->check(cli_int_in(1, 2048, -1));
    c->callback([o, init, seed] {
      ReplayOptions opts = *o;
      JWM_CHECK(init->empty() || *seed < 0, "env-replay: give either --init-state or --seed, not both");
      if (!init->empty()) opts.init_state = replay_parse_list(*init, "--init-state");
      if (*seed >= 0) opts.seed = static_cast<uint64_t>(*seed);
      replay_run(opts);
    });
  }
}

}  // namespace jwm
