// loader.h — batch assembly and the prefetching training loader.
// defines: FeatureCacheSliceSource, Batch, SliceAssembler, loader_make_batch, LoaderConfig, Loader,
//          DataConfig, TrainingData, training_data_prepare, source_lengths
//
// A batch follows the predictor's input convention (docs/predictor.md "Forward"), T = W+1 frames:
//   z (B, T, N, E) frozen features, a (B, T, A) model actions with A = f·A_env (frameskip-concatenated,
//   time-major: a[b, n] = [ā_{s+nf}, ā_{s+nf+1}, …, ā_{s+nf+f−1}] of normalized env actions ā), and
//   q (B, T, Q) normalized proprio at the frames.
// The content of the batch at (epoch, step) is a pure function of (source, index, stats, seed, rank, world):
// the prefetch thread computes exactly what loader_make_batch computes synchronously.
//
// Threading: one background thread assembles up to `prefetch` batches ahead into a bounded queue. It is the
// only thread that calls SliceSource::read_features after construction and it never calls MPI (comm.h's
// MPI_THREAD_SERIALIZED). An exception inside it is stored and re-thrown by next() once the batches queued
// before it are consumed. The destructor stops and joins the thread.
#pragma once
#include <condition_variable>
#include <cstdint>
#include <deque>
#include <exception>
#include <memory>
#include <string>
#include <mutex>
#include <thread>
#include <vector>

#include "data/norm_stats.h"
#include "data/sampler.h"
#include "data/slices.h"

namespace jwm {

class FeatureCacheReader;  // data/feature_cache.h

// The training source: a feature cache (features + the actions/proprio copied from the trajectory dataset).
// The reader must outlive it.
class FeatureCacheSliceSource final : public SliceSource {
 public:
  explicit FeatureCacheSliceSource(const FeatureCacheReader& cache);
  int64_t n_episodes() const override;
  int64_t length(int64_t ep) const override;
  int tokens() const override;
  int width() const override;
  int action_dim() const override;
  int proprio_dim() const override;
  void read_features(float* out, int64_t ep, const int64_t* frames, int n) const override;
  void read_actions(float* out, int64_t ep) const override;
  void read_proprio(float* out, int64_t ep) const override;

 private:
  const FeatureCacheReader& cache_;
};

struct Batch {
  int64_t epoch = 0, step = 0;
  int64_t B = 0;
  int T = 0, N = 0, E = 0, A = 0, Q = 0;
  std::vector<float> z;         // (B, T, N, E)
  std::vector<float> a;         // (B, T, A)
  std::vector<float> q;         // (B, T, Q)
  std::vector<SliceRef> refs;   // (B)
  size_t bytes() const { return (z.size() + a.size() + q.size()) * sizeof(float); }
};

// Holds every used episode's normalized actions and proprio (small) and gathers features per batch.
class SliceAssembler {
 public:
  SliceAssembler(const SliceSource& src, const SliceSpec& spec, const NormStats& stats,
                 const std::vector<int64_t>& episodes);
  int model_action_dim() const { return spec_.frameskip * src_.action_dim(); }
  // out: sized and filled for refs (B); reuses out's buffers when their capacity suffices.
  void assemble(Batch& out, const std::vector<SliceRef>& refs) const;
  const SliceSource& source() const { return src_; }

 private:
  const SliceSource& src_;
  SliceSpec spec_;
  std::vector<std::vector<float>> actions_;  // per episode id: (T, A_env) normalized; empty if unused
  std::vector<std::vector<float>> proprio_;  // per episode id: (T, Q) normalized
  NormStats feat_;                           // feature statistics only (empty: features passed through raw)
};

// The synchronous definition of this rank's batch at (epoch, step); order = sampler.epoch_order(epoch).
void loader_make_batch(Batch& out, const DistributedSampler& sampler, const SliceIndex& index,
                       const SliceAssembler& assembler, const std::vector<int64_t>& order, int64_t epoch, int64_t step);

struct LoaderConfig {
  SamplerConfig sampler;
  int prefetch = 4;                         // batches assembled ahead (queue bound)
  int64_t start_epoch = 0, start_step = 0;  // resume point: the first batch next() returns
};

class Loader {
 public:
  // src, index and stats must outlive the loader. Throws if an epoch has no full batch.
  Loader(const SliceSource& src, const SliceIndex& index, const NormStats& stats, const LoaderConfig& cfg);
  ~Loader();
  Loader(const Loader&) = delete;
  Loader& operator=(const Loader&) = delete;

  // The next batch in (epoch, step) order, crossing epoch boundaries; blocks until it is ready.
  Batch next();
  // Optional: hand a consumed batch back so its buffers are reused (saves page faults on ~12 MB buffers).
  void recycle(Batch&& b);
  int64_t steps_per_epoch() const { return sampler_.steps_per_epoch(); }
  const DistributedSampler& sampler() const { return sampler_; }
  int model_action_dim() const { return assembler_.model_action_dim(); }

 private:
  void run();

  const SliceIndex& index_;
  DistributedSampler sampler_;
  SliceAssembler assembler_;
  LoaderConfig cfg_;

  std::mutex mu_;
  std::condition_variable cv_ready_, cv_space_;
  std::deque<Batch> ready_;
  std::vector<Batch> free_;
  bool stop_ = false;
  std::exception_ptr error_;
  std::thread thread_;
};

// ---- one-call setup for the trainer --------------------------------------------------------------

struct DataConfig {
  SliceMode mode = SliceMode::every_offset;  // droid_random for DROID
  SliceSpec train{4, 5};                     // W+1 = 4 frames at frameskip 5 (paper sims)
  int val_frames = 8;                        // num_frames_val of the reference configs (same frameskip)
  double split_ratio = 0.9;
  uint64_t seed = 234;                       // data.seed: split, slice draws, epoch shuffles
  bool normalize = true;                     // false: identity stats (the reference's DROID/Franka)
  bool standardize_features = false;         // [ours] per (token, channel) z-score of features (norm_stats.h)
  int max_attempts = 100;                    // droid_random retries
};

struct TrainingData {
  DataSplit split;
  NormStats stats;
  std::unique_ptr<SliceIndex> train, val;  // val uses val_frames; empty index if no val episode is long enough
};

// Splits by trajectory, then the statistics: if stats_path exists they are read from it (a resumed run keeps
// the stats it trained with; dims are checked against the source), otherwise computed on the train split
// and, when write_stats, written there (stats_path empty: computed, not written). Under MPI every rank calls
// it and only the root writes (write_stats = comm.is_root()): the computation is deterministic, so ranks
// that compute instead of reading get the same numbers.
TrainingData training_data_prepare(const SliceSource& src, const DataConfig& cfg, const std::string& stats_path,
                                   bool write_stats = true);

// out (episodes.size()): src.length of each.
std::vector<int64_t> source_lengths(const SliceSource& src, const std::vector<int64_t>& episodes);

}  // namespace jwm
