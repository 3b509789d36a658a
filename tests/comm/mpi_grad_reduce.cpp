// mpi_grad_reduce.cpp — run under `mpirun -n 1/2/3`: the overlapped chunked all-reduce gives the rank mean for
// any segment order and chunk size, with work done between ready() calls, whether the caller drives MPI or the
// progress thread does (bit-identical results); bad tilings are errors in both modes.
#include <gtest/gtest.h>

#include <chrono>
#include <cmath>
#include <random>
#include <thread>
#include <vector>

#include "comm/comm.h"
#include "comm/grad_reduce.h"
#include "tests/test_util.h"

using namespace jwm;

namespace {

// rank-dependent, non-dyadic values so a missing or double-counted chunk changes the mean
float value(int rank, int64_t i) { return float((i % 97) * 0.37 + rank * 1.25 + (i % 5) * rank * 0.1); }

TEST(GradAllreduce, MeanForAnySegmentOrderAndChunk) {
  Comm comm;
  const int64_t n = 10007;
  for (ReduceProgress mode : {ReduceProgress::calls, ReduceProgress::thread})
  for (int64_t chunk : {int64_t(1), int64_t(64), int64_t(1000), int64_t(1) << 20}) {
    std::vector<float> g(n);
    for (int64_t i = 0; i < n; ++i) g[std::size_t(i)] = value(comm.rank(), i);
    GradAllreduce red(comm, g.data(), n, chunk, mode);
    // backward order: the tail first, then segments towards the front (like head, blocks, embeddings)
    const int64_t cuts[] = {0, 13, 3000, 3001, 7777, n};
    for (int s = 4; s >= 0; --s) {
      red.ready(cuts[s], cuts[s + 1]);
      volatile double busy = 0;
      for (int k = 0; k < 20000; ++k) busy = busy + k * 1e-9;  // compute between segments
      red.progress();
    }
    const GradReduceStats st = red.finish();
    EXPECT_EQ(st.floats, n);
    EXPECT_EQ(st.chunks, (3000 - 13 + chunk - 1) / chunk + 1 + (7777 - 3001 + chunk - 1) / chunk +
                             (n - 7777 + chunk - 1) / chunk + (13 + chunk - 1) / chunk);
    for (int64_t i = 0; i < n; ++i) {
      double mean = 0;
      for (int r = 0; r < comm.size(); ++r) mean += value(r, i);
      mean /= comm.size();
      ASSERT_NEAR(g[std::size_t(i)], mean, 1e-5 * (1 + std::fabs(mean))) << "chunk " << chunk << " i " << i;
    }
  }
}

TEST(GradAllreduce, ThreadModeEqualsCallsModeBitForBitOverSteps) {
  Comm comm;
  const int64_t n = 70001, chunk = 4096;
  std::vector<float> a(n), b(n);
  GradAllreduce ra(comm, a.data(), n, chunk, ReduceProgress::calls);
  GradAllreduce rb(comm, b.data(), n, chunk, ReduceProgress::thread);
  for (int step = 0; step < 3; ++step) {  // the thread idles between steps and serves the next one
    for (int64_t i = 0; i < n; ++i) a[std::size_t(i)] = b[std::size_t(i)] = value(comm.rank() + step, i) / 3.0f;
    for (auto* r : {&ra, &rb}) {
      r->ready(50000, n);
      r->ready(20000, 50000);
      r->progress();
      r->ready(0, 20000);
      const GradReduceStats st = r->finish();
      EXPECT_EQ(st.floats, n);
      EXPECT_LE(st.chunks_done_before_finish, 1.0);
    }
    for (int64_t i = 0; i < n; ++i) ASSERT_EQ(a[std::size_t(i)], b[std::size_t(i)]) << "step " << step << " i " << i;
  }
}

// The reduction overlaps: chunks every rank has started complete before finish(), when the caller keeps calling
// progress() (calls mode) or the progress thread polls (thread mode), and finish() reports them. The first segment
// is 4 chunks of 10; every rank waits (up to 20 s) until they are done before readying the rest, so finish() must
// see at least 4/10. Fails if progress() does not drive MPI, if the thread does not poll, or if chunks are only
// started in finish().
TEST(GradAllreduce, ChunksCompleteBeforeFinish) {
  Comm comm;
  const int64_t n = 40000, chunk = 4096, first = 4 * chunk;  // segment [n − first, n): 4 chunks; the rest: 6
  for (ReduceProgress mode : {ReduceProgress::calls, ReduceProgress::thread}) {
    std::vector<float> g(n);
    for (int64_t i = 0; i < n; ++i) g[std::size_t(i)] = value(comm.rank(), i);
    GradAllreduce red(comm, g.data(), n, chunk, mode);
    red.ready(n - first, n);
    const auto t0 = std::chrono::steady_clock::now();
    while (comm.size() > 1 && red.chunks_done() < 4 && std::chrono::steady_clock::now() - t0 < std::chrono::seconds(20)) {
      red.progress();
      std::this_thread::sleep_for(std::chrono::microseconds(200));
    }
    if (comm.size() > 1) EXPECT_EQ(red.chunks_done(), 4) << "the started chunks did not complete before finish()";
    red.ready(0, n - first);
    const GradReduceStats st = red.finish();
    EXPECT_EQ(st.chunks, 10);
    EXPECT_GE(st.chunks_done_before_finish, 0.4) << (mode == ReduceProgress::calls ? "calls" : "thread");
    EXPECT_LE(st.chunks_done_before_finish, 1.0);
    EXPECT_EQ(red.chunks_done(), 0) << "finish() resets the count for the next step";
    for (int64_t i : {int64_t(0), n - first - 1, n - first, n - 1}) {
      double mean = 0;
      for (int r = 0; r < comm.size(); ++r) mean += value(r, i);
      EXPECT_NEAR(g[std::size_t(i)], mean / comm.size(), 1e-5 * (1 + std::fabs(mean)));
    }
  }
}

TEST(GradAllreduce, RejectsGapsAndOverlaps) {
  Comm comm;
  std::vector<float> g(100, 1.0f);
  for (ReduceProgress mode : {ReduceProgress::calls, ReduceProgress::thread}) {
    {  // the destructor completes the started chunks (thread mode: drains and joins the thread)
      GradAllreduce red(comm, g.data(), 100, 1 << 18, mode);
      red.ready(50, 100);
      red.ready(0, 40);
      EXPECT_NE(test::error_of([&] { red.finish(); }).find("gap or overlap at 40"), std::string::npos);
    }
    {
      GradAllreduce red(comm, g.data(), 100, 1 << 18, mode);
      EXPECT_NE(test::error_of([&] { red.ready(90, 101); }).find("outside [0, 100)"), std::string::npos);
      red.ready(0, 100);
      red.finish();
    }
  }
  EXPECT_NE(test::error_of([] { reduce_progress_parse("threads", "training.reduce_progress"); })
                .find("training.reduce_progress 'threads': expected calls or thread"),
            std::string::npos);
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
