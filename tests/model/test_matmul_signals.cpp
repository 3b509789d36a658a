// test_matmul_signals.cpp — oneDNN GEMMs under a storm of stop signals (Note [Stop signals]). Debian's oneDNN
// points rsp into a heap workspace inside its generated f32 GEMM kernels, so a signal delivered to the computing
// thread writes its frame over the heap. With the signals routed, as jwm's main() does, a child process runs the
// planner's and the trainer's GEMM shapes while another thread sends it SIGUSR1 every 50 µs: every product must
// stay bit-identical to the one computed before the storm, the heap must survive, the signal must be recorded.
// The control — the same child with only a handler installed, as before routing — died of SIGABRT (free() on a
// corrupted heap) within 50 ms in 5 runs of 5; routed it passed 10 of 10.
#include <gtest/gtest.h>
#include <signal.h>
#include <sys/wait.h>
#include <unistd.h>

#include <atomic>
#include <chrono>
#include <cstdlib>
#include <cstring>
#include <thread>
#include <vector>

#include "base/stop_signals.h"
#include "model/matmul.h"
#include "tests/test_util.h"

using namespace jwm;
using jwm::test::rnd;
using jwm::test::run_in_child;

namespace {

struct Shape {
  int64_t M, N, K;
};

// Runs in a child (routing is once per process): 0 on success, else the failed check.
int storm_child() {
  stop_signals_route();
  stop_signals_arm();
  // (M, N, K) of a Wall evaluation on an 8 x 8 grid (16 candidates x 2 frames x 64 tokens, E = 12, D = 64): the
  // feature embedding and head (K or N of 12), the MLP, the action and proprio encoders
  const std::vector<Shape> shapes{{2048, 48, 12}, {2048, 12, 48}, {2048, 256, 64}, {2048, 64, 256},
                                  {32, 384, 64},  {32, 64, 10},   {4, 16, 2},       {256, 48, 12}};
  MatmulCtx mm;
  std::vector<std::vector<float>> A, B, ref;
  for (std::size_t i = 0; i < shapes.size(); ++i) {
    const auto [M, N, K] = shapes[i];
    A.push_back(rnd(std::size_t(M * K), uint64_t(10 + i)));
    B.push_back(rnd(std::size_t(K * N), uint64_t(20 + i)));
    ref.emplace_back(std::size_t(M * N));
    matmul_strided(mm, ref[i].data(), 0, N, A[i].data(), 0, K, 1, B[i].data(), 0, N, 1, nullptr, 1, M, N, K, 1.0f, false);
  }
  std::atomic<bool> stop{false};
  std::atomic<int64_t> sent{0};
  std::thread sender([&] {
    while (!stop.load()) {
      kill(getpid(), SIGUSR1);
      sent.fetch_add(1);
      std::this_thread::sleep_for(std::chrono::microseconds(50));
    }
  });
  const auto t0 = std::chrono::steady_clock::now();
  int rc = 0;
  int64_t products = 0;
  // at least 1.5 s, and on a loaded machine as long as it takes to be a storm (bounded: a stall is a failure)
  auto storm_done = [&] {
    const auto dt = std::chrono::steady_clock::now() - t0;
    if (dt > std::chrono::seconds(60)) return true;
    return dt >= std::chrono::milliseconds(1500) && sent.load() >= 1000 && products >= 100;
  };
  while (rc == 0 && !storm_done()) {
    for (std::size_t i = 0; i < shapes.size() && rc == 0; ++i) {
      const auto [M, N, K] = shapes[i];
      std::vector<float> C(std::size_t(M * N));  // a fresh heap block every product: corruption shows in free()
      matmul_strided(mm, C.data(), 0, N, A[i].data(), 0, K, 1, B[i].data(), 0, N, 1, nullptr, 1, M, N, K, 1.0f, false);
      if (std::memcmp(C.data(), ref[i].data(), C.size() * sizeof(float)) != 0) rc = 3;
      ++products;
    }
  }
  stop = true;
  sender.join();
  if (rc) return rc;
  if (sent.load() < 1000 || products < 100) return 4;  // the storm must have been a storm
  return stop_signals_received() == SIGUSR1 ? 0 : 5;
}

TEST(MatmulSignals, GemmsSurviveAStormOfRoutedStopSignals) {
  const int status = run_in_child(storm_child);
  ASSERT_FALSE(WIFSIGNALED(status)) << "the child died of signal " << WTERMSIG(status)
                                    << " (heap corrupted by a signal frame?)";
  ASSERT_TRUE(WIFEXITED(status));
  EXPECT_EQ(WEXITSTATUS(status), 0) << "3: a product changed; 4: too few signals or products; 5: signal not recorded";
}

}  // namespace
