// cli.cpp — the data library's subcommands: `jwm cache` (feature cache) and `jwm import-droid`.
#include <CLI/CLI.hpp>
#include <cstdlib>

#include "base/file_identity.h"
#include "base/cli_checks.h"
#include "comm/comm.h"
#include "data/cli.h"
#include "data/droid_import.h"
#include "data/feature_cache.h"
#include "data/feature_cache_build.h"
#include "model/encoder.h"

namespace jwm {
namespace {

struct CacheArgs {
  std::string data, out, encoder = "pyramid", weights, dtype = "fp32";
  int resolution = 0, compress = 0, batch = 32, grid = 0;
  int64_t stop_after = -1;
  bool quiet = false;
};

// The settings that shape the cache's content, as a command line. --out, --quiet and --stop-after are left
// out: they do not change the content, and a cache must be byte-identical however it was named or resumed.
std::string content_command(const CLI::App& app) {
  std::string s = "jwm " + app.get_name();
  for (const auto& o : app.get_options()) {
    if (o->count() == 0 || o->get_lnames().empty()) continue;
    const std::string name = o->get_lnames()[0];
    if (name == "out" || name == "quiet" || name == "stop-after" || name == "help") continue;
    s += " --" + name;
    if (o->get_expected_min() > 0)
      for (const auto& r : o->results()) s += " " + r;
  }
  return s;
}

void register_cache(CLI::App& app) {
  auto a = std::make_shared<CacheArgs>();
  CLI::App* c = app.add_subcommand("cache", "Encode every frame of a trajectory dataset into an HDF5 feature cache "
                                            "(MPI-parallel over episodes, resumable)");
  c->add_option("--data", a->data, "Trajectory dataset (.h5)")->required();
  c->add_option("--out", a->out, "Feature cache to write (.h5)")->required();
  c->add_option("--encoder", a->encoder, "Frozen encoder name")->capture_default_str();
  c->add_option("--weights", a->weights, "Weight file (model.safetensors) for DINO encoders");
  c->add_option("--resolution", a->resolution, "Encoder input resolution (0: the encoder's default)")->check(cli_int_in(1, 4096, 0));
  c->add_option("--grid", a->grid, "Token grid of the built-in pyramid encoder, grid x grid (0: its default 8)")
      ->check(cli_int_in(1, 64, 0));
  c->add_option("--dtype", a->dtype, "Feature storage: fp32, fp16 or bf16")->capture_default_str();
  c->add_option("--compress", a->compress, "Deflate level 0..9 of the feature datasets")->capture_default_str()->check(cli_int_in(0, 9));
  c->add_option("--batch", a->batch, "Frames per encoder call")->capture_default_str()->check(cli_int_in(1, 4096));
  c->add_option("--stop-after", a->stop_after,
                "Testing: stop (exit 1) after each rank encoded this many episodes; rerun to resume "
                "(also JWM_CACHE_STOP_AFTER)");
  c->add_flag("--quiet,--no-progress", a->quiet, "No progress bar or summary");
  c->callback([a, c] {
    MpiSession session(nullptr, nullptr);
    Comm comm;
    FeatureCacheOptions o;
    o.data = a->data;
    o.out = a->out;
    file_check_not_input("--out", a->out, {{"--data", a->data}, {"--weights", a->weights}});
    o.dtype = feature_dtype_parse(a->dtype);
    o.compress = a->compress;
    o.batch = a->batch;
    o.progress = !a->quiet;
    o.stop_after = a->stop_after;
    if (o.stop_after < 0)
      if (const char* s = std::getenv("JWM_CACHE_STOP_AFTER"); s && *s) o.stop_after = std::atoll(s);
    o.command = content_command(*c);
    EncoderOptions eo;
    eo.name = a->encoder;
    eo.weights = a->weights;
    eo.resolution = a->resolution;
    eo.grid = a->grid;
    std::unique_ptr<FrameEncoder> enc = encoder_make(eo);
    feature_cache_build(comm, *enc, o);
  });
}

void register_import_droid(CLI::App& app) {
  auto o = std::make_shared<DroidImportOptions>();
  auto quiet = std::make_shared<bool>(false);
  CLI::App* c = app.add_subcommand("import-droid", "Import DROID raw episodes (trajectory.h5 + MP4) into a trajectory dataset");
  c->add_option("--in", o->in, "Episode directory, a tree of them, or a list file of episode directories")->required();
  c->add_option("--out", o->out, "Trajectory dataset to write (.h5)")->required();
  c->add_option("--camera", o->camera, "Exterior camera: left (ext1) or right (ext2)")->capture_default_str();
  c->add_option("--fps", o->fps, "Target frame rate (step = ceil(video fps / fps))")->capture_default_str()->check(cli_real_in(1e-3, 1000));
  c->add_option("--size", o->size, "Resize frames to size x size (0: keep the video's size)")->capture_default_str()->check(cli_int_in(0, 4096));
  c->add_flag("--skip-bad", o->skip_bad, "Skip unreadable episodes (reported on stderr) instead of failing");
  c->add_flag("--quiet,--no-progress", *quiet, "No progress bar or summary");
  c->callback([o, quiet] {
    o->progress = !*quiet;
    droid_import(*o);
  });
}

}  // namespace

void data_register_cli(CLI::App& app) {
  register_cache(app);
  register_import_droid(app);
}

}  // namespace jwm
