// droid.cpp — `jwm gen-data --env tabletop --format droid`: scripted reach/grasp/lift episodes of
// the tabletop arm at 4 fps, written in the DROID raw layout (droid_writer.h) for the offline
// action-score protocol.
//
// Episode i is generated from droid_episode_seed(seed, i) alone by rank i % W, and each rank writes its
// own episode directories, so the output is the same for any rank count. Everything goes to
// <out>.partial/ first; rank 0 writes episodes.csv and renames it to <out> only after every rank succeeded.
#include <filesystem>

#include "base/file_atomic.h"
#include "base/check.h"
#include "base/progress.h"
#include "base/rng.h"
#include "eval/datagen/datagen.h"
#include "eval/datagen/droid_writer.h"
#include "eval/envs/policy.h"
#include "eval/envs/tabletop_env.h"

namespace fs = std::filesystem;

namespace jwm {
namespace {

uint64_t droid_episode_seed(uint64_t seed, int64_t i) { return rng_seed_mix(seed ^ 0x64726f6964ull /* "droid" */, uint64_t(i)); }

// Serial numbers are the MP4 file stems and the extrinsics keys; DROID's are 8-digit ZED serials.
const std::vector<DroidCamera> kCams = {{"ext1", "11000001"}, {"ext2", "12000002"}, {"wrist", "13000003"}};
const char* kCamNames[3] = {"ext1", "ext2", "wrist"};

std::string episode_name(int64_t i) { return fmt::format("episode_{:06d}", i); }

void droid_write_episode(TabletopEnv& env, const fs::path& dir, uint64_t seed, int64_t i, const DatagenOptions& o,
                         int R, int64_t T) {
  const uint64_t es = droid_episode_seed(seed, i);
  env.reset(es & 0xffffffffull);
  uint64_t r = es;
  const double levels[4] = {0, 0.003, 0.006, 0.01};
  const double noise = o.noise >= 0 ? o.noise : levels[rng_mix(r++) % 4];
  TabletopGraspScript script(env, rng_mix(r++), noise);
  const std::string uuid = fmt::format("jwm_tabletop_s{}_e{:06d}", seed, i);
  DroidEpisodeWriter w((dir / episode_name(i)).string(), uuid, kCams, R, R, 4.0);
  std::vector<std::vector<uint8_t>> frames(3, std::vector<uint8_t>(static_cast<size_t>(R) * R * 3));  // (R, R, 3)
  std::vector<const uint8_t*> fp = {frames[0].data(), frames[1].data(), frames[2].data()};
  std::vector<std::array<double, 6>> extr(3);
  for (int64_t t = 0; t < T; ++t) {
    const auto pose = env.proprio();  // (7)
    for (int c = 0; c < 3; ++c) {
      env.render_camera(frames[c].data(), kCamNames[c], R, R);
      extr[c] = env.camera_pose(kCamNames[c]);
    }
    const auto a = script.act(env);
    const auto target = pose_apply_delta(pose, a);  // the commanded absolute pose (DROID's action/*)
    w.add_step(std::span(pose).first(6), pose[6], std::span(target).first(6), target[6], fp, extr);
    env.step(a);
  }
  w.finish(fmt::format(R"({{"generator": "jwm gen-data --env tabletop --format droid", "seed": {}, "episode": {},
 "episode_seed": {}, "noise_m": {}, "fps": 4, "task": "reach-grasp-lift"}})",
                       seed, i, es, noise));
}

}  // namespace

void datagen_droid_run(Comm& comm, const DatagenOptions& o) {
  JWM_CHECK(o.env == "tabletop", "gen-data: --format droid is only for --env tabletop (got '{}')", o.env);
  JWM_CHECK(!o.out.empty(), "gen-data: --out (the DROID root directory) is required");
  JWM_CHECK(o.episodes == -1 || o.episodes > 0, "gen-data: --episodes {}: expected a positive count", o.episodes);
  JWM_CHECK(o.steps == -1 || o.steps >= 5, "gen-data: --steps {}: DROID clips need at least 5 frames", o.steps);
  const int64_t N = o.episodes > 0 ? o.episodes : data_policy_reference_episodes("tabletop");
  const int64_t T = o.steps > 0 ? o.steps : 48;
  const int R = o.render_size > 0 ? o.render_size : 224;
  JWM_CHECK(R >= 16 && R <= 1024, "gen-data: --render-size {}: expected 16..1024 for DROID videos", R);
  const fs::path out(o.out), partial(file_partial_path(o.out));
  const int W = comm.size(), me = comm.rank();

  comm_run_agreed(comm, [&] {
    if (me != 0) return;
    JWM_CHECK(!fs::exists(out), "gen-data: --out {} already exists; remove it or choose another path", out.string());
    std::error_code ec;
    fs::remove_all(partial, ec);
    fs::create_directories(partial);
  });

  const std::string err = error_capture([&] {
    auto env = tabletop_make(TabletopTask::reach);
    ProgressBar bar(me == 0 && o.progress, "gen-data droid", N, "episodes", "ep/s");
    for (int64_t i = me; i < N; i += W) {
      droid_write_episode(*env, partial, o.seed, i, o, R, T);
      bar.set(std::min<int64_t>(N, (i / W + 1) * W));  // rank 0's view of the whole job
    }
  });
  try {
    comm.error_agree(err);
  } catch (const Error&) {  // every rank has stopped writing: rank 0 removes the unfinished directory
    if (me == 0) {
      std::error_code ec;
      fs::remove_all(partial, ec);
    }
    throw;
  }
  comm_run_agreed(comm, [&] {
    if (me != 0) return;
    // The episode list the official loader reads (it builds it with `find … -name trajectory.h5`).
    std::string csv;
    for (int64_t i = 0; i < N; ++i) csv += fs::absolute(out / episode_name(i)).string() + "\n";
    file_write_atomic((partial / "episodes.csv").string(), csv);
    file_publish(partial.string(), out.string(), /*dir=*/true);
  });
}

}  // namespace jwm
