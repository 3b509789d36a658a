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
