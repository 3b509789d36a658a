// test_matmul.cpp — matmul_strided on oneDNN against the plain reference (transposed, batched, accumulating,
// scaled, biased and bf16 layouts), and the after_call hook the trainer drives MPI progress from (once per call).
#include <gtest/gtest.h>

#include <cmath>
#include <random>
#include <vector>

#include "model/matmul.h"
#include "tests/test_util.h"

using namespace jwm;
using jwm::test::max_abs_diff;
using jwm::test::rnd;

namespace {

TEST(Matmul, OneDnnMatchesReferenceForStridedLayouts) {
  MatmulCtx mm;
  const int64_t batch = 3, M = 17, N = 13, K = 29;
  auto A = rnd(std::size_t(batch * M * K + 64), 1), Bm = rnd(std::size_t(batch * K * N + 64), 2);
  for (bool ta : {false, true})
    for (bool tb : {false, true})
      for (bool acc : {false, true})
        for (float alpha : {1.0f, 0.5f}) {
          const int64_t sAm = ta ? 1 : K, sAk = ta ? M : 1, sBk = tb ? 1 : N, sBn = tb ? K : 1;
          std::vector<float> C1 = rnd(std::size_t(batch * M * N), 3), C2 = C1;
          matmul_strided(mm, C1.data(), M * N, N, A.data(), M * K, sAm, sAk, Bm.data(), K * N, sBk, sBn, nullptr, batch,
                         M, N, K, alpha, acc);
          matmul_ref<float>(C2.data(), M * N, N, A.data(), M * K, sAm, sAk, Bm.data(), K * N, sBk, sBn, nullptr, batch,
                            M, N, K, alpha, acc);
          EXPECT_LT(max_abs_diff(C1.data(), C2.data(), batch * M * N), 1e-4)
              << "ta=" << ta << " tb=" << tb << " acc=" << acc << " alpha=" << alpha;
        }
  // bias path
  std::vector<float> bias = rnd(std::size_t(N), 4), C1(std::size_t(M * N)), C2(std::size_t(M * N));
  matmul_strided(mm, C1.data(), 0, N, A.data(), 0, K, 1, Bm.data(), 0, N, 1, bias.data(), 1, M, N, K, 1.0f, false);
  matmul_ref<float>(C2.data(), 0, N, A.data(), 0, K, 1, Bm.data(), 0, N, 1, bias.data(), 1, M, N, K, 1.0f, false);
  EXPECT_LT(max_abs_diff(C1.data(), C2.data(), M * N), 1e-4);
  // bf16: equal to the reference on bf16-rounded inputs
  MatmulCtx mb(Precision::bf16);
  std::vector<float> Ar(A), Br(Bm);
  bf16_round_inplace(Ar.data(), int64_t(Ar.size()));
  bf16_round_inplace(Br.data(), int64_t(Br.size()));
  matmul_strided(mb, C1.data(), 0, N, A.data(), 0, 1, M, Bm.data(), 0, N, 1, nullptr, 1, M, N, K, 1.0f, false);
  matmul_ref<float>(C2.data(), 0, N, Ar.data(), 0, 1, M, Br.data(), 0, N, 1, nullptr, 1, M, N, K, 1.0f, false);
  EXPECT_LT(max_abs_diff(C1.data(), C2.data(), M * N), 1e-4);
}

TEST(Matmul, AfterCallHookRunsOncePerCall) {
  MatmulCtx mm;
  int calls = 0;
  mm.after_call = [&] { ++calls; };
  const int64_t M = 5, N = 3, K = 4;
  auto A = rnd(std::size_t(M * K), 1), B = rnd(std::size_t(K * N), 2);
  std::vector<float> C(std::size_t(M * N));
  for (int i = 0; i < 3; ++i)
    matmul_strided(mm, C.data(), 0, N, A.data(), 0, K, 1, B.data(), 0, N, 1, nullptr, 1, M, N, K, 1.0f, false);
  EXPECT_EQ(calls, 3);
  matmul_ref<float>(C.data(), 0, N, A.data(), 0, K, 1, B.data(), 0, N, 1, nullptr, 1, M, N, K, 1.0f, false);
  EXPECT_EQ(calls, 3);  // the oracle is not a MatmulCtx call
  std::vector<double> Cd(std::size_t(M * N)), Ad(std::size_t(M * K), 1.0), Bd(std::size_t(K * N), 2.0);
  matmul_strided(mm, Cd.data(), 0, N, Ad.data(), 0, K, 1, Bd.data(), 0, N, 1, nullptr, 1, M, N, K, 1.0, false);
  EXPECT_EQ(calls, 4);  // the double (reference) path calls it too
  EXPECT_EQ(mm.stats.calls, 4);
}

}  // namespace
