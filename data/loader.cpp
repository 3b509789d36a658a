// loader.cpp — batch assembly (normalize, then frameskip-concatenate) and the prefetch thread.
#include "data/loader.h"

#include <algorithm>
#include <cstring>
#include <filesystem>

#include "base/check.h"
#include "data/feature_cache.h"

namespace jwm {

// ---- FeatureCacheSliceSource -----------------------------------------------------------------------

FeatureCacheSliceSource::FeatureCacheSliceSource(const FeatureCacheReader& cache) : cache_(cache) {}
int64_t FeatureCacheSliceSource::n_episodes() const { return cache_.n_episodes(); }
int64_t FeatureCacheSliceSource::length(int64_t ep) const { return cache_.episode_length(ep); }
int FeatureCacheSliceSource::tokens() const { return cache_.info().n_tokens; }
int FeatureCacheSliceSource::width() const { return cache_.info().width; }
int FeatureCacheSliceSource::action_dim() const { return cache_.info().action_dim; }
int FeatureCacheSliceSource::proprio_dim() const { return cache_.info().proprio_dim; }

void FeatureCacheSliceSource::read_features(float* out, int64_t ep, const int64_t* frames, int n) const {
  cache_.read_features(out, ep, std::vector<int64_t>(frames, frames + n));
}

void FeatureCacheSliceSource::read_actions(float* out, int64_t ep) const {
  const std::vector<float> a = cache_.read_actions(ep);  // (T, A)
  std::copy(a.begin(), a.end(), out);
}

void FeatureCacheSliceSource::read_proprio(float* out, int64_t ep) const {
  const std::vector<float> q = cache_.read_proprio(ep);  // (T, Q)
  std::copy(q.begin(), q.end(), out);
}

// ---- SliceAssembler --------------------------------------------------------------------------------

SliceAssembler::SliceAssembler(const SliceSource& src, const SliceSpec& spec, const NormStats& stats,
                               const std::vector<int64_t>& episodes)
    : src_(src), spec_(spec) {
  const int A = src.action_dim(), Q = src.proprio_dim();
  if (!stats.feature_mean.empty()) {
    JWM_CHECK(int64_t(stats.feature_mean.size()) == int64_t(src.tokens()) * src.width(),
              "feature statistics have {} entries, the source has {} tokens x {} features", stats.feature_mean.size(),
              src.tokens(), src.width());
    feat_.feature_mean = stats.feature_mean;
    feat_.feature_std = stats.feature_std;
  }
  JWM_CHECK(static_cast<int>(stats.action_mean.size()) == A,
            "normalization statistics have {} action dims, the source has {}", stats.action_mean.size(), A);
  JWM_CHECK(static_cast<int>(stats.proprio_mean.size()) == Q,
            "normalization statistics have {} proprio dims, the source has {}", stats.proprio_mean.size(), Q);
  actions_.resize(static_cast<size_t>(src.n_episodes()));
  proprio_.resize(static_cast<size_t>(src.n_episodes()));
  for (int64_t ep : episodes) {
    JWM_CHECK(ep >= 0 && ep < src.n_episodes(), "loader: episode {} out of range [0, {})", ep, src.n_episodes());
    const int64_t T = src.length(ep);
    auto& a = actions_[ep];
    auto& q = proprio_[ep];
    a.resize(static_cast<size_t>(T) * A);
    q.resize(static_cast<size_t>(T) * Q);
    src.read_actions(a.data(), ep);
    src.read_proprio(q.data(), ep);
    // Before concatenation, as the reference datasets: every env action of a chunk uses the same stats.
    norm_stats_apply(a.data(), stats.action_mean, stats.action_std, T, A);
    norm_stats_apply(q.data(), stats.proprio_mean, stats.proprio_std, T, Q);
  }
}

void SliceAssembler::assemble(Batch& out, const std::vector<SliceRef>& refs) const {
  const int T = spec_.frames, f = spec_.frameskip;
  const int N = src_.tokens(), E = src_.width(), Ae = src_.action_dim(), Q = src_.proprio_dim();
  const int A = f * Ae;
  const int64_t B = static_cast<int64_t>(refs.size());
  out.B = B;
  out.T = T;
  out.N = N;
  out.E = E;
  out.A = A;
  out.Q = Q;
  out.refs = refs;
  out.z.resize(static_cast<size_t>(B) * T * N * E);
  out.a.resize(static_cast<size_t>(B) * T * A);
  out.q.resize(static_cast<size_t>(B) * T * Q);
  std::vector<int64_t> frames(T);
  for (int64_t b = 0; b < B; ++b) {
    const SliceRef& r = refs[b];
    const auto& act = actions_.at(static_cast<size_t>(r.episode));  // (T_ep, Ae)
    const auto& pro = proprio_.at(static_cast<size_t>(r.episode));  // (T_ep, Q)
    JWM_CHECK(!pro.empty(), "loader: episode {} was not prepared (not in the slice index's episodes)", r.episode);
    const int64_t T_ep = static_cast<int64_t>(pro.size()) / Q;
    JWM_CHECK(r.start >= 0 && r.start + spec_.span() <= T_ep,
              "loader: slice (episode {}, start {}) needs {} env steps, episode has {}", r.episode, r.start,
              spec_.span(), T_ep);
    for (int n = 0; n < T; ++n) frames[n] = r.start + static_cast<int64_t>(n) * f;
    src_.read_features(out.z.data() + static_cast<size_t>(b) * T * N * E, r.episode, frames.data(), T);
    feature_stats_apply(feat_, out.z.data() + static_cast<size_t>(b) * T * N * E, T);
    for (int n = 0; n < T; ++n) {
      // "(n f) d → n (f d)": the f env actions after frame n are contiguous rows, so one copy of f·Ae floats.
      std::memcpy(out.a.data() + (static_cast<size_t>(b) * T + n) * A, act.data() + frames[n] * Ae,
                  static_cast<size_t>(A) * sizeof(float));
      std::memcpy(out.q.data() + (static_cast<size_t>(b) * T + n) * Q, pro.data() + frames[n] * Q,
                  static_cast<size_t>(Q) * sizeof(float));
    }
  }
}

void loader_make_batch(Batch& out, const DistributedSampler& sampler, const SliceIndex& index,
                       const SliceAssembler& assembler, const std::vector<int64_t>& order, int64_t epoch,
                       int64_t step) {
  std::vector<DistributedSampler::Draw> draws;
  sampler.local_draws(draws, order, step);
  std::vector<SliceRef> refs(draws.size());
  for (size_t j = 0; j < draws.size(); ++j) refs[j] = index.resolve(draws[j].item, epoch, draws[j].position);
  assembler.assemble(out, refs);
  out.epoch = epoch;
  out.step = step;
}

Loader::Loader(const SliceSource& src, const SliceIndex& index, const NormStats& stats, const LoaderConfig& cfg)
    : index_(index),
      sampler_(index.size(), cfg.sampler),
      assembler_(src, index.spec(), stats, index.episodes()),
      cfg_(cfg) {
  JWM_CHECK(cfg_.prefetch >= 1, "loader: prefetch must be >= 1, got {}", cfg_.prefetch);
  JWM_CHECK(sampler_.steps_per_epoch() > 0,
            "loader: {} items ({} slices of {} frames at frameskip {}) give no full global batch of {}", index.size(),
            index.mode() == SliceMode::every_offset ? "every-offset" : "per-trajectory", index.spec().frames,
            index.spec().frameskip, cfg_.sampler.global_batch);
  JWM_CHECK(cfg_.start_epoch >= 0 && cfg_.start_step >= 0 && cfg_.start_step < sampler_.steps_per_epoch(),
            "loader: resume point (epoch {}, step {}) invalid, an epoch has {} steps", cfg_.start_epoch,
            cfg_.start_step, sampler_.steps_per_epoch());
  thread_ = std::thread([this] { run(); });
}

Loader::~Loader() {
  {
    std::lock_guard<std::mutex> lk(mu_);
    stop_ = true;
  }
  cv_space_.notify_all();
  if (thread_.joinable()) thread_.join();
}

void Loader::run() {
  try {
    std::vector<int64_t> order;  // (n) the current epoch's global order
    int64_t epoch = cfg_.start_epoch, step = cfg_.start_step;
    sampler_.epoch_order(order, epoch);
    for (;;) {
      Batch b;
      {
        std::unique_lock<std::mutex> lk(mu_);
        cv_space_.wait(lk, [&] { return stop_ || static_cast<int>(ready_.size()) < cfg_.prefetch; });
        if (stop_) return;
        if (!free_.empty()) {
          b = std::move(free_.back());
          free_.pop_back();
        }
      }
      loader_make_batch(b, sampler_, index_, assembler_, order, epoch, step);
      {
        std::lock_guard<std::mutex> lk(mu_);
        ready_.push_back(std::move(b));
      }
      cv_ready_.notify_one();
      if (++step == sampler_.steps_per_epoch()) {
        step = 0;
        sampler_.epoch_order(order, ++epoch);
      }
    }
  } catch (...) {
    {
      std::lock_guard<std::mutex> lk(mu_);
      error_ = std::current_exception();
    }
    cv_ready_.notify_all();
  }
}

Batch Loader::next() {
  std::unique_lock<std::mutex> lk(mu_);
  cv_ready_.wait(lk, [&] { return !ready_.empty() || error_; });
  if (ready_.empty()) std::rethrow_exception(error_);
  Batch b = std::move(ready_.front());
  ready_.pop_front();
  lk.unlock();
  cv_space_.notify_one();
  return b;
}

void Loader::recycle(Batch&& b) {
  std::lock_guard<std::mutex> lk(mu_);
  if (static_cast<int>(free_.size()) < cfg_.prefetch + 1) free_.push_back(std::move(b));
}

// ---- training_data_prepare -------------------------------------------------------------------------

std::vector<int64_t> source_lengths(const SliceSource& src, const std::vector<int64_t>& episodes) {
  std::vector<int64_t> out(episodes.size());
  for (size_t i = 0; i < episodes.size(); ++i) out[i] = src.length(episodes[i]);
  return out;
}

TrainingData training_data_prepare(const SliceSource& src, const DataConfig& cfg, const std::string& stats_path,
                                   bool write_stats) {
  TrainingData d;
  d.split = split_train_val(src.n_episodes(), cfg.split_ratio, cfg.seed);
  JWM_CHECK(!d.split.train.empty(), "data: no train episode ({} episodes, split ratio {})", src.n_episodes(),
            cfg.split_ratio);
  if (!stats_path.empty() && std::filesystem::exists(stats_path)) {
    d.stats = norm_stats_read(stats_path);
    JWM_CHECK(static_cast<int>(d.stats.action_mean.size()) == src.action_dim() &&
                  static_cast<int>(d.stats.proprio_mean.size()) == src.proprio_dim(),
              "{}: statistics for action dim {} / proprio dim {}, but the data has {} / {}", stats_path,
              d.stats.action_mean.size(), d.stats.proprio_mean.size(), src.action_dim(), src.proprio_dim());
    JWM_CHECK(d.stats.feature_mean.empty() != cfg.standardize_features,
              "{}: {} feature statistics, but data.standardize_features is {} (a resumed run keeps its setting)",
              stats_path, d.stats.feature_mean.empty() ? "has no" : "has", cfg.standardize_features);
    if (cfg.standardize_features)
      JWM_CHECK(int64_t(d.stats.feature_mean.size()) == int64_t(src.tokens()) * src.width(),
                "{}: feature statistics for {} values per frame, but the data has {} tokens x {} features", stats_path,
                d.stats.feature_mean.size(), src.tokens(), src.width());
  } else {
    d.stats = cfg.normalize ? norm_stats_compute(src, d.split.train)
                            : norm_stats_identity(src.action_dim(), src.proprio_dim());
    if (cfg.standardize_features) feature_stats_compute(d.stats, src, d.split.train);
    d.stats.note = fmt::format("{}{}train split: {} of {} episodes, ratio {}, seed {}",
                               cfg.normalize ? "" : "identity, ",
                               cfg.standardize_features ? "features standardized, " : "", d.split.train.size(), src.n_episodes(),
                               cfg.split_ratio, cfg.seed);
    if (!stats_path.empty() && write_stats) norm_stats_write(stats_path, d.stats);
  }
  d.train = std::make_unique<SliceIndex>(cfg.mode, cfg.train, d.split.train, source_lengths(src, d.split.train),
                                         cfg.seed, cfg.max_attempts);
  const SliceSpec val_spec{cfg.val_frames, cfg.train.frameskip};
  // The val stream is decorrelated from train's (a different seed), still a pure function of cfg.seed.
  d.val = std::make_unique<SliceIndex>(cfg.mode, val_spec, d.split.val, source_lengths(src, d.split.val),
                                       rng_key(cfg.seed, 0x56414cull /* "VAL" */), cfg.max_attempts);
  return d;
}

}  // namespace jwm
