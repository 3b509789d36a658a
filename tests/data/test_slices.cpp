// test_slices.cpp — slice counts and enumeration, the train/val split, DROID-mode draws.
#include <gtest/gtest.h>

#include <algorithm>
#include <map>
#include <set>

#include "base/check.h"
#include "data/slices.h"

using namespace jwm;

TEST(SliceCount, HandComputedBounds) {
  // (W+1)·f = 4·5 = 20 env steps per slice.
  const SliceSpec s{4, 5};
  EXPECT_EQ(slice_count(50, s), 31);  // starts 0..30
  EXPECT_EQ(slice_count(20, s), 1);   // exactly one slice
  EXPECT_EQ(slice_count(19, s), 0);   // too short
  EXPECT_EQ(slice_count(0, s), 0);
  // Paper remark: Wall L = 50 allows W = 9 at f = 5 (slices of 50 steps), i.e. exactly one slice.
  EXPECT_EQ(slice_count(50, SliceSpec{10, 5}), 1);
  EXPECT_EQ(slice_count(50, SliceSpec{11, 5}), 0);
  // DROID: frameskip 1, 8 frames.
  EXPECT_EQ(slice_count(8, SliceSpec{8, 1}), 1);
  EXPECT_EQ(slice_count(12, SliceSpec{8, 1}), 5);
}

TEST(SliceIndex, EveryOffsetEnumeratesAllStartsEpisodeMajor) {
  const SliceSpec s{2, 3};  // 6 env steps
  // Episode ids 0, 2, 5 with lengths 8, 5, 6 → 3, 0, 1 slices.
  SliceIndex idx(SliceMode::every_offset, s, {0, 2, 5}, {8, 5, 6}, /*seed=*/1);
  ASSERT_EQ(idx.size(), 4);
  const std::vector<SliceRef> want = {{0, 0}, {0, 1}, {0, 2}, {5, 0}};
  for (int64_t i = 0; i < idx.size(); ++i) {
    // epoch and position must not matter in this mode.
    EXPECT_EQ(idx.resolve(i, 0, 0), want[i]) << i;
    EXPECT_EQ(idx.resolve(i, 7, 123), want[i]) << i;
  }
  EXPECT_THROW(idx.resolve(4, 0, 0), Error);
  EXPECT_THROW(idx.resolve(-1, 0, 0), Error);
}

TEST(SliceIndex, WallShapedCount) {
  // 10 trajectories of 50 steps at 4 frames, frameskip 5 → 31 each.
  std::vector<int64_t> eps(10), lens(10, 50);
  for (int i = 0; i < 10; ++i) eps[i] = i;
  SliceIndex idx(SliceMode::every_offset, SliceSpec{4, 5}, eps, lens, 0);
  EXPECT_EQ(idx.size(), 310);
  EXPECT_EQ(idx.resolve(31, 0, 0), (SliceRef{1, 0}));
  EXPECT_EQ(idx.resolve(309, 0, 0), (SliceRef{9, 30}));
}

TEST(Split, NinetyTenDisjointCoveringDeterministic) {
  for (int64_t n : {10, 100, 1920, 7}) {
    const DataSplit a = split_train_val(n, 0.9, 234);
    const DataSplit b = split_train_val(n, 0.9, 234);
    EXPECT_EQ(a.train, b.train);
    EXPECT_EQ(a.val, b.val);
    const int64_t want_train = (n * 9) / 10;  // int(0.9·n)
    EXPECT_EQ(static_cast<int64_t>(a.train.size()), want_train) << n;
    EXPECT_EQ(static_cast<int64_t>(a.val.size()), n - want_train) << n;
    std::set<int64_t> all(a.train.begin(), a.train.end());
    for (int64_t v : a.val) EXPECT_TRUE(all.insert(v).second) << "episode " << v << " in both splits";
    EXPECT_EQ(static_cast<int64_t>(all.size()), n);
    EXPECT_EQ(*all.begin(), 0);
    EXPECT_EQ(*all.rbegin(), n - 1);
    EXPECT_TRUE(std::is_sorted(a.train.begin(), a.train.end()));
  }
}

TEST(Split, SeedChangesTheSplitAndValSetIsSpread) {
  // With n = 10 the val set is one episode; over 60 seeds it should take many different values.
  std::set<int64_t> vals;
  for (uint64_t seed = 0; seed < 60; ++seed) vals.insert(split_train_val(10, 0.9, seed).val.at(0));
  EXPECT_GE(vals.size(), 8u);
  EXPECT_NE(split_train_val(100, 0.9, 1).val, split_train_val(100, 0.9, 2).val);
}

