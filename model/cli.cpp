// cli.cpp — the model library's subcommand `jwm model-info` (config → parameter table and arena sizes).
#include <CLI/CLI.hpp>
#include <fmt/format.h>
#include <yaml-cpp/yaml.h>

#include <cstdio>

#include "base/check.h"
#include "base/cli_checks.h"
#include "base/file_identity.h"
#include "model/cli.h"
#include "model/predictor.h"
#include "model/predictor_plan.h"

namespace jwm {

namespace {
struct ModelInfoOpts {
  std::string config;
  int64_t batch = 8, candidates = 300, window = 2;
  double memory_mb = kPlanMemoryMb;
  bool tensors = false;
};

void model_info_run(const ModelInfoOpts& o) {
  const PredictorConfig c = predictor_config_load(o.config);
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
  // the planning forward runs the candidates in chunks (Note [One chunk rule], model/predictor_plan.h): the same
  // rule as jwm eval's unroll and jwm bench planner, so its arena is a chunk's
  const int64_t chunk = plan_chunk_choose(c, o.candidates, o.window, o.memory_mb);
  auto pc = predictor_acts_make<float>(c, chunk, o.window, false, /*allocate=*/false);
  std::printf("planning, chunked (%lld candidates per chunk, as jwm eval with memory_mb %g): %s\n", (long long)chunk,
              o.memory_mb,
              predictor_arena_summary(c, t.total, false, false, pc.floats, "planning chunk").c_str());
}
}  // namespace

void model_register_cli(CLI::App& app) {
  auto o = std::make_shared<ModelInfoOpts>();
  CLI::App* s = app.add_subcommand("model-info", "Print a predictor config's parameter table and arena sizes");
  s->add_option("--config", o->config, "YAML run config with a 'predictor' section")->required();
  s->add_option("--batch", o->batch, "training batch per rank")->capture_default_str()->check(cli_int_in(1, 1 << 20));
  s->add_option("--candidates", o->candidates, "CEM candidates evaluated at once")->capture_default_str()->check(cli_int_in(1, 1 << 20));
  s->add_option("--window", o->window, "predictor context window at planning time")->capture_default_str()->check(cli_int_in(1, 4096));
  s->add_option("--memory-mb", o->memory_mb, "planning-activation budget per rank (jwm eval's eval.memory_mb)")
      ->capture_default_str()
      ->check(CLI::Range(1e-6, 1e8));
  s->add_flag("--tensors", o->tensors, "list every tensor with shape, decay flag and offset");
  s->callback([o] { model_info_run(*o); });
}

}  // namespace jwm
