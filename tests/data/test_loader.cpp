// test_loader.cpp — batch contents against hand-computed values (frames, action concatenation order,
// normalization), the prefetch thread against synchronous assembly, rank-count independence, error
// propagation from the thread, resume, shutdown.
#include "tests/test_util.h"
#include <gtest/gtest.h>

#include <chrono>
#include <future>

#include <atomic>
#include <filesystem>
#include <unistd.h>

#include "base/check.h"
#include "comm/comm.h"
#include "data/feature_cache.h"
#include "data/feature_cache_build.h"
#include "data/loader.h"
#include "data/trajectory.h"

JWM_TEST_MPI_ENVIRONMENT()

using namespace jwm;

namespace {

// Values that encode their own coordinates so a misplaced element shows up as a wrong number.
float zval(int64_t ep, int64_t t, int n, int e) { return static_cast<float>(ep * 100000 + t * 1000 + n * 10 + e); }
float aval(int64_t ep, int64_t t, int d) { return static_cast<float>(ep * 1000 + t * 10 + d); }
float qval(int64_t ep, int64_t t, int d) { return static_cast<float>(-(ep * 1000 + t * 10 + d)); }

// N tokens, E width, A env action dim, Q proprio dim.
MemorySliceSource make_source(const std::vector<int64_t>& lengths, int N, int E, int A, int Q) {
  MemorySliceSource src(N, E, A, Q);
  for (size_t ep = 0; ep < lengths.size(); ++ep) {
    MemorySliceSource::Ep e;
    e.T = lengths[ep];
    for (int64_t t = 0; t < e.T; ++t) {
      for (int n = 0; n < N; ++n)
        for (int c = 0; c < E; ++c) e.z.push_back(zval(ep, t, n, c));
      for (int d = 0; d < A; ++d) e.actions.push_back(aval(ep, t, d));
      for (int d = 0; d < Q; ++d) e.proprio.push_back(qval(ep, t, d));
    }
    src.add(std::move(e));
  }
  return src;
}

void expect_batches_equal(const Batch& x, const Batch& y) {
  EXPECT_EQ(x.epoch, y.epoch);
  EXPECT_EQ(x.step, y.step);
  ASSERT_EQ(x.refs.size(), y.refs.size());
  for (size_t i = 0; i < x.refs.size(); ++i) EXPECT_EQ(x.refs[i], y.refs[i]);
  EXPECT_EQ(x.z, y.z);
  EXPECT_EQ(x.a, y.a);
  EXPECT_EQ(x.q, y.q);
}

NormStats some_stats() {
  NormStats s;
  s.action_mean = {5.0f, -2.0f};
  s.action_std = {2.0f, 4.0f};
  s.proprio_mean = {1.0f, 0.5f, -3.0f};
  s.proprio_std = {0.5f, 2.0f, 8.0f};
  return s;
}

}  // namespace

TEST(Assembler, HandComputedSliceContents) {
  // One episode id 1 of T = 12; slice start 1, frames 3, frameskip 3 → frames 1, 4, 7; env steps [1, 10).
  MemorySliceSource src = make_source({9, 12}, /*N=*/2, /*E=*/3, /*A=*/2, /*Q=*/3);
  const SliceSpec spec{3, 3};
  NormStats id = norm_stats_identity(2, 3);
  SliceAssembler as(src, spec, id, {1});
  EXPECT_EQ(as.model_action_dim(), 6);
  Batch b;
  as.assemble(b, {{1, 1}});
  ASSERT_EQ(b.B, 1);
  ASSERT_EQ(b.T, 3);
  ASSERT_EQ(b.A, 6);
  const int64_t frames[3] = {1, 4, 7};
  for (int n = 0; n < 3; ++n)
    for (int tok = 0; tok < 2; ++tok)
      for (int c = 0; c < 3; ++c) EXPECT_EQ(b.z[(n * 2 + tok) * 3 + c], zval(1, frames[n], tok, c));
  // Model action 1 = env actions 4, 5, 6 time-major then dim: (x4, y4, x5, y5, x6, y6).
  const std::vector<float> a1 = {1040, 1041, 1050, 1051, 1060, 1061};
  for (int k = 0; k < 6; ++k) EXPECT_EQ(b.a[1 * 6 + k], a1[k]) << k;
  // Model action 2 ends at env step 9 = the last step of the slice (start + (W+1)·f − 1).
  EXPECT_EQ(b.a[2 * 6 + 5], 1091.0f);
  for (int n = 0; n < 3; ++n)
    for (int d = 0; d < 3; ++d) EXPECT_EQ(b.q[n * 3 + d], qval(1, frames[n], d));
  // The last valid start of T = 12 is 12 − 9 = 3; start 4 runs past the end.
  EXPECT_NO_THROW(as.assemble(b, {{1, 3}}));
  EXPECT_THROW(as.assemble(b, {{1, 4}}), Error);
  EXPECT_THROW(as.assemble(b, {{0, 0}}), Error);  // episode 0 not prepared
}

