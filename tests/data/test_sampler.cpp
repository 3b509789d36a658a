// test_sampler.cpp — disjoint rank shards, identical global order for any rank count, per-epoch reshuffle,
// drop_last; ranks are simulated in one process (rank and world are plain arguments).
#include <gtest/gtest.h>

#include <algorithm>
#include <set>

#include "base/check.h"
#include "data/sampler.h"

using namespace jwm;

namespace {
SamplerConfig cfg_of(int64_t G, int rank, int world, uint64_t seed = 234, bool shuffle = true, bool drop_last = true) {
  SamplerConfig c;
  c.global_batch = G;
  c.rank = rank;
  c.world = world;
  c.seed = seed;
  c.shuffle = shuffle;
  c.drop_last = drop_last;
  return c;
}
}  // namespace

TEST(Sampler, StepsPerEpochDropLast) {
  EXPECT_EQ(DistributedSampler(103, cfg_of(8, 0, 1)).steps_per_epoch(), 12);
  EXPECT_EQ(DistributedSampler(96, cfg_of(8, 0, 2)).steps_per_epoch(), 12);
  EXPECT_EQ(DistributedSampler(7, cfg_of(8, 0, 1)).steps_per_epoch(), 0);
  EXPECT_EQ(DistributedSampler(103, cfg_of(8, 0, 4, 1, true, false)).steps_per_epoch(), 13);
  EXPECT_EQ(DistributedSampler(103, cfg_of(8, 0, 4)).local_batch(), 2);
}

TEST(Sampler, RejectsBadRankConfig) {
  EXPECT_THROW(DistributedSampler(100, cfg_of(8, 0, 3)), Error);  // 3 does not divide 8
  EXPECT_THROW(DistributedSampler(100, cfg_of(8, 2, 2)), Error);
  EXPECT_THROW(DistributedSampler(100, cfg_of(0, 0, 1)), Error);
}

TEST(Sampler, SameGlobalBatchForEveryRankCount) {
  const int64_t n = 203, G = 16;
  DistributedSampler ref(n, cfg_of(G, 0, 1));
  for (int64_t epoch : {0, 1, 5}) {
    std::vector<int64_t> order;
    ref.epoch_order(order, epoch);
    for (int world : {1, 2, 4, 8, 16}) {
      std::vector<std::vector<int64_t>> per_rank_orders(world);
      for (int64_t step = 0; step < ref.steps_per_epoch(); ++step) {
        std::vector<DistributedSampler::Draw> want, got, part;
        ref.local_draws(want, order, step);  // world 1: the whole global batch
        for (int r = 0; r < world; ++r) {
          DistributedSampler s(n, cfg_of(G, r, world));
          std::vector<int64_t> o;
          s.epoch_order(o, epoch);
          ASSERT_EQ(o, order) << "epoch order must not depend on rank/world";
          s.local_draws(part, o, step);
          ASSERT_EQ(static_cast<int64_t>(part.size()), G / world);
          got.insert(got.end(), part.begin(), part.end());
        }
        ASSERT_EQ(got.size(), want.size());
        for (size_t j = 0; j < got.size(); ++j) {
          EXPECT_EQ(got[j].item, want[j].item) << "world " << world << " step " << step << " j " << j;
          EXPECT_EQ(got[j].position, want[j].position);
        }
      }
    }
  }
}

TEST(Sampler, RankShardsAreDisjointAndCoverTheUsedItems) {
  const int64_t n = 101, G = 8;
  for (int world : {1, 2, 4}) {
    std::set<int64_t> seen;
    int64_t total = 0;
    for (int r = 0; r < world; ++r) {
      DistributedSampler s(n, cfg_of(G, r, world, 9));
      std::vector<int64_t> order;
      s.epoch_order(order, 3);
      std::vector<DistributedSampler::Draw> d;
      for (int64_t step = 0; step < s.steps_per_epoch(); ++step) {
        s.local_draws(d, order, step);
        for (const auto& x : d) {
          EXPECT_TRUE(seen.insert(x.item).second) << "item " << x.item << " read twice (world " << world << ")";
          ++total;
        }
      }
    }
    EXPECT_EQ(total, (n / G) * G);  // drop_last: 96 of 101 items, each once
    for (int64_t i : seen) {
      EXPECT_GE(i, 0);
      EXPECT_LT(i, n);
    }
  }
}

TEST(Sampler, ReshufflesPerEpochUnlessShuffleOff) {
  DistributedSampler s(500, cfg_of(8, 0, 1, 3));
  std::vector<int64_t> e0, e1, e0b;
  s.epoch_order(e0, 0);
  s.epoch_order(e1, 1);
  s.epoch_order(e0b, 0);
  EXPECT_EQ(e0, e0b);
  EXPECT_NE(e0, e1);
  std::vector<int64_t> sorted = e1;
  std::sort(sorted.begin(), sorted.end());
  for (int64_t i = 0; i < 500; ++i) ASSERT_EQ(sorted[i], i);
  // A different seed gives a different order.
  std::vector<int64_t> other;
  DistributedSampler(500, cfg_of(8, 0, 1, 4)).epoch_order(other, 0);
  EXPECT_NE(e0, other);
  // shuffle = false: one fixed seeded order for every epoch.
  DistributedSampler fixed(500, cfg_of(8, 0, 1, 3, false));
  std::vector<int64_t> f0, f7;
  fixed.epoch_order(f0, 0);
  fixed.epoch_order(f7, 7);
  EXPECT_EQ(f0, f7);
}

TEST(Sampler, NoDropLastWrapsTheLastBatch) {
  const int64_t n = 19, G = 8;  // steps: 3; the last batch = positions 16..23 = items order[16..18], order[0..4]
  DistributedSampler s(n, cfg_of(G, 0, 1, 1, true, false));
  std::vector<int64_t> order;
  s.epoch_order(order, 0);
  std::vector<DistributedSampler::Draw> d;
  s.global_draws(d, order, 2);
  ASSERT_EQ(d.size(), 8u);
  const std::vector<int64_t> want = {order[16], order[17], order[18], order[0], order[1], order[2], order[3], order[4]};
  for (int j = 0; j < 8; ++j) EXPECT_EQ(d[j].item, want[j]);
  EXPECT_EQ(d[7].position, 23);
  EXPECT_THROW(s.global_draws(d, order, 3), Error);
}

TEST(Sampler, FixedStepsPerEpochWrapsOverTheOrder) {
  SamplerConfig c = cfg_of(4, 1, 2, 5);
  c.steps_per_epoch = 5;  // 20 draws over 12 items
  DistributedSampler s(12, c);
  EXPECT_EQ(s.steps_per_epoch(), 5);
  std::vector<int64_t> order;
  s.epoch_order(order, 2);
  std::vector<DistributedSampler::Draw> d;
  s.local_draws(d, order, 4);  // global positions 16..19, rank 1 takes 18, 19
  ASSERT_EQ(d.size(), 2u);
  EXPECT_EQ(d[0].position, 18);
  EXPECT_EQ(d[0].item, order[6]);
  EXPECT_EQ(d[1].item, order[7]);
  c.steps_per_epoch = 1;  // shorter than the data: a prefix of the order
  DistributedSampler p(12, c);
  EXPECT_EQ(p.steps_per_epoch(), 1);
  EXPECT_THROW(p.local_draws(d, order, 1), Error);
}