TEST(Rng, PermutationIsAPermutationAndRoughlyUniform) {
  std::vector<int64_t> p;
  rng_permutation(p, 1000, 42);
  std::vector<int64_t> s = p;
  std::sort(s.begin(), s.end());
  for (int64_t i = 0; i < 1000; ++i) ASSERT_EQ(s[i], i);
  // Position of element 0 over many keys of a 4-permutation: each of 4 slots ~ 1/4.
  std::vector<int> where(4, 0);
  for (uint64_t k = 0; k < 4000; ++k) {
    rng_permutation(p, 4, rng_key(k, 9));
    where[std::find(p.begin(), p.end(), 0) - p.begin()]++;
  }
  for (int c : where) EXPECT_NEAR(c / 4000.0, 0.25, 0.03);
}

TEST(DroidMode, ValidTrajectoryDrawsOwnStartUniformly) {
  const SliceSpec s{4, 1};
  // lengths 3 (short), 30 (27 starts), 2 (short), 25 (22 starts); episode ids 10..13.
  SliceIndex idx(SliceMode::droid_random, s, {10, 11, 12, 13}, {3, 30, 2, 25}, 7);
  ASSERT_EQ(idx.size(), 4);
  std::vector<int> hist(27, 0);
  const int draws = 27 * 400;
  for (int pos = 0; pos < draws; ++pos) {
    const SliceRef r = idx.resolve(1, 0, pos);
    ASSERT_EQ(r.episode, 11);  // no retry for a trajectory that has a valid slice
    ASSERT_GE(r.start, 0);
    ASSERT_LT(r.start, 27);
    hist[r.start]++;
  }
  // Every start is reachable and none dominates (expected 400 each; 5σ ≈ 100).
  for (int c : hist) {
    EXPECT_GT(c, 300);
    EXPECT_LT(c, 500);
  }
}

TEST(DroidMode, ShortTrajectoryRetriesOnAnotherTrajectory) {
  SliceIndex idx(SliceMode::droid_random, SliceSpec{4, 1}, {10, 11, 12, 13}, {3, 30, 2, 25}, 7);
  std::map<int64_t, int> got;
  for (int pos = 0; pos < 4000; ++pos) {
    const SliceRef r = idx.resolve(0, 3, pos);
    ASSERT_TRUE(r.episode == 11 || r.episode == 13) << r.episode;
    ASSERT_LE(r.start + 4, r.episode == 11 ? 30 : 25);
    got[r.episode]++;
  }
  // The replacement is uniform over trajectories, so the two valid ones are equally likely.
  EXPECT_NEAR(got[11] / 4000.0, 0.5, 0.05);
  EXPECT_NEAR(got[13] / 4000.0, 0.5, 0.05);
}

TEST(DroidMode, DeterministicInSeedEpochPosition) {
  SliceIndex a(SliceMode::droid_random, SliceSpec{4, 1}, {0, 1, 2}, {3, 40, 50}, 5);
  SliceIndex b(SliceMode::droid_random, SliceSpec{4, 1}, {0, 1, 2}, {3, 40, 50}, 5);
  SliceIndex c(SliceMode::droid_random, SliceSpec{4, 1}, {0, 1, 2}, {3, 40, 50}, 6);
  int diff_epoch = 0, diff_seed = 0, diff_pos = 0;
  for (int64_t item = 0; item < 3; ++item)
    for (int pos = 0; pos < 50; ++pos) {
      EXPECT_EQ(a.resolve(item, 2, pos), b.resolve(item, 2, pos));
      diff_epoch += !(a.resolve(item, 2, pos) == a.resolve(item, 3, pos));
      diff_seed += !(a.resolve(item, 2, pos) == c.resolve(item, 2, pos));
      diff_pos += !(a.resolve(item, 2, pos) == a.resolve(item, 2, pos + 1));
    }
  // A fresh draw per epoch/seed/position (collisions happen with probability ~1/40 per pair).
  EXPECT_GT(diff_epoch, 100);
  EXPECT_GT(diff_seed, 100);
  EXPECT_GT(diff_pos, 100);
}

TEST(DroidMode, AllShortFailsAfterMaxAttempts) {
  SliceIndex idx(SliceMode::droid_random, SliceSpec{8, 1}, {0, 1}, {3, 7}, 1, /*max_attempts=*/20);
  try {
    idx.resolve(0, 0, 0);
    FAIL() << "expected an error";
  } catch (const Error& e) {
    EXPECT_NE(std::string(e.what()).find("20 attempts"), std::string::npos) << e.what();
  }
}

TEST(SliceMode, Parse) {
  EXPECT_EQ(slice_mode_parse("every_offset"), SliceMode::every_offset);
  EXPECT_EQ(slice_mode_parse("droid_random"), SliceMode::droid_random);
  EXPECT_THROW(slice_mode_parse("droid"), Error);
}