TEST(Assembler, NormalizesEachEnvActionBeforeConcatenation) {
  MemorySliceSource src = make_source({10}, 1, 1, 2, 3);
  const NormStats s = some_stats();
  SliceAssembler as(src, SliceSpec{2, 2}, s, {0});
  Batch b;
  as.assemble(b, {{0, 5}});  // frames 5, 7; env actions 5, 6 | 7, 8
  const int env_steps[2][2] = {{5, 6}, {7, 8}};
  for (int n = 0; n < 2; ++n)
    for (int j = 0; j < 2; ++j)
      for (int d = 0; d < 2; ++d) {
        const float want = (aval(0, env_steps[n][j], d) - s.action_mean[d]) / s.action_std[d];
        EXPECT_FLOAT_EQ(b.a[n * 4 + j * 2 + d], want) << n << " " << j << " " << d;
      }
  for (int n = 0; n < 2; ++n)
    for (int d = 0; d < 3; ++d)
      EXPECT_FLOAT_EQ(b.q[n * 3 + d], (qval(0, 5 + 2 * n, d) - s.proprio_mean[d]) / s.proprio_std[d]);
  // Without feature statistics the features pass through raw.
  EXPECT_EQ(b.z[1], zval(0, 7, 0, 0));
}

TEST(Assembler, StandardizesFeaturesPerTokenAndChannelWhenStatsHaveThem) {
  MemorySliceSource src = make_source({10}, 2, 3, 2, 3);
  NormStats s = some_stats();
  for (int d = 0; d < 6; ++d) s.feature_mean.push_back(float(d * 7)), s.feature_std.push_back(0.5f + float(d));
  SliceAssembler as(src, SliceSpec{2, 2}, s, {0});
  Batch b;
  as.assemble(b, {{0, 5}});  // frames 5, 7
  for (int n = 0; n < 2; ++n)
    for (int tok = 0; tok < 2; ++tok)
      for (int c = 0; c < 3; ++c) {
        const int d = tok * 3 + c;
        EXPECT_FLOAT_EQ(b.z[(n * 2 + tok) * 3 + c], (zval(0, 5 + 2 * n, tok, c) - s.feature_mean[d]) / s.feature_std[d]);
      }
  s.feature_mean.pop_back(), s.feature_std.pop_back();  // 5 values for 2 tokens x 3: refused
  EXPECT_THROW(SliceAssembler(src, SliceSpec{2, 2}, s, {0}), Error);
}

