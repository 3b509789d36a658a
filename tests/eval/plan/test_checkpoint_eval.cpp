// test_checkpoint_eval.cpp — checkpoint directory → planning world model → evaluation, the trainer's per-epoch hook
// (eval table rows), and the loud failures: encoder identity, context window, gradient planners through the unroll.
#include <gtest/gtest.h>

#include <filesystem>
#include <fstream>

#include "comm/comm.h"
#include "eval/plan/checkpoint_eval.h"
#include "eval/plan/plan_cli.h"
#include "model/encoder_pyramid.h"
#include "tests/test_util.h"

JWM_TEST_MPI_ENVIRONMENT()

using namespace jwm;
namespace fs = std::filesystem;

namespace {

// A small Wall model on the pyramid encoder's 8×8×12 features (random init: planning runs, success is not the point).
PredictorConfig small_cfg() {
  PredictorConfig c;
  c.grid_h = c.grid_w = 8, c.encoder_dim = 12, c.embed_dim = 24, c.depth = 1, c.heads = 2, c.proprio_embed_dim = 8;
  c.frames = 4;
  predictor_config_finalize(c, "test");
  return c;
}

struct TmpCkpt {
  fs::path root;
  std::string dir;
  TmpCkpt(const char* name, int train_frames = 4) {
    root = fs::temp_directory_path() / fmt::format("jwm_ckeval_{}_{}", name, getpid());
    fs::remove_all(root);
    dir = (root / "checkpoints" / "epoch-0003").string();
    fs::create_directories(dir);
    ModelCheckpointMeta m;
    m.encoder = pyramid_identity(PyramidConfig{});
    m.stats = plan_reference_stats("wall");
    m.frameskip = 5, m.train_frames = train_frames, m.epoch = 3, m.step = 120;
    model_checkpoint_write(dir, predictor_weights_make<float>(small_cfg(), false, 7), m);
  }
  ~TmpCkpt() { fs::remove_all(root); }
};

EvalConfig tiny_cfg() {
  EvalConfig c = eval_config_defaults("wall");
  c.episodes = 3, c.planner.samples = 16, c.planner.elites = 4, c.planner.iterations = 2;
  return c;
}

int count_lines(const fs::path& p) {
  std::ifstream in(p);
  int n = 0;
  for (std::string l; std::getline(in, l);) ++n;
  return n;
}

}  // namespace

TEST(CheckpointEval, EvaluatesACheckpointAndAppendsOneTableRowPerEpoch) {
  TmpCkpt ck("table");
  Comm comm;
  const std::string out = (ck.root / "eval" / "epoch-0003").string(), table = (ck.root / "eval_table.csv").string();
  const EvalSummary s = eval_checkpoint(comm, ck.dir, tiny_cfg(), out, table);
  EXPECT_EQ(s.episodes, 3);
  ASSERT_TRUE(fs::exists(fs::path(out) / "eval.csv"));
  EXPECT_EQ(count_lines(table), 2);  // header + epoch 3
  // a resumed evaluation of the same epoch neither reruns episodes nor repeats the row
  const EvalSummary again = eval_checkpoint(comm, ck.dir, tiny_cfg(), out, table);
  EXPECT_EQ(again.end_dist, s.end_dist);
  EXPECT_EQ(count_lines(table), 2);
  std::ifstream in(table);
  std::string header, row;
  std::getline(in, header), std::getline(in, row);
  EXPECT_EQ(header.rfind("epoch,step,checkpoint,episodes,episode_success", 0), 0u) << header;
  EXPECT_TRUE(header.ends_with(",ep_plan_time,seconds")) << header;
  EXPECT_TRUE(eval_table_has(table, 3));
  EXPECT_FALSE(eval_table_has(table, 2));
  EXPECT_EQ(row.rfind("3,120,", 0), 0u) << row;
  // same checkpoint, same config, fresh directory: identical per-episode results
  const std::string out2 = (ck.root / "eval2").string();
  eval_checkpoint(comm, ck.dir, tiny_cfg(), out2, "");
  const auto a = eval_read_records(out), b = eval_read_records(out2);
  ASSERT_EQ(a.size(), b.size());
  for (std::size_t i = 0; i < a.size(); ++i) EXPECT_EQ(a[i].final_state, b[i].final_state);
}

