// mpi_comm.cpp — every Comm collective, the point-to-point helpers and the error agreement, run under
// `mpirun -n 1`, `-n 2` and `-n 3`. Chunking (counts above max_chunk(), in production INT_MAX / 2) is tested
// with a small artificial chunk size, and the MPI calls it makes are counted through the PMPI profiling
// interface, so a test fails if the data is right but was not actually sent in chunks.
#include <gtest/gtest.h>

#include <algorithm>
#include <chrono>
#include <cstring>
#include <numeric>
#include <string>
#include <thread>
#include <vector>

#include "comm/comm.h"
#include "comm/mpi_detail.h"  // the test counts and makes MPI calls itself

using namespace jwm;

// ---- PMPI interposition: count the calls Comm makes ---------------------------------------------------
namespace {
int g_allreduce_calls = 0, g_bcast_calls = 0;
std::vector<int> g_bcast_counts;
}  // namespace

extern "C" int MPI_Allreduce(const void* s, void* r, int n, MPI_Datatype t, MPI_Op op, MPI_Comm c) {
  ++g_allreduce_calls;
  return PMPI_Allreduce(s, r, n, t, op, c);
}
extern "C" int MPI_Bcast(void* b, int n, MPI_Datatype t, int root, MPI_Comm c) {
  ++g_bcast_calls;
  g_bcast_counts.push_back(n);
  return PMPI_Bcast(b, n, t, root, c);
}