TEST(Loader, PrefetchDeliversTheSynchronousBatchesAcrossEpochs) {
  MemorySliceSource src = make_source({30, 25, 9, 40, 22}, 4, 8, 2, 3);
  SliceIndex idx(SliceMode::every_offset, SliceSpec{4, 5}, {0, 1, 3, 4}, {30, 25, 40, 22}, 1);
  // 11 + 6 + 21 + 3 = 41 slices → 5 steps of 8 per epoch.
  ASSERT_EQ(idx.size(), 41);
  LoaderConfig cfg;
  cfg.sampler.global_batch = 8;
  cfg.sampler.seed = 17;
  cfg.prefetch = 2;
  const NormStats s = some_stats();
  Loader loader(src, idx, s, cfg);
  ASSERT_EQ(loader.steps_per_epoch(), 5);
  DistributedSampler sampler(idx.size(), cfg.sampler);
  SliceAssembler as(src, idx.spec(), s, idx.episodes());
  std::vector<int64_t> order;
  for (int64_t e = 0; e < 3; ++e) {
    sampler.epoch_order(order, e);
    for (int64_t k = 0; k < 5; ++k) {
      Batch want;
      loader_make_batch(want, sampler, idx, as, order, e, k);
      Batch got = loader.next();
      expect_batches_equal(got, want);
      // And independently of the assembler: the first slice's first token of its last frame.
      const SliceRef r = got.refs[0];
      EXPECT_EQ(got.z[(3 * 4 + 0) * 8 + 0], zval(r.episode, r.start + 15, 0, 0));
      loader.recycle(std::move(got));
    }
  }
}

TEST(Loader, SameGlobalBatchForOneTwoFourRanks) {
  MemorySliceSource src = make_source({30, 25, 40, 22, 35}, 2, 4, 2, 3);
  const std::vector<int64_t> eps = {0, 1, 2, 3, 4};
  const std::vector<int64_t> lens = {30, 25, 40, 22, 35};
  const NormStats s = some_stats();
  for (SliceMode mode : {SliceMode::every_offset, SliceMode::droid_random}) {
    // droid_random at 4 frames, frameskip 5 (20 steps): every trajectory valid; 5 items → G = 4.
    const int64_t G = mode == SliceMode::every_offset ? 8 : 4;
    SliceIndex idx(mode, SliceSpec{4, 5}, eps, lens, 3);
    auto make_cfg = [&](int rank, int world) {
      LoaderConfig c;
      c.sampler.global_batch = G;
      c.sampler.rank = rank;
      c.sampler.world = world;
      c.sampler.seed = 99;
      c.prefetch = 3;
      return c;
    };
    Loader ref(src, idx, s, make_cfg(0, 1));
    std::vector<Batch> ref_batches;
    for (int k = 0; k < 2 * ref.steps_per_epoch(); ++k) ref_batches.push_back(ref.next());
    for (int world : {2, 4}) {
      std::vector<std::unique_ptr<Loader>> ranks;
      for (int r = 0; r < world; ++r) ranks.push_back(std::make_unique<Loader>(src, idx, s, make_cfg(r, world)));
      for (const Batch& want : ref_batches) {
        std::vector<float> z, a, q;
        std::vector<SliceRef> refs;
        for (auto& l : ranks) {
          Batch b = l->next();
          ASSERT_EQ(b.B, G / world);
          ASSERT_EQ(b.step, want.step);
          z.insert(z.end(), b.z.begin(), b.z.end());
          a.insert(a.end(), b.a.begin(), b.a.end());
          q.insert(q.end(), b.q.begin(), b.q.end());
          refs.insert(refs.end(), b.refs.begin(), b.refs.end());
        }
        EXPECT_EQ(refs, want.refs) << "world " << world;
        EXPECT_EQ(z, want.z);
        EXPECT_EQ(a, want.a);
        EXPECT_EQ(q, want.q);
      }
    }
  }
}

TEST(Loader, ResumeStartsAtTheRequestedStep) {
  MemorySliceSource src = make_source({30, 25, 40}, 2, 2, 2, 3);
  SliceIndex idx(SliceMode::every_offset, SliceSpec{4, 5}, {0, 1, 2}, {30, 25, 40}, 3);
  LoaderConfig c;
  c.sampler.global_batch = 4;
  const NormStats s = some_stats();
  Loader full(src, idx, s, c);
  const int64_t spe = full.steps_per_epoch();
  std::vector<Batch> all;
  for (int64_t k = 0; k < spe + 3; ++k) all.push_back(full.next());
  c.start_epoch = 1;
  c.start_step = 2;
  Loader resumed(src, idx, s, c);
  expect_batches_equal(resumed.next(), all[spe + 2]);
  c.start_step = spe;  // not a step of an epoch
  EXPECT_THROW(Loader(src, idx, s, c), Error);
}

