// mpi_grad_reduce.cpp — run under `mpirun -n 2`: the overlapped chunked all-reduce gives the rank mean for
// any segment order and chunk size, with work done between ready() calls; bad tilings are errors.
#include <gtest/gtest.h>

#include <random>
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
  for (int64_t chunk : {int64_t(1), int64_t(64), int64_t(1000), int64_t(1) << 20}) {
    std::vector<float> g(n);
    for (int64_t i = 0; i < n; ++i) g[std::size_t(i)] = value(comm.rank(), i);
    GradAllreduce red(comm, g.data(), n, chunk);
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
    for (int64_t i = 0; i < n; ++i) {
      double mean = 0;
      for (int r = 0; r < comm.size(); ++r) mean += value(r, i);
      mean /= comm.size();
      ASSERT_NEAR(g[std::size_t(i)], mean, 1e-5 * (1 + std::fabs(mean))) << "chunk " << chunk << " i " << i;
    }
  }
}

TEST(GradAllreduce, RejectsGapsAndOverlaps) {
  Comm comm;
  std::vector<float> g(100, 1.0f);
  {
    GradAllreduce red(comm, g.data(), 100);
    red.ready(50, 100);
    red.ready(0, 40);
    EXPECT_NE(test::error_of([&] { red.finish(); }).find("gap or overlap at 40"), std::string::npos);
  }
  {
    GradAllreduce red(comm, g.data(), 100);
    EXPECT_NE(test::error_of([&] { red.ready(90, 101); }).find("outside [0, 100)"), std::string::npos);
    red.ready(0, 100);
    red.finish();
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
