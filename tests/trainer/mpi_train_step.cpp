// mpi_train_step.cpp — run under `mpirun -n 2` and `-n 3`: the data-parallel step on each rank's share of a
// global batch gives the same averaged gradient and, after several steps, the same parameters as ONE process
// on the whole global batch (computed on every rank through a size-1 sub-communicator); and the progress
// thread's reduction (training.reduce_progress: thread) gives the same bits as the caller-driven one.
//
// Tolerance: the two runs differ only in summation order — per-rank means of G/w samples then the mean over
// ranks versus one mean over G — i.e. float32 rounding, ~1e-7 relative per reduction. The gradient is
// compared at 1e-5 relative (L2). AdamW's early updates are ≈ lr·m/√v, so parameters can differ by a few
// float32 ulps of the update per step: compared at 1e-3·lr absolute after 4 steps (lr = 5e-4).
#include <gtest/gtest.h>

#include <cmath>
#include <limits>
#include <random>

#include "comm/comm.h"
#include "trainer/step.h"

using namespace jwm;

namespace {

PredictorConfig cfg_of(const char* variant) {
  PredictorConfig c;
  c.variant = variant;
  c.encoder_dim = 8, c.embed_dim = 24, c.depth = 2, c.heads = 2, c.mlp_hidden = 32, c.frames = 4;
  c.grid_h = 2, c.grid_w = 3, c.action_dim = 4, c.action_embed_dim = 4, c.proprio = ProprioMode::feature;
  c.proprio_dim = 2, c.proprio_embed_dim = 4;
  predictor_config_finalize(c);
  return c;
}

Batch global_batch(const PredictorConfig& c, int64_t G, int64_t T, uint64_t seed) {
  Batch b;
  b.B = G, b.T = int(T), b.N = int(c.N), b.E = int(c.encoder_dim), b.A = int(c.action_dim), b.Q = int(c.proprio_dim);
  std::mt19937_64 g(seed);
  std::normal_distribution<float> nd(0, 1);
  b.z.resize(std::size_t(G * T * c.N * c.encoder_dim));
  b.a.resize(std::size_t(G * T * c.action_dim));
  b.q.resize(std::size_t(G * T * c.proprio_dim));
  for (auto* v : {&b.z, &b.a, &b.q})
    for (auto& x : *v) x = nd(g);
  return b;
}

Batch slice(const Batch& g, int64_t from, int64_t n) {
  Batch b = g;
  b.B = n;
  auto cut = [&](std::vector<float>& v, const std::vector<float>& src) {
    const std::size_t per = src.size() / std::size_t(g.B);
    v.assign(src.begin() + std::ptrdiff_t(from * per), src.begin() + std::ptrdiff_t((from + n) * per));
  };
  cut(b.z, g.z), cut(b.a, g.a), cut(b.q, g.q);
  return b;
}

TEST(DataParallel, EqualsOneProcessOnTheGlobalBatch) {
  Comm world;
  {
    const Comm solo = world.split(world.rank(), 0);
    const int64_t G = 6, T = 4, steps = 4;  // G divisible by 1, 2, 3
    for (const char* variant : {"adaln", "feature_rope"}) {
      const PredictorConfig c = cfg_of(variant);
      RunConfig rc;
      rc.predictor = c;
      rc.data.train.frames = int(T);
      rc.training.reduce_chunk = 1024;  // several chunks per block: exercises the overlap path
      auto wd = predictor_weights_make<float>(c, true, 7);
      auto ws = predictor_weights_make<float>(c, true, 7);
      auto wt = predictor_weights_make<float>(c, true, 7);
      TrainStep dp(world, rc, wd, G / world.size());
      TrainStep single(solo, rc, ws, G);
      RunConfig rct = rc;
      rct.training.reduce_progress = ReduceProgress::thread;  // the progress thread drives the same chunks: same bits
      TrainStep dpt(world, rct, wt, G / world.size());
      for (int64_t k = 0; k < steps; ++k) {
        const Batch gb = global_batch(c, G, T, 100 + uint64_t(k));
        const StepResult rd = dp.run(slice(gb, world.rank() * (G / world.size()), G / world.size()), k, 100);
        const StepResult rs = single.run(gb, k, 100);
        const StepResult rt = dpt.run(slice(gb, world.rank() * (G / world.size()), G / world.size()), k, 100);
        EXPECT_EQ(rt.loss.total, rd.loss.total) << variant << " step " << k;
        EXPECT_NEAR(rd.loss.total, rs.loss.total, 1e-5 * rs.loss.total) << variant << " step " << k;
        EXPECT_EQ(rd.loss.rollout_t, rs.loss.rollout_t);
        if (k == 0) {  // the clipped averaged gradient is still in the arenas
          double num = 0, den = 0;
          for (std::size_t i = 0; i < ws.grads.size(); ++i) {
            const double d = double(wd.grads[i]) - double(ws.grads[i]);
            num += d * d, den += double(ws.grads[i]) * double(ws.grads[i]);
          }
          EXPECT_LE(std::sqrt(num / den), 1e-5) << variant;
          EXPECT_NEAR(rd.grad_norm, rs.grad_norm, 1e-5 * rs.grad_norm);
        }
      }
      float worst = 0;
      for (std::size_t i = 0; i < ws.params.size(); ++i) worst = std::max(worst, std::fabs(wd.params[i] - ws.params[i]));
      for (std::size_t i = 0; i < wd.params.size(); ++i)
        ASSERT_EQ(wt.params[i], wd.params[i]) << variant << ": progress thread vs calls, parameter " << i;
      EXPECT_LE(worst, 1e-3f * float(rc.optim.lr)) << variant << " after " << steps << " steps, " << world.size()
                                                   << " ranks";
      // and training moved the parameters by far more than that
      const auto w0 = predictor_weights_make<float>(c, false, 7);
      float moved = 0;
      for (std::size_t i = 0; i < ws.params.size(); ++i) moved = std::max(moved, std::fabs(ws.params[i] - w0.params[i]));
      EXPECT_GT(moved, 0.5f * float(rc.optim.lr));
    }
  }
}

// The overlapped chunked reduction (TrainStep's, both progress modes) against ONE blocking MPI_Allreduce of the
// same per-rank gradients, tensor by tensor: each rank's unreduced gradient is its step on the same slice through
// a size-1 communicator; clipping is off so the arena holds the averaged gradient itself. At 2 ranks every
// algorithm computes a + b (float addition commutes): equal bit for bit. At 3+ ranks the association of the sum
// may differ between MPI's blocking and non-blocking algorithms: each element within 2(p − 1)·ε·Σ|g_r| / p, the
// bound for two orders of a p-term float sum (a misplaced, missing or doubled chunk is off by a whole term).
TEST(DataParallel, OverlappedReductionEqualsOneBlockingAllreducePerTensor) {
  Comm world;
  {
    const Comm solo = Comm::self();
    const int64_t B = 2, T = 4;
    const PredictorConfig c = cfg_of("adaln");
    for (const ReduceProgress progress : {ReduceProgress::calls, ReduceProgress::thread}) {
      RunConfig rc;
      rc.predictor = c;
      rc.data.train.frames = int(T);
      rc.optim.clip_grad = 0;
      rc.training.reduce_chunk = 300;  // not a divisor of the tensor sizes: chunks straddle tensor boundaries
      rc.training.reduce_progress = progress;
      auto wd = predictor_weights_make<float>(c, true, 7);
      auto wl = predictor_weights_make<float>(c, true, 7);
      TrainStep dp(world, rc, wd, B);
      TrainStep local(solo, rc, wl, B);
      const Batch gb = global_batch(c, B * world.size(), T, 300);
      const Batch mine = slice(gb, world.rank() * B, B);
      dp.run(mine, 0, 100);
      local.run(mine, 0, 100);
      std::vector<float> ref = wl.grads, mag(wl.grads.size());
      for (std::size_t i = 0; i < mag.size(); ++i) mag[i] = std::fabs(wl.grads[i]);
      world.allreduce_sum(ref.data(), ref.size());  // one blocking MPI_Allreduce of the whole arena
      world.allreduce_sum(mag.data(), mag.size());
      const float inv = 1.0f / float(world.size());  // the one scaling GradAllreduce::finish applies
      const double eps = std::numeric_limits<float>::epsilon();
      int64_t nonzero = 0;
      for (const auto& e : wd.table.entries) {
        int64_t off = 0;
        double worst = 0;
        for (int64_t i = 0; i < e.numel; ++i) {
          const std::size_t k = std::size_t(e.offset + i);
          const float want = ref[k] * inv;
          nonzero += want != 0;
          if (world.size() == 2) {
            if (wd.grads[k] != want && !off) off = i + 1;
          } else {
            const double d = std::fabs(double(wd.grads[k]) - double(want)), bound = 2.0 * (world.size() - 1) * eps * mag[k] * inv;
            worst = std::max(worst, d / std::max(bound, 1e-30));
            if (d > bound && !off) off = i + 1;
          }
        }
        EXPECT_EQ(off, 0) << reduce_progress_name(progress) << ": tensor " << e.name << " element " << off - 1 << " differs from the blocking "
                          << "all-reduce (worst " << worst << " of the bound)";
      }
      EXPECT_GT(nonzero, int64_t(wd.grads.size() / 2)) << "the gradient is mostly zero: the comparison is vacuous";
    }
  }
}

}  // namespace

int main(int argc, char** argv) {
  MpiSession session(&argc, &argv);
  ::testing::InitGoogleTest(&argc, argv);
  Comm world;
  if (world.rank() != 0) ::testing::GTEST_FLAG(output) = "";
  int rc = RUN_ALL_TESTS();
  return static_cast<int>(world.allreduce_max(int64_t(rc)));
}
