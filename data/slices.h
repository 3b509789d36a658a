// slices.h — training slices of W+1 frames at frameskip f over a trajectory/feature source.
// defines: SliceSource, MemorySliceSource, SliceSpec, SliceRef, SliceMode, SliceIndex, DataSplit,
//          slice_count, split_train_val
//
// Conventions (jepa-wms-code.md §2 and §5.6, paper App. "Data slicing"):
//   * A slice (episode i, start s) covers env steps [s, s + (W+1)·f). Its frames are s, s+f, …, s+W·f; its
//     proprio is taken at those frames; model action n is the f env actions a_{s+nf} … a_{s+nf+f−1}
//     concatenated time-major ("(n f) d → n (f d)"), i.e. the action chunk executed after frame n.
//   * Slices per episode of length T: slice_count = max(0, T − (W+1)·f + 1). This is the reference code's
//     bound (TrajSlicerDataset: `range(T − num_frames·frameskip + 1)`); the paper's text says L − (W+1)f,
//     which is one fewer and contradicts its own Wall remark (W = 9, f = 5 on L = 50 has one slice).
//     With trajectory.h's layout the last slice's last action chunk ends on the padding row T−1; that
//     chunk conditions only the last frame, whose prediction is never in the loss.
//   * every_offset mode (simulated datasets): one item per (episode, start), every start offset, stride 1.
//   * droid_random mode: one item per trajectory; each draw samples a start uniformly among the valid ones;
//     a trajectory with no valid start is replaced by another uniformly drawn trajectory, up to
//     max_attempts (then it is an error). Randomness is keyed by (seed, epoch, global draw position), so it
//     does not depend on the rank count.
#pragma once
#include <cstdint>
#include <string>
#include <vector>

#include "base/rng.h"  // rng_key, rng_permutation: the split and the epoch order

namespace jwm {

// Where slices read from. Implementations: MemorySliceSource (tests, bench), the HDF5 feature cache
// (loader.h: FeatureCacheSliceSource once data/feature_cache.h exists). read_features is only ever called by
// one thread at a time (the loader's prefetch thread).
class SliceSource {
 public:
  virtual ~SliceSource() = default;
  virtual int64_t n_episodes() const = 0;
  virtual int64_t length(int64_t ep) const = 0;  // T, frames of episode ep
  virtual int tokens() const = 0;                // N
  virtual int width() const = 0;                 // E
  virtual int action_dim() const = 0;            // env action dim (before frameskip concatenation)
  virtual int proprio_dim() const = 0;           // Q
  // out (n, N, E): the features of frames[0..n) of episode ep.
  virtual void read_features(float* out, int64_t ep, const int64_t* frames, int n) const = 0;
  // out (T, A_env) raw env actions; row t is the action taken after frame t (last row: padding).
  virtual void read_actions(float* out, int64_t ep) const = 0;
  // out (T, Q) raw proprio.
  virtual void read_proprio(float* out, int64_t ep) const = 0;
};

// Everything in RAM; for tests and the loader bench.
class MemorySliceSource final : public SliceSource {
 public:
  struct Ep {
    int64_t T = 0;
    std::vector<float> z;        // (T, N, E)
    std::vector<float> actions;  // (T, A)
    std::vector<float> proprio;  // (T, Q)
  };
  MemorySliceSource(int N, int E, int A, int Q) : N_(N), E_(E), A_(A), Q_(Q) {}
  void add(Ep ep);  // checks the sizes against (T, N, E, A, Q)
  int64_t n_episodes() const override { return static_cast<int64_t>(eps_.size()); }
  int64_t length(int64_t ep) const override;
  int tokens() const override { return N_; }
  int width() const override { return E_; }
  int action_dim() const override { return A_; }
  int proprio_dim() const override { return Q_; }
  void read_features(float* out, int64_t ep, const int64_t* frames, int n) const override;
  void read_actions(float* out, int64_t ep) const override;
  void read_proprio(float* out, int64_t ep) const override;

 private:
  int N_, E_, A_, Q_;
  std::vector<Ep> eps_;
};

struct SliceSpec {
  int frames = 4;     // W + 1
  int frameskip = 5;  // f
  int64_t span() const { return static_cast<int64_t>(frames) * frameskip; }  // env steps covered, (W+1)·f
};

struct SliceRef {
  int64_t episode = 0;
  int64_t start = 0;
  bool operator==(const SliceRef& o) const { return episode == o.episode && start == o.start; }
};

enum class SliceMode { every_offset, droid_random };
SliceMode slice_mode_parse(const std::string& s);  // "every_offset" | "droid_random"
const char* slice_mode_name(SliceMode m);

// max(0, T − (W+1)·f + 1).
int64_t slice_count(int64_t T, const SliceSpec& spec);

// 90/10 split by trajectory: a Fisher–Yates permutation of 0..n−1 driven by rng_splitmix64 seeded with
// rng_key(seed, kSplitTag); train = the first floor(ratio·n) of the permutation, val = the rest
// (torch.utils.data.random_split takes int(ratio·n) the same way). Both lists are then sorted ascending, so
// episode order inside a split does not depend on the permutation (the sampler shuffles anyway).
struct DataSplit {
  std::vector<int64_t> train, val;
};
DataSplit split_train_val(int64_t n_episodes, double train_ratio, uint64_t seed);

// The item space the sampler permutes, and the map item → slice.
class SliceIndex {
 public:
  // episodes: the split's episode ids (e.g. DataSplit::train); lengths: the source's length() of each.
  SliceIndex(SliceMode mode, const SliceSpec& spec, std::vector<int64_t> episodes, const std::vector<int64_t>& lengths,
             uint64_t seed, int max_attempts = 100);
  // every_offset: number of slices; droid_random: number of trajectories (short ones included, they are
  // what the retry is for).
  int64_t size() const { return mode_ == SliceMode::every_offset ? static_cast<int64_t>(slices_.size())
                                                                 : static_cast<int64_t>(episodes_.size()); }
  // The slice for `item` drawn at global position `position` of epoch `epoch` (only droid_random uses them).
  SliceRef resolve(int64_t item, int64_t epoch, int64_t position) const;
  SliceMode mode() const { return mode_; }
  const SliceSpec& spec() const { return spec_; }
  const std::vector<int64_t>& episodes() const { return episodes_; }

 private:
  SliceMode mode_;
  SliceSpec spec_;
  std::vector<int64_t> episodes_;
  std::vector<int64_t> counts_;    // slice_count per entry of episodes_
  std::vector<SliceRef> slices_;   // every_offset: (episode, start), episode-major then start
  uint64_t seed_;
  int max_attempts_;
};

}  // namespace jwm