namespace {

void reset_counts() {
  g_allreduce_calls = g_bcast_calls = 0;
  g_bcast_counts.clear();
}

std::size_t ceil_div(std::size_t a, std::size_t b) { return (a + b - 1) / b; }

TEST(Comm, RankAndSize) {
  Comm c;
  int r = -1, n = -1;
  MPI_Comm_rank(MPI_COMM_WORLD, &r);
  MPI_Comm_size(MPI_COMM_WORLD, &n);
  EXPECT_EQ(c.rank(), r);
  EXPECT_EQ(c.size(), n);
  EXPECT_EQ(c.is_root(), r == 0);
  EXPECT_EQ(mpi_world_rank(), r);
  c.barrier();
}

TEST(Comm, AllreduceSumEveryTypeExact) {
  Comm c;
  const int W = c.size(), me = c.rank();
  std::vector<float> f(7);
  std::vector<double> d(7);
  std::vector<int64_t> i(7);
  for (int k = 0; k < 7; ++k) {
    f[k] = float(k + 1) * float(me + 1);  // Σ_r (k+1)(r+1) = (k+1)·W(W+1)/2, exact in float
    d[k] = 0.5 * k + me;
    i[k] = (int64_t(1) << 40) * me + k;  // beyond 32 bits
  }
  c.allreduce_sum(f.data(), f.size());
  c.allreduce_sum(d.data(), d.size());
  c.allreduce_sum(i.data(), i.size());
  const int64_t tri = int64_t(W) * (W + 1) / 2, rs = int64_t(W) * (W - 1) / 2;
  for (int k = 0; k < 7; ++k) {
    EXPECT_EQ(f[k], float((k + 1) * tri)) << k;
    EXPECT_EQ(d[k], 0.5 * k * W + double(rs)) << k;
    EXPECT_EQ(i[k], (int64_t(1) << 40) * rs + int64_t(k) * W) << k;
  }
  EXPECT_EQ(c.allreduce_sum(double(me) + 0.25), double(rs) + 0.25 * W);
  EXPECT_EQ(c.allreduce_max(int64_t(me) * 10 - 3), int64_t(W - 1) * 10 - 3);
  EXPECT_EQ(c.allreduce_min(int64_t(me) * 10 - 3), -3);
}

TEST(Comm, AllreduceChunksAboveMaxChunk) {
  Comm c;
  const int W = c.size(), me = c.rank();
  for (std::size_t chunk : {std::size_t(1), std::size_t(3), std::size_t(4), std::size_t(1000)}) {
    c.set_max_chunk(chunk);
    for (std::size_t n : {std::size_t(0), std::size_t(1), std::size_t(10), std::size_t(12)}) {
      std::vector<int64_t> v(n);
      for (std::size_t k = 0; k < n; ++k) v[k] = int64_t(k) * 100 + me;
      reset_counts();
      c.allreduce_sum(v.data(), n);
      for (std::size_t k = 0; k < n; ++k) ASSERT_EQ(v[k], int64_t(k) * 100 * W + int64_t(W) * (W - 1) / 2) << chunk << " " << n;
      // One MPI call per chunk (none on one rank: a sum over one rank is the identity).
      EXPECT_EQ(std::size_t(g_allreduce_calls), W > 1 ? ceil_div(n, chunk) : 0) << chunk << " " << n;
    }
    std::vector<float> f(11, float(me + 1));
    c.allreduce_sum(f.data(), f.size());
    for (float x : f) EXPECT_EQ(x, float(W * (W + 1) / 2));
  }
}

TEST(Comm, BcastFromEveryRootChunked) {
  Comm c;
  const int W = c.size(), me = c.rank();
  for (std::size_t chunk : {std::size_t(1), std::size_t(4), std::size_t(1) << 20}) {
    c.set_max_chunk(chunk);
    for (int root = 0; root < W; ++root) {
      std::vector<uint8_t> b(10);
      for (std::size_t k = 0; k < b.size(); ++k) b[k] = me == root ? uint8_t(17 * k + root) : 0;
      reset_counts();
      c.bcast(b.data(), b.size(), root);
      for (std::size_t k = 0; k < b.size(); ++k) ASSERT_EQ(b[k], uint8_t(17 * k + root)) << chunk << " " << root;
      if (W > 1) {
        EXPECT_EQ(std::size_t(g_bcast_calls), ceil_div(10, chunk));
        for (int n : g_bcast_counts) EXPECT_LE(std::size_t(n), chunk);
      }
      std::string s = me == root ? std::string("from root ") + char('0' + root) + std::string(9, 'x') : "junk";
      c.bcast(s, root);
      EXPECT_EQ(s, std::string("from root ") + char('0' + root) + std::string(9, 'x'));
    }
  }
}

TEST(Comm, AllgatherVariableLengthsChunked) {
  Comm c;
  const int W = c.size(), me = c.rank();
  for (std::size_t chunk : {std::size_t(2), std::size_t(5), std::size_t(INT_MAX / 2)}) {
    c.set_max_chunk(chunk);
    const std::string mine = std::string(std::size_t(3 * me), char('a' + me));  // rank 0 sends nothing
    const std::vector<std::string> all = c.allgather(mine);
    ASSERT_EQ(int(all.size()), W);
    for (int r = 0; r < W; ++r) EXPECT_EQ(all[r], std::string(std::size_t(3 * r), char('a' + r))) << chunk;
  }
}

TEST(Comm, MaxChunkRejectsZeroAndAboveIntMax) {
  Comm c;
  EXPECT_THROW(c.set_max_chunk(0), Error);
  EXPECT_THROW(c.set_max_chunk(std::size_t(INT_MAX) + 1), Error);
  EXPECT_EQ(c.max_chunk(), std::size_t(INT_MAX) / 2);
}

// Note [Error agreement]: every rank throws, with the lowest failing rank's message.
std::string agreed_error(const Comm& c, const std::string& mine) {
  try {
    c.error_agree(mine);
  } catch (const Error& e) {
    return e.what();
  }
  return "";
}

TEST(Comm, ErrorAgreement) {
  Comm c;
  const int W = c.size(), me = c.rank();
  EXPECT_EQ(agreed_error(c, ""), "");
  // The last rank fails: it throws its own message, everyone else the same message naming it.
  const int bad = W - 1;
  const std::string e = agreed_error(c, me == bad ? "disk full" : "");
  EXPECT_EQ(e, me == bad ? std::string("disk full") : "rank " + std::to_string(bad) + ": disk full");
  // Every rank fails: the lowest rank's message wins.
  const std::string e2 = agreed_error(c, "failed on " + std::to_string(me));
  EXPECT_EQ(e2, me == 0 ? std::string("failed on 0") : "rank 0: failed on 0");
  // Through comm_run_agreed: an exception on one rank becomes an error on all, and all reach the next call.
  std::string e3;
  try {
    comm_run_agreed(c, [&] { JWM_CHECK(me != bad, "rank-local check failed"); });
  } catch (const Error& x) {
    e3 = x.what();
  }
  EXPECT_NE(e3.find("rank-local check failed"), std::string::npos) << e3;
  EXPECT_EQ(e3.rfind("rank " + std::to_string(bad) + ": ", 0) == 0, me != bad) << e3;
  c.barrier();
}

TEST(Comm, PointToPointRing) {
  Comm c;
  const int W = c.size(), me = c.rank(), next = (me + 1) % W, prev = (me + W - 1) % W;
  const int tag = 7;
  const std::string msg = "hello from " + std::to_string(me) + std::string(std::size_t(me) * 1000, '.');
  Comm::Request r = c.isend(msg.data(), msg.size(), next, tag);  // to itself on one rank
  while (!c.iprobe(prev, tag)) {
  }
  EXPECT_EQ(*c.iprobe(prev, tag), std::string("hello from ").size() + 1 + std::size_t(prev) * 1000);
  EXPECT_EQ(c.recv(prev, tag), "hello from " + std::to_string(prev) + std::string(std::size_t(prev) * 1000, '.'));
  c.wait(r);
  EXPECT_TRUE(r.done());
  EXPECT_TRUE(c.test(r));
  EXPECT_FALSE(c.iprobe(prev, tag));

  // Fixed-size receive of a typed buffer; a size mismatch is an error naming both sizes.
  const int64_t v[3] = {me, -me, int64_t(1) << 50};
  c.send(v, sizeof v, next, tag + 1);  // small: completes eagerly even to itself
  int64_t got[3] = {};
  c.recv(got, sizeof got, prev, tag + 1);
  EXPECT_EQ(got[0], prev);
  EXPECT_EQ(got[1], -prev);
  EXPECT_EQ(got[2], int64_t(1) << 50);
  c.send(v, sizeof v, next, tag + 2);
  int64_t big[4] = {};
  std::string e;
  try {
    c.recv(big, sizeof big, prev, tag + 2);
  } catch (const Error& x) {
    e = x.what();
  }
  EXPECT_NE(e.find("got 24 bytes, expected 32"), std::string::npos) << e;
  c.barrier();
}

// The idle waits: an ibarrier completes only once the last rank entered it, and comm_recv_idle returns the message
// sent after the wait began. Ordered by messages, not clocks (per-rank clocks started at different moments cannot
// order events across ranks): the last rank enters the barrier only after every other rank, already inside it,
// has seen it incomplete for 100 ms and said so.
TEST(Comm, IdleWaitsForBarrierAndMessage) {
  Comm c;
  const int me = c.rank(), last = c.size() - 1;
  const int64_t go = 1;
  if (me == last) {
    for (int r = 0; r < last; ++r) {
      int64_t v = 0;
      c.recv(&v, sizeof v, r, 10);
    }
  }
  Comm::Request b = c.ibarrier();
  if (me != last) {
    bool early = false;
    for (int i = 0; i < 20 && !early; ++i) {
      early = c.test(b);
      std::this_thread::sleep_for(std::chrono::milliseconds(5));
    }
    EXPECT_FALSE(early) << "the barrier completed before the last rank entered it";
    c.send(&go, sizeof go, last, 10);
  }
  comm_wait_idle(c, b, 5);
  EXPECT_TRUE(b.done());
  if (c.size() > 1) {
    if (me == last) {
      std::this_thread::sleep_for(std::chrono::milliseconds(50));
      const int64_t v = 42;
      c.send(&v, sizeof v, 0, 11);
    } else if (me == 0) {
      const std::string m = comm_recv_idle(c, last, 11, 5);
      ASSERT_EQ(m.size(), sizeof(int64_t));
      int64_t v = 0;
      std::memcpy(&v, m.data(), sizeof v);
      EXPECT_EQ(v, 42);
    }
  }
  c.barrier();
}

TEST(Comm, PointToPointRefusesMessagesAboveMaxChunk) {
  Comm c;
  c.set_max_chunk(8);
  const char b[9] = {};
  EXPECT_THROW(c.send(b, sizeof b, c.rank(), 9), Error);
  EXPECT_THROW(c.isend(b, sizeof b, c.rank(), 9), Error);
}

TEST(Comm, SplitByColor) {
  Comm c;
  const int W = c.size(), me = c.rank();
  {
    Comm half = c.split(me % 2, me);
    EXPECT_EQ(half.size(), (W + 1 - me % 2) / 2);
    EXPECT_EQ(half.rank(), me / 2);
    EXPECT_EQ(half.allreduce_max(int64_t(me)), int64_t(me % 2 == 0 ? (W - 1) / 2 * 2 : (W - 2) / 2 * 2 + 1));
    Comm copy = half;  // the communicator is freed with the last copy
    EXPECT_EQ(copy.size(), half.size());
  }
  Comm solo = c.split(me, 0);
  EXPECT_EQ(solo.size(), 1);
  EXPECT_EQ(solo.rank(), 0);
  c.barrier();
}

TEST(Comm, SelfIsThisProcessAlone) {
  const Comm self = Comm::self();
  EXPECT_EQ(self.size(), 1);
  EXPECT_EQ(self.rank(), 0);
  EXPECT_EQ(self.allreduce_sum(double(Comm().rank() + 1)), double(Comm().rank() + 1));  // nobody else's
}

// Every rank takes values as fast as it can, with steps of its own size: the intervals handed out must tile
// [0, total) with no gap and no overlap (a non-atomic or per-rank counter hands a value out twice or never).
TEST(SharedCounter, HandsOutEveryValueOnceAcrossRanks) {
  const Comm c;
  const int64_t total = 600, step = c.rank() + 1;
  std::vector<int64_t> mine;  // begin of each interval this rank got
  {
    const SharedCounter counter(c);
    for (;;) {
      const int64_t v = counter.fetch_add(step);
      if (v >= total) break;
      mine.push_back(v);
    }
  }
  std::string blob(reinterpret_cast<const char*>(mine.data()), mine.size() * sizeof(int64_t));
  const std::vector<std::string> all = c.allgather(blob);
  std::vector<std::pair<int64_t, int64_t>> got;  // [begin, end)
  for (int r = 0; r < c.size(); ++r) {
    const auto& b = all[std::size_t(r)];
    for (std::size_t i = 0; i < b.size() / sizeof(int64_t); ++i) {
      int64_t v;
      std::memcpy(&v, b.data() + i * sizeof(int64_t), sizeof v);
      got.push_back({v, v + r + 1});
    }
  }
  std::sort(got.begin(), got.end());
  ASSERT_FALSE(got.empty());
  EXPECT_EQ(got.front().first, 0);
  for (std::size_t i = 1; i < got.size(); ++i)
    ASSERT_EQ(got[i].first, got[i - 1].second) << "interval " << i << " of " << got.size();
  EXPECT_GE(got.back().second, total);
  EXPECT_LT(got.back().first, total);
}

// A second counter on the same group starts at 0 again and is independent of the first.
TEST(SharedCounter, StartsAtZeroAndCountersAreIndependent) {
  const Comm c;
  const SharedCounter a(c), b(c);
  c.barrier();
  if (c.is_root()) a.fetch_add(5);
  c.barrier();
  EXPECT_GE(a.fetch_add(1), 5);
  EXPECT_LT(b.fetch_add(1), c.size());  // b saw only the size() increments of this line
  c.barrier();
  EXPECT_EQ(a.fetch_add(0), 5 + c.size());
  EXPECT_EQ(b.fetch_add(0), c.size());
}

TEST(Comm, MpiCheckNamesRankCallAndLocation) {
  const int me = Comm().rank();
  std::string e;
  try {
    MPI_CHECK(MPI_ERR_ARG);
  } catch (const Error& x) {
    e = x.what();
  }
  EXPECT_EQ(e.rfind("mpi_comm.cpp:", 0), 0u) << e;
  EXPECT_NE(e.find("rank " + std::to_string(me) + ": MPI call MPI_ERR_ARG failed: "), std::string::npos) << e;
}

}  // namespace

int main(int argc, char** argv) {
  MpiSession mpi(&argc, &argv);
  ::testing::InitGoogleTest(&argc, argv);
  int failed = RUN_ALL_TESTS() != 0;
  // Every rank's verdict decides the exit code of every rank (mpirun reports the first non-zero one).
  int any = 0;
  PMPI_Allreduce(&failed, &any, 1, MPI_INT, MPI_MAX, MPI_COMM_WORLD);
  return any;
}