namespace {
// Fails on the k-th read_features call (counting from 0), to check the exception crosses the thread.
class FailingSource final : public SliceSource {
 public:
  FailingSource(const MemorySliceSource& inner, int fail_at) : inner_(inner), fail_at_(fail_at) {}
  int64_t n_episodes() const override { return inner_.n_episodes(); }
  int64_t length(int64_t ep) const override { return inner_.length(ep); }
  int tokens() const override { return inner_.tokens(); }
  int width() const override { return inner_.width(); }
  int action_dim() const override { return inner_.action_dim(); }
  int proprio_dim() const override { return inner_.proprio_dim(); }
  void read_features(float* out, int64_t ep, const int64_t* frames, int n) const override {
    if (calls_++ == fail_at_) JWM_FAIL("features.h5: dataset /episodes/{:06d}/z truncated (test)", ep);
    inner_.read_features(out, ep, frames, n);
  }
  void read_actions(float* out, int64_t ep) const override { inner_.read_actions(out, ep); }
  void read_proprio(float* out, int64_t ep) const override { inner_.read_proprio(out, ep); }

 private:
  const MemorySliceSource& inner_;
  int fail_at_;
  mutable std::atomic<int> calls_{0};
};
}  // namespace

TEST(Loader, ThreadExceptionIsRethrownAfterEarlierBatches) {
  MemorySliceSource mem = make_source({30, 30, 30}, 2, 2, 2, 3);
  FailingSource src(mem, /*fail_at=*/4 * 2 + 1);  // B = 4 reads per batch: batches 0, 1 fine, batch 2 fails
  SliceIndex idx(SliceMode::every_offset, SliceSpec{4, 5}, {0, 1, 2}, {30, 30, 30}, 3);
  LoaderConfig c;
  c.sampler.global_batch = 4;
  c.prefetch = 8;
  Loader l(src, idx, norm_stats_identity(2, 3), c);
  EXPECT_EQ(l.next().step, 0);
  EXPECT_EQ(l.next().step, 1);
  try {
    l.next();
    FAIL() << "expected the prefetch thread's error";
  } catch (const Error& e) {
    EXPECT_NE(std::string(e.what()).find("truncated (test)"), std::string::npos) << e.what();
  }
  EXPECT_THROW(l.next(), Error);  // stays failed, never hangs
}

TEST(Loader, ShutdownWhileTheQueueIsFullOrEmpty) {
  MemorySliceSource src = make_source({30, 30}, 2, 2, 2, 3);
  SliceIndex idx(SliceMode::every_offset, SliceSpec{4, 5}, {0, 1}, {30, 30}, 3);
  LoaderConfig c;
  c.sampler.global_batch = 2;
  c.prefetch = 1;
  // Each destructor joins a thread that is blocked on a full queue or mid-assembly. A join that never
  // returns is the failure mode, so the loop runs under a deadline; batches taken must be whole.
  auto run = std::async(std::launch::async, [&] {
    int64_t taken = 0;
    for (int rep = 0; rep < 20; ++rep) {
      Loader l(src, idx, norm_stats_identity(2, 3), c);
      if (rep % 2) {
        const Batch b = l.next();
        EXPECT_EQ(b.B, 2);
        EXPECT_EQ(b.refs.size(), 2u);
        EXPECT_EQ(b.z.size(), static_cast<size_t>(b.B) * b.T * b.N * b.E);
        ++taken;
      }
    }
    return taken;
  });
  ASSERT_EQ(run.wait_for(std::chrono::seconds(60)), std::future_status::ready)
      << "a Loader destructor did not return within 60 s (shutdown deadlock)";
  EXPECT_EQ(run.get(), 10);
}