TEST(CheckpointEval, GradientPlannersBackpropagateThroughTheUnroll) {
  TmpCkpt ck("grad");
  Comm comm;
  for (const char* p : {"gd", "adam"}) {
    EvalConfig c = tiny_cfg();
    // a random model barely depends on the actions: noise off, and a GD step large enough to move the cost
    c.episodes = 1, c.planner.kind = planner_kind_parse(p), c.planner.gd_iterations = 4, c.planner.action_noise = 0;
    c.planner.lr = c.planner.kind == PlannerKind::gd ? 100.0 : 0.1;
    eval_checkpoint(comm, ck.dir, c, (ck.root / p).string(), "");
    const auto r = eval_read_records((ck.root / p).string());
    ASSERT_EQ(r.size(), 1u);
    ASSERT_EQ(r[0].costs.size(), 1u);
    ASSERT_EQ(r[0].costs[0].size(), 4u);  // one cost per GD iteration
    std::printf("%s costs: %.9g -> %.9g\n", p, r[0].costs[0].front(), r[0].costs[0].back());
    EXPECT_LT(r[0].costs[0].back(), r[0].costs[0].front()) << p;  // gradient steps lower the cost
  }
}

TEST(CheckpointEval, RefusesAnotherEncoderAndTooWideAWindow) {
  TmpCkpt ck("errors", 2);  // trained on 2-frame slices: W = 1
  Comm comm;
  EvalConfig c = tiny_cfg();  // W^p = 2
  EXPECT_NE(test::error_of([&] { plan_model_load(ck.dir, c); }).find("planning window W^p = 2: expected 1..1"),
            std::string::npos);
  c.window = 1;
  EXPECT_NO_THROW(plan_model_load(ck.dir, c));
  // a checkpoint trained on another encoder's features
  ModelCheckpoint m = model_checkpoint_read(ck.dir);
  PyramidConfig other;
  other.gain_power = 1;
  m.meta.encoder = pyramid_identity(other);
  EXPECT_NE(test::error_of([&] { plan_model_from_weights(m.w, m.meta, c); }).find("encoder mismatch"), std::string::npos);
}

#include "base/rng.h"
#include "data/hdf5_util.h"
#include "data/trajectory.h"
#include "eval/plan/action_score.h"
#include "eval/plan/rollout.h"
#include "eval/plan/unroll.h"

TEST(Rollout, WritesTheUnrollOfTheGivenInputs) {
  TmpCkpt ck("rollout");
  const PredictorConfig c = small_cfg();
  const int64_t B = 2, L = 3, V = c.N * c.encoder_dim, Pq = predictor_proprio_floats(c);
  std::vector<float> z(B * V), q(B * 2), a(B * L * c.action_dim);
  uint64_t st = 5;
  for (auto& v : z) v = float(rng_normal(st));
  for (auto& v : q) v = float(30 + 10 * rng_normal(st));
  for (auto& v : a) v = float(rng_normal(st));
  const std::string in = (ck.root / "in.h5").string(), out = (ck.root / "out.h5").string();
  {
    const h5::Loc f = h5::file_create(in);
    h5::dset_write(f, "z", {h5::Dtype::f32, {hsize_t(B), hsize_t(c.N), hsize_t(c.encoder_dim)}, {}, 0}, z.data());
    h5::dset_write(f, "q", {h5::Dtype::f32, {hsize_t(B), 2}, {}, 0}, q.data());
    h5::dset_write(f, "actions", {h5::Dtype::f32, {hsize_t(B), hsize_t(L), hsize_t(c.action_dim)}, {}, 0}, a.data());
  }
  rollout_run({ck.dir, in, out, 2});
  const h5::Loc f = h5::file_open(out, false);
  std::vector<float> vis(B * L * V), prop(B * L * Pq);
  h5::dset_read(f, "vis", h5::Dtype::f32, vis.data());
  h5::dset_read(f, "prop", h5::Dtype::f32, prop.data());
  // the same unroll through the free functions, candidate by candidate
  const ModelCheckpoint m = model_checkpoint_read(ck.dir);
  MatmulCtx mm;
  auto acts = predictor_acts_make<float>(c, 1, 2, false);
  UnrollScratch<float> scr;
  for (int64_t b = 0; b < B; ++b) {
    std::vector<float> sv((L + 1) * V), sp((L + 1) * Pq), qn(2);
    for (int k = 0; k < 2; ++k) qn[k] = (q[b * 2 + k] - m.meta.stats.proprio_mean[k]) / m.meta.stats.proprio_std[k];
    std::copy(z.begin() + b * V, z.begin() + (b + 1) * V, sv.begin());
    predictor_encode_proprio(mm, sp.data(), m.w, qn.data(), int64_t(1));
    predictor_unroll_forward(mm, acts, m.w, sv.data(), sp.data(), a.data() + b * L * c.action_dim, 1, L, 2, scr);
    for (int64_t i = 0; i < L * V; ++i) ASSERT_NEAR(vis[b * L * V + i], sv[V + i], 1e-4f * (1 + std::fabs(sv[V + i])));
    for (int64_t i = 0; i < L * Pq; ++i) ASSERT_NEAR(prop[b * L * Pq + i], sp[Pq + i], 1e-4f * (1 + std::fabs(sp[Pq + i])));
  }
  EXPECT_NE(test::error_of([&] { rollout_run({ck.dir, in, out, 4}); }).find("--window 4"), std::string::npos);
}

