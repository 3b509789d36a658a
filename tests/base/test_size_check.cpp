// test_size_check.cpp — checked size products and the memory budget (base/size_check.h, issue 21 class 6).
#include <gtest/gtest.h>
#include <stdlib.h>

#include "base/size_check.h"
#include "tests/test_util.h"

using namespace jwm;
using jwm::test::error_of;

TEST(SizeCheck, ProductsNeverWrap) {
  EXPECT_EQ(size_mul(3, 5, "x"), 15);
  EXPECT_EQ(size_mul(0, int64_t(1) << 62, "x"), 0);
  EXPECT_EQ(size_mul(int64_t(1) << 31, int64_t(1) << 31, "x"), int64_t(1) << 62);
  // 2^62 x 4 wraps to 0 in int64
  const std::string e = error_of([] { size_mul(int64_t(1) << 62, 4, "predictor parameter attn.qkv.weight"); });
  EXPECT_NE(e.find("predictor parameter attn.qkv.weight: 4611686018427387904 x 4 exceeds 2^62"), std::string::npos) << e;
  EXPECT_NE(error_of([] { size_mul(int64_t(1) << 32, (int64_t(1) << 30) + 1, "x"); }).find("exceeds 2^62"),
            std::string::npos);
  EXPECT_NE(error_of([] { size_mul(-1, 2, "x"); }).find("negative size"), std::string::npos);
  EXPECT_EQ(size_add(int64_t(1) << 61, int64_t(1) << 61, "x"), int64_t(1) << 62);
  EXPECT_NE(error_of([] { size_add(int64_t(1) << 62, 1, "count"); }).find("count: 4611686018427387904 + 1 exceeds 2^62"),
            std::string::npos);
}

TEST(SizeCheck, MemoryBudgetIsPhysicalMemoryOrTheEnvironment) {
  unsetenv("JWM_MEMORY_BUDGET_MB");
  const double phys = memory_budget_bytes();
  EXPECT_GT(phys, 1e8);  // any machine this runs on has more than 100 MB
  memory_check(phys, "x");  // at the budget: fine
  const std::string e = error_of([&] { memory_check(phys * 2, "optimization.global_batch = 1048576: activations"); });
  EXPECT_NE(e.find("optimization.global_batch = 1048576: activations: needs"), std::string::npos) << e;
  EXPECT_NE(e.find("more than the memory budget"), std::string::npos) << e;
  EXPECT_NE(e.find("this machine's physical memory"), std::string::npos) << e;
  EXPECT_NE(error_of([] { memory_check(NAN, "x"); }).find("x: needs"), std::string::npos);

  setenv("JWM_MEMORY_BUDGET_MB", "1", 1);
  EXPECT_EQ(memory_budget_bytes(), 1024.0 * 1024.0);
  EXPECT_NE(error_of([] { memory_check(2e6, "k"); }).find("(JWM_MEMORY_BUDGET_MB;"), std::string::npos);
  for (const char* bad : {"0", "-5", "abc", "nan", "1e999", ""}) {
    setenv("JWM_MEMORY_BUDGET_MB", bad, 1);
    EXPECT_NE(error_of([] { memory_budget_bytes(); }).find("JWM_MEMORY_BUDGET_MB = '"), std::string::npos) << bad;
  }
  unsetenv("JWM_MEMORY_BUDGET_MB");
}
