// norm_stats.h — action and proprio z-score statistics of the train split, stored with the run as JSON.
// defines: NormStats, norm_stats_compute, norm_stats_identity, norm_stats_write, norm_stats_read,
//          norm_stats_apply, feature_stats_compute, feature_stats_apply, feature_stats_unapply
//
// As the reference datasets (jepa-wms-code.md §2): per dimension, mean and unbiased std (torch.std,
// divisor n−1) over all (trajectory, time) entries of the TRAIN episodes; applied to env actions and proprio
// before frameskip concatenation, so every concatenated env action uses the same per-dim stats.
// [ours] Rows counted: proprio all T rows; actions the first T−1 rows, because trajectory.h's last action row
// is padding (zeros) that no env step executed. A dimension whose std is 0 (constant) gets std = 1 (the
// reference would divide by zero). DROID/Franka in the reference are never normalized: norm_stats_identity.
//
// [ours] Feature standardization (data.standardize_features, off by default = the reference): per (token,
// channel) mean and std of the frozen features over every frame of the TRAIN episodes, applied to the
// predictor's inputs and targets. The reference trains on raw DINO features, whose per-token LayerNorm keeps
// them near unit scale; the built-in pyramid encoder's features are dominated by the static scene (spatial
// variance ≈ 2 per element vs ≈ 7e-3 over episodes and time on Wall, copy-last-frame L2 ≈ 2e-3), so a
// predictor on raw features must be accurate to 1e-6 relative before it beats copying. Standardized, the
// copy baseline is ≈ 0.4. std_eff = sqrt(var + floor²) with floor = 0.01 · rms over (token, channel) of the
// std, so a token the agent never reaches maps to ≈ 0 instead of dividing noise by zero. Planning keeps its
// objective in raw feature space: the world model standardizes the context and un-standardizes predictions.
#pragma once
#include <cstdint>
#include <string>
#include <vector>

namespace jwm {

class SliceSource;

struct NormStats {
  std::vector<float> action_mean, action_std;    // (A_env)
  std::vector<float> proprio_mean, proprio_std;  // (Q)
  std::vector<float> feature_mean, feature_std;  // (N·E), empty: features not standardized
  int64_t action_rows = 0, proprio_rows = 0;     // entries the statistics were computed over
  int64_t feature_rows = 0;                      // frames the feature statistics were computed over
  std::string note;                              // provenance (split seed, dataset, ...)
};

NormStats norm_stats_compute(const SliceSource& src, const std::vector<int64_t>& train_episodes);
NormStats norm_stats_identity(int action_dim, int proprio_dim);  // μ = 0, σ = 1
// Fills s.feature_mean / feature_std / feature_rows from every frame of the episodes (two passes in double,
// one episode in memory at a time).
void feature_stats_compute(NormStats& s, const SliceSource& src, const std::vector<int64_t>& train_episodes);

// Writes path atomically (file_write_atomic: never a half-written file at path).
void norm_stats_write(const std::string& path, const NormStats& s);
// Errors name the file and the key that is missing or has the wrong length/type.
NormStats norm_stats_read(const std::string& path);

// x (rows, dim) ← (x − mean) / std, in place.
void norm_stats_apply(float* x, const std::vector<float>& mean, const std::vector<float>& std, int64_t rows,
                      int64_t dim);
// z (frames, N·E) ← (z − feature_mean) / feature_std, in place; no-op when s has no feature statistics.
void feature_stats_apply(const NormStats& s, float* z, int64_t frames);
// z (frames, N·E) ← z · feature_std + feature_mean, in place (raw feature space); no-op without statistics.
void feature_stats_unapply(const NormStats& s, float* z, int64_t frames);

}  // namespace jwm