TEST(Loader, NoFullBatchIsAnError) {
  MemorySliceSource src = make_source({21}, 1, 1, 2, 3);
  SliceIndex idx(SliceMode::every_offset, SliceSpec{4, 5}, {0}, {21}, 0);  // 2 slices
  LoaderConfig c;
  c.sampler.global_batch = 8;
  EXPECT_THROW(Loader(src, idx, norm_stats_identity(2, 3), c), Error);
}

// ---- the feature-cache-backed source ---------------------------------------------------------------

namespace {


// Token k of a 2×2 frame = the RGB values of pixel k, so expected features are read off the frames.
class PixelEncoder final : public FrameEncoder {
 public:
  PixelEncoder() {
    id_.name = "test_pixels";
    id_.weights_hash = "builtin:pixels";
    id_.resolution = 2;
    id_.grid_h = 2;
    id_.grid_w = 2;
    id_.width = 3;
  }
  const EncoderIdentity& identity() const override { return id_; }
  void encode(float* out, const uint8_t* rgb, int64_t B, int H, int W) override {
    for (int64_t i = 0; i < B * H * W * 3; ++i) out[i] = static_cast<float>(rgb[i]);  // (B, 4, 3)
  }

 private:
  EncoderIdentity id_;
};

}  // namespace

TEST(Loader, FeatureCacheSourceGivesTheSameBatchesAsTheRawData) {
  namespace fs = std::filesystem;
  const fs::path dir = fs::temp_directory_path() / ("jwm_test_loader_" + std::to_string(::getpid()));
  fs::create_directories(dir);
  const std::string data = (dir / "traj.h5").string(), cache = (dir / "cache.h5").string();
  const std::vector<int64_t> lens = {12, 8, 15};
  TrajectoryInfo info;
  info.env = "wall";
  info.control_hz = 10;
  info.provenance = "test_loader";
  info.n_episodes = 3;
  info.action_dim = 2;
  info.proprio_dim = 3;
  info.state_dim = 1;
  info.height = 2;
  info.width = 2;
  MemorySliceSource mem(4, 3, 2, 3);
  {
    TrajectoryWriter w(data, info);
    uint32_t lcg = 7;
    for (int64_t i = 0; i < 3; ++i) {
      Episode ep;
      ep.T = lens[i];
      ep.frames.resize(ep.T * 12);
      for (auto& v : ep.frames) v = static_cast<uint8_t>((lcg = lcg * 1664525u + 1013904223u) >> 24);
      for (int64_t t = 0; t < ep.T; ++t) {
        for (int d = 0; d < 2; ++d) ep.actions.push_back(aval(i, t, d));
        for (int d = 0; d < 3; ++d) ep.proprio.push_back(qval(i, t, d) * 0.1f);
        ep.state.push_back(static_cast<float>(t));
      }
      MemorySliceSource::Ep m;
      m.T = ep.T;
      m.z.assign(ep.frames.begin(), ep.frames.end());  // PixelEncoder's output, (T, 4, 3)
      m.actions = ep.actions;
      m.proprio = ep.proprio;
      mem.add(std::move(m));
      w.write_episode(i, ep);
    }
    w.finalize();
  }
  Comm comm;
  PixelEncoder enc;
  FeatureCacheOptions o;
  o.data = data;
  o.out = cache;
  o.progress = false;
  o.command = "test_loader";
  feature_cache_build(comm, enc, o);

  FeatureCacheReader reader(cache);
  FeatureCacheSliceSource src(reader);
  ASSERT_EQ(src.n_episodes(), 3);
  ASSERT_EQ(src.tokens(), 4);
  ASSERT_EQ(src.width(), 3);
  ASSERT_EQ(src.action_dim(), 2);
  ASSERT_EQ(src.proprio_dim(), 3);
  const NormStats s_cache = norm_stats_compute(src, {0, 2});
  const NormStats s_mem = norm_stats_compute(mem, {0, 2});
  EXPECT_EQ(s_cache.action_mean, s_mem.action_mean);
  EXPECT_EQ(s_cache.proprio_std, s_mem.proprio_std);
  SliceIndex idx(SliceMode::every_offset, SliceSpec{3, 2}, {0, 1, 2}, lens, 5);  // 7 + 3 + 10 slices
  ASSERT_EQ(idx.size(), 20);
  LoaderConfig c;
  c.sampler.global_batch = 4;
  c.sampler.seed = 11;
  Loader from_cache(src, idx, s_mem, c), from_mem(mem, idx, s_mem, c);
  for (int k = 0; k < 2 * from_cache.steps_per_epoch(); ++k) expect_batches_equal(from_cache.next(), from_mem.next());
  fs::remove_all(dir);
}

