// slices.cpp — slice enumeration, DROID-mode draws and the train/val split.
#include "data/slices.h"

#include <algorithm>
#include <cmath>
#include <cstring>

#include "base/check.h"

namespace jwm {

namespace {
constexpr uint64_t kSplitTag = 0x53504c4954ull;  // "SPLIT"
constexpr uint64_t kDroidTag = 0x44524f4944ull;  // "DROID"
}  // namespace

// ---- MemorySliceSource -----------------------------------------------------------------------------

void MemorySliceSource::add(Ep ep) {
  const size_t T = static_cast<size_t>(ep.T);
  JWM_CHECK(ep.T >= 0, "MemorySliceSource: negative length {}", ep.T);
  JWM_CHECK(ep.z.size() == T * N_ * E_, "MemorySliceSource: z has {} floats, expected (T={}, N={}, E={})", ep.z.size(),
            T, N_, E_);
  JWM_CHECK(ep.actions.size() == T * A_, "MemorySliceSource: actions has {} floats, expected (T={}, A={})",
            ep.actions.size(), T, A_);
  JWM_CHECK(ep.proprio.size() == T * Q_, "MemorySliceSource: proprio has {} floats, expected (T={}, Q={})",
            ep.proprio.size(), T, Q_);
  eps_.push_back(std::move(ep));
}

int64_t MemorySliceSource::length(int64_t ep) const {
  JWM_CHECK(ep >= 0 && ep < n_episodes(), "MemorySliceSource: episode {} out of range [0, {})", ep, n_episodes());
  return eps_[ep].T;
}

void MemorySliceSource::read_features(float* out, int64_t ep, const int64_t* frames, int n) const {
  const Ep& e = eps_.at(static_cast<size_t>(ep));
  const size_t frame_floats = static_cast<size_t>(N_) * E_;
  for (int i = 0; i < n; ++i) {
    JWM_CHECK(frames[i] >= 0 && frames[i] < e.T, "MemorySliceSource: frame {} out of range [0, {}) in episode {}",
              frames[i], e.T, ep);
    std::memcpy(out + i * frame_floats, e.z.data() + frames[i] * frame_floats, frame_floats * sizeof(float));
  }
}

void MemorySliceSource::read_actions(float* out, int64_t ep) const {
  const Ep& e = eps_.at(static_cast<size_t>(ep));
  std::copy(e.actions.begin(), e.actions.end(), out);
}

void MemorySliceSource::read_proprio(float* out, int64_t ep) const {
  const Ep& e = eps_.at(static_cast<size_t>(ep));
  std::copy(e.proprio.begin(), e.proprio.end(), out);
}

// ---- slices ----------------------------------------------------------------------------------------

SliceMode slice_mode_parse(const std::string& s) {
  if (s == "every_offset") return SliceMode::every_offset;
  if (s == "droid_random") return SliceMode::droid_random;
  JWM_FAIL("slice mode '{}': expected every_offset or droid_random", s);
}

const char* slice_mode_name(SliceMode m) { return m == SliceMode::every_offset ? "every_offset" : "droid_random"; }

int64_t slice_count(int64_t T, const SliceSpec& spec) {
  JWM_CHECK(spec.frames >= 1 && spec.frameskip >= 1, "slice spec: frames ({}) and frameskip ({}) must be >= 1",
            spec.frames, spec.frameskip);
  return std::max<int64_t>(0, T - spec.span() + 1);
}

DataSplit split_train_val(int64_t n_episodes, double train_ratio, uint64_t seed) {
  JWM_CHECK(n_episodes >= 0, "split: negative episode count {}", n_episodes);
  JWM_CHECK(train_ratio >= 0.0 && train_ratio <= 1.0, "split: train ratio {} not in [0, 1]", train_ratio);
  std::vector<int64_t> perm;
  rng_permutation(perm, n_episodes, rng_key(seed, kSplitTag));
  // int(ratio·n) as Python would; the small epsilon keeps 0.9·10 = 8.999… from truncating to 8.
  const int64_t n_train = std::min<int64_t>(n_episodes, static_cast<int64_t>(std::floor(train_ratio * n_episodes + 1e-9)));
  DataSplit s;
  s.train.assign(perm.begin(), perm.begin() + n_train);
  s.val.assign(perm.begin() + n_train, perm.end());
  std::sort(s.train.begin(), s.train.end());
  std::sort(s.val.begin(), s.val.end());
  return s;
}

SliceIndex::SliceIndex(SliceMode mode, const SliceSpec& spec, std::vector<int64_t> episodes,
                       const std::vector<int64_t>& lengths, uint64_t seed, int max_attempts)
    : mode_(mode), spec_(spec), episodes_(std::move(episodes)), seed_(seed), max_attempts_(max_attempts) {
  JWM_CHECK(lengths.size() == episodes_.size(), "SliceIndex: {} lengths for {} episodes", lengths.size(),
            episodes_.size());
  JWM_CHECK(max_attempts_ >= 1, "SliceIndex: max_attempts must be >= 1, got {}", max_attempts_);
  counts_.resize(episodes_.size());
  for (size_t i = 0; i < episodes_.size(); ++i) counts_[i] = slice_count(lengths[i], spec_);
  if (mode_ == SliceMode::every_offset) {
    int64_t total = 0;
    for (int64_t c : counts_) total += c;
    slices_.reserve(static_cast<size_t>(total));
    for (size_t i = 0; i < episodes_.size(); ++i)
      for (int64_t s = 0; s < counts_[i]; ++s) slices_.push_back({episodes_[i], s});
  }
}

SliceRef SliceIndex::resolve(int64_t item, int64_t epoch, int64_t position) const {
  JWM_CHECK(item >= 0 && item < size(), "SliceIndex: item {} out of range [0, {})", item, size());
  if (mode_ == SliceMode::every_offset) return slices_[static_cast<size_t>(item)];
  // droid_random: the stream depends only on (seed, epoch, position), never on rank or world size.
  uint64_t st = rng_key(seed_, kDroidTag, static_cast<uint64_t>(epoch), static_cast<uint64_t>(position));
  int64_t traj = item;
  for (int attempt = 0; attempt < max_attempts_; ++attempt) {
    if (counts_[traj] > 0) {
      const int64_t start = static_cast<int64_t>(rng_uniform_below(st, static_cast<uint64_t>(counts_[traj])));
      return {episodes_[traj], start};
    }
    traj = static_cast<int64_t>(rng_uniform_below(st, static_cast<uint64_t>(episodes_.size())));
  }
  JWM_FAIL("DROID slice sampling: no trajectory with at least {} env steps ((W+1)·f = {}·{}) found in {} attempts "
           "(starting from trajectory {}, epoch {}, position {})",
           spec_.span(), spec_.frames, spec_.frameskip, max_attempts_, episodes_[item], epoch, position);
}

}  // namespace jwm
