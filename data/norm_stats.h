// norm_stats.h — action and proprio z-score statistics of the train split, stored with the run as JSON.
// defines: NormStats, norm_stats_compute, norm_stats_identity, norm_stats_write, norm_stats_read,
//          norm_stats_apply
//
// As the reference datasets (jepa-wms-code.md §2): per dimension, mean and unbiased std (torch.std,
// divisor n−1) over all (trajectory, time) entries of the TRAIN episodes; applied to env actions and proprio
// before frameskip concatenation, so every concatenated env action uses the same per-dim stats.
// [ours] Rows counted: proprio all T rows; actions the first T−1 rows, because trajectory.h's last action row
// is padding (zeros) that no env step executed. A dimension whose std is 0 (constant) gets std = 1 (the
// reference would divide by zero). DROID/Franka in the reference are never normalized: norm_stats_identity.
#pragma once
#include <cstdint>
#include <string>
#include <vector>

namespace jwm {

class SliceSource;

struct NormStats {
  std::vector<float> action_mean, action_std;    // (A_env)
  std::vector<float> proprio_mean, proprio_std;  // (Q)
  int64_t action_rows = 0, proprio_rows = 0;     // entries the statistics were computed over
  std::string note;                              // provenance (split seed, dataset, ...)
};

NormStats norm_stats_compute(const SliceSource& src, const std::vector<int64_t>& train_episodes);
NormStats norm_stats_identity(int action_dim, int proprio_dim);  // μ = 0, σ = 1

// Writes path.partial then renames it to path (never a half-written file at path).
void norm_stats_write(const std::string& path, const NormStats& s);
// Errors name the file and the key that is missing or has the wrong length/type.
NormStats norm_stats_read(const std::string& path);

// x (rows, dim) ← (x − mean) / std, in place.
void norm_stats_apply(float* x, const std::vector<float>& mean, const std::vector<float>& std, int64_t rows,
                      int64_t dim);

}  // namespace jwm