TEST(TrainingData, SplitStatsFileAndIndices) {
  namespace fs = std::filesystem;
  std::vector<int64_t> lens;
  for (int i = 0; i < 20; ++i) lens.push_back(18 + 2 * i);  // 18..56
  MemorySliceSource src = make_source(lens, 1, 2, 2, 3);
  const std::string path = (fs::temp_directory_path() / ("jwm_test_td_" + std::to_string(::getpid()) + ".json")).string();
  fs::remove(path);
  DataConfig cfg;  // 4 frames, frameskip 5, val 8 frames, 0.9, seed 234
  TrainingData d = training_data_prepare(src, cfg, path);
  ASSERT_TRUE(fs::exists(path));
  EXPECT_EQ(d.split.train.size(), 18u);
  EXPECT_EQ(d.split.val.size(), 2u);
  const DataSplit again = split_train_val(20, 0.9, 234);
  EXPECT_EQ(d.split.train, again.train);
  // Stats are the train split's, and what was written is what is used.
  const NormStats want = norm_stats_compute(src, d.split.train);
  EXPECT_EQ(d.stats.action_mean, want.action_mean);
  EXPECT_EQ(d.stats.proprio_std, want.proprio_std);
  EXPECT_EQ(norm_stats_read(path).action_std, want.action_std);
  // Train index: every offset, max(0, T − 20 + 1) per train episode (T = 18 has none); val at 8 frames: T − 40 + 1.
  int64_t n_train = 0, n_val = 0;
  for (int64_t e : d.split.train) n_train += std::max<int64_t>(0, lens[e] - 20 + 1);
  for (int64_t e : d.split.val) n_val += std::max<int64_t>(0, lens[e] - 40 + 1);
  EXPECT_EQ(d.train->size(), n_train);
  EXPECT_EQ(d.val->size(), n_val);
  EXPECT_EQ(d.val->spec().frames, 8);
  for (int64_t i = 0; i < d.train->size(); ++i) {
    const int64_t ep = d.train->resolve(i, 0, 0).episode;
    ASSERT_TRUE(std::binary_search(d.split.train.begin(), d.split.train.end(), ep)) << "val episode in train slices";
  }
  // A resumed run reads the stored stats instead of recomputing them.
  NormStats stored = norm_stats_identity(2, 3);
  stored.action_mean = {0.25f, -0.5f};
  norm_stats_write(path, stored);
  EXPECT_EQ(training_data_prepare(src, cfg, path).stats.action_mean, stored.action_mean);
  norm_stats_write(path, norm_stats_identity(4, 3));  // dims of another dataset
  EXPECT_THROW(training_data_prepare(src, cfg, path), Error);
  fs::remove(path);
  const TrainingData non_root = training_data_prepare(src, cfg, path, /*write_stats=*/false);
  EXPECT_FALSE(fs::exists(path));
  EXPECT_EQ(non_root.stats.action_mean, want.action_mean);
  cfg.normalize = false;
  const TrainingData raw = training_data_prepare(src, cfg, "");
  EXPECT_EQ(raw.stats.action_std, std::vector<float>(2, 1.0f));
  EXPECT_EQ(raw.stats.proprio_mean, std::vector<float>(3, 0.0f));
  EXPECT_FALSE(fs::exists(path));
}
