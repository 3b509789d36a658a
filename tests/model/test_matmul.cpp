// test_matmul.cpp — matmul_strided on oneDNN against the plain reference for strided (transposed, batched,
// accumulating) layouts, and the after_call hook the trainer drives MPI progress from (once per call).
#include <gtest/gtest.h>

#include <random>
#include <vector>

#include "model/matmul.h"

namespace jwm {
namespace {

TEST(Matmul, StridedLayoutsMatchTheReferenceAndCallTheHookOncePerCall) {
  const int64_t batch = 3, M = 17, N = 9, K = 13;
  std::mt19937 g(7);
  std::normal_distribution<float> nd(0, 1);
  // A stored transposed per batch: (batch, K, M); B plain (batch, K, N); C (batch, M, N) accumulated into
  std::vector<float> A(std::size_t(batch * K * M)), B(std::size_t(batch * K * N)), bias(static_cast<std::size_t>(N));
  for (auto* v : {&A, &B, &bias})
    for (auto& x : *v) x = nd(g);
  std::vector<float> C(std::size_t(batch * M * N), 0.5f), R = C;
  MatmulCtx mm(Precision::fp32);
  int calls = 0;
  mm.after_call = [&] { ++calls; };
  for (int rep = 0; rep < 2; ++rep) {  // with bias (alpha 1: oneDNN's epilogue), then scaled without
    const float* bi = rep == 0 ? bias.data() : nullptr;
    const float alpha = rep == 0 ? 1.0f : 0.75f;
    matmul_strided(mm, C.data(), M * N, N, A.data(), K * M, 1, M, B.data(), K * N, N, 1, bi, batch, M, N, K, alpha,
                   true);
    matmul_ref<float>(R.data(), M * N, N, A.data(), K * M, 1, M, B.data(), K * N, N, 1, bi, batch, M, N, K, alpha,
                      true);
  }
  for (std::size_t i = 0; i < C.size(); ++i) ASSERT_NEAR(C[i], R[i], 1e-4f * (1 + std::abs(R[i]))) << i;
  EXPECT_EQ(calls, 2);  // the reference is not a MatmulCtx call
  EXPECT_EQ(mm.stats.calls, 2);
  std::vector<double> Cd(std::size_t(M * N)), Ad(std::size_t(M * K), 1.0), Bd(std::size_t(K * N), 2.0);
  matmul_strided(mm, Cd.data(), 0, N, Ad.data(), 0, K, 1, Bd.data(), 0, N, 1, nullptr, 1, M, N, K, 1.0, false);
  EXPECT_EQ(calls, 3);
  EXPECT_DOUBLE_EQ(Cd[0], 2.0 * double(K));
}

}  // namespace
}  // namespace jwm