TEST(ActionScore, ProtocolRunsOnADroidLayoutDataset) {
  const fs::path root = fs::temp_directory_path() / fmt::format("jwm_ascore_{}", getpid());
  fs::remove_all(root);
  fs::create_directories(root / "ck");
  const std::string data = (root / "droid.h5").string();
  {
    TrajectoryInfo info;
    info.env = "droid", info.control_hz = 4, info.n_episodes = 2, info.action_dim = 7, info.proprio_dim = 7;
    info.state_dim = 7, info.height = info.width = 16;
    TrajectoryWriter w(data, info);
    uint64_t st = 9;
    for (int e = 0; e < 2; ++e) {
      Episode ep;
      ep.T = 6;
      ep.frames.resize(6 * 16 * 16 * 3);
      for (auto& p : ep.frames) p = uint8_t(rng_uniform_below(st, 256));
      ep.actions.resize(6 * 7), ep.proprio.resize(6 * 7), ep.state.resize(6 * 7);
      for (auto& v : ep.actions) v = float(0.02 * rng_normal(st));
      for (auto& v : ep.proprio) v = float(rng_normal(st));
      ep.state = ep.proprio;
      w.write_episode(e, ep);
    }
    w.finalize();
  }
  PredictorConfig c = small_cfg();
  c.action_dim = 7, c.proprio = ProprioMode::none;
  predictor_config_finalize(c, "droid test");
  ModelCheckpointMeta m;
  m.encoder = pyramid_identity(PyramidConfig{});
  m.stats = norm_stats_identity(7, 0);
  m.frameskip = 1, m.train_frames = 4;
  model_checkpoint_write((root / "ck").string(), predictor_weights_make<float>(c, false, 2), m);
  EvalConfig ec = eval_config_defaults("tabletop-reach");
  ec.act_steps = 1, ec.horizon = 3;
  PlanModel pm = plan_model_load((root / "ck").string(), ec);
  ActionScoreConfig ac = action_score_defaults();
  ac.episodes = 3, ac.planner.samples = 16, ac.planner.elites = 4, ac.planner.iterations = 2;
  Comm comm;
  TrajectoryReader val(data);
  const ActionScoreResult r = action_score_run(comm, *pm.wm, pm.stats, val, ac, (root / "out").string());
  ASSERT_EQ(r.episodes.size(), 3u);
  double sx = 0;
  for (const auto& e : r.episodes) {
    EXPECT_GE(e.err[0], 0);
    EXPECT_NEAR(e.err[3], e.err[0] + e.err[1] + e.err[2], 1e-9);
    EXPECT_LE(e.start, 2);  // 6 frames, clips of 4
    sx += e.err[0];
  }
  EXPECT_NEAR(r.mean_err_xyz, sx / 3, 1e-12);
  EXPECT_DOUBLE_EQ(r.score, action_score_from_error(r.mean_err_xyz));
  EXPECT_TRUE(fs::exists(root / "out" / "action_score.csv"));
  fs::remove_all(root);
}
