// cli.cpp — the eval library's subcommands: `jwm gen-data`, `jwm env-replay`, and the planning commands of plan/.
#include <CLI/CLI.hpp>
#include <fmt/format.h>
#include <fmt/ranges.h>

#include <memory>

#include "comm/comm.h"
#include "base/cli_checks.h"
#include "eval/cli.h"
#include "eval/datagen/datagen.h"
#include "eval/envs/env.h"
#include "eval/plan/plan_cli.h"
#include "eval/probe/probe.h"
#include "eval/replay.h"

namespace jwm {

void eval_register_cli(CLI::App& app) {
  plan_register_cli(app);
  {
    auto o = std::make_shared<DatagenOptions>();
    auto quiet = std::make_shared<bool>(false);
    CLI::App* c = app.add_subcommand("gen-data", "Generate a trajectory dataset (random policy / scripted expert); MPI-parallel over episodes");
    c->add_option("--env", o->env, fmt::format("{}", fmt::join(env_names(), " | ")))->required();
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
  {
    auto o = std::make_shared<ProbeOptions>();
    auto readouts = std::make_shared<std::string>("ridge,mlp");
    CLI::App* c = app.add_subcommand(
        "probe", "State probes: how well ridge and MLP readouts recover the simulator state from a cache's features "
                 "(held-out episodes), and from a checkpoint's k-step predictions (docs/probes.md)");
    c->add_option("--cache", o->cache, "feature cache (jwm cache); its frames are the readouts' inputs")->required();
    c->add_option("--data", o->data, "read the state from this trajectory file instead of the cache's copy (it must be "
                  "the dataset the cache was built from)");
    c->add_option("--out", o->out, "output directory: probe.csv, probe.png")->required();
    c->add_option("--task", o->task, "target set: wall, pointmaze, pusht, tabletop-reach, tabletop-reach-wall "
                  "(default: the cache's env)");
    c->add_option("--readouts", *readouts, "comma-separated: ridge, mlp")->capture_default_str();
    c->add_option("--val-fraction", o->val_fraction, "held-out fraction of the episodes (default: the checkpoint's "
                  "validation split, else 0.1)")->check(cli_real_in(0, 1));
    c->add_option("--seed", o->seed, "episode split seed (default: the checkpoint's data.seed, else 234)")
        ->check(cli_int_in(0, INT64_MAX));
    c->add_option("--stride", o->stride, "use every stride-th frame (and context start) of each episode")
        ->capture_default_str()->check(cli_int_in(1, 1000000));
    auto* ck = c->add_option("--checkpoint", o->checkpoint, "also probe this checkpoint's k-step predictions on the "
                             "held-out episodes (readouts fit on true features)");
    c->add_option("--k", o->k, "with --checkpoint: unroll steps 1..k")->capture_default_str()->check(cli_int_in(1, 6))
        ->needs(ck);
    c->add_option("--window", o->window, "with --checkpoint: predictor context window W^p")->capture_default_str()
        ->check(cli_int_in(1, 4096))->needs(ck);
    c->add_option("--memory-gb", o->memory_gb, "refuse a run whose frames and ridge system need more memory")
        ->capture_default_str()->check(cli_real_in(1e-6, 1e6));
    c->add_option("--mlp-hidden", o->mlp_options.hidden, "MLP readout: hidden width")->capture_default_str()
        ->check(cli_int_in(1, 65536));
    c->add_option("--mlp-epochs", o->mlp_options.epochs, "MLP readout: epochs (the best on the inner split is kept)")
        ->capture_default_str()->check(cli_int_in(1, 100000));
    c->add_option("--mlp-batch", o->mlp_options.batch, "MLP readout: rows per step")->capture_default_str()
        ->check(cli_int_in(1, 1000000));
    c->add_option("--mlp-lr", o->mlp_options.lr, "MLP readout: AdamW learning rate")->capture_default_str()
        ->check(cli_real_in(1e-8, 1));
    c->add_option("--mlp-wd", o->mlp_options.weight_decay, "MLP readout: AdamW weight decay")->capture_default_str()
        ->check(cli_real_in(0, 1));
    c->add_option("--mlp-seed", o->mlp_options.seed, "MLP readout: init and batch-order seed")->capture_default_str()
        ->check(cli_int_in(0, INT64_MAX));
    c->add_flag("--trust-unverified", o->trust_unverified, "read a checkpoint without checksums.json");
    c->add_flag("--quiet,--no-progress", o->quiet, "no progress lines on stderr");
    c->callback([o, readouts] {
      ProbeOptions opts = *o;
      opts.ridge = opts.mlp = false;
      std::size_t b = 0;
      while (b <= readouts->size()) {
        const std::size_t e = std::min(readouts->find(',', b), readouts->size());
        const std::string r = readouts->substr(b, e - b);
        JWM_CHECK(r == "ridge" || r == "mlp", "--readouts '{}': unknown readout '{}': expected ridge, mlp or both",
                  *readouts, r);
        (r == "ridge" ? opts.ridge : opts.mlp) = true;
        b = e + 1;
      }
      const std::vector<ProbeRow> rows = probe_run(opts);
      std::printf("%s-> %s/probe.csv, %s/probe.png\n", probe_table(rows).c_str(), opts.out.c_str(), opts.out.c_str());
    });
  }
}

}  // namespace jwm
