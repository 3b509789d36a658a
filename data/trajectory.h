// trajectory.h — the project's trajectory dataset format (HDF5), schema in docs/data-formats.md.
// defines: TrajectoryInfo, Episode, TrajectoryWriter, TrajectoryReader, trajectory_episode_digest,
//          trajectory_content_hash
//
// One HDF5 file per dataset. Per episode a group /episodes/<index:06d> holding
//   frames  uint8  (T, H, W, 3)   chunked per episode
//   actions float32 (T, A)        env action taken after frame t (the last row is padding, zeros)
//   proprio float32 (T, Q)
//   state   float32 (T, S)        full simulator state (set_state round-trips it)
// and an attribute length = T. Root attributes: env, control_hz, provenance, n_episodes, action_dim,
// proprio_dim, state_dim, height, width, format_version, complete (1 only after finalize()).
// A reader refuses a file whose `complete` is not 1 (an interrupted writer never looks finished).
#pragma once
#include <array>
#include <cstdint>
#include <memory>
#include <string>
#include <vector>

namespace jwm {

struct TrajectoryInfo {
  std::string env;
  double control_hz = 0;
  std::string provenance;  // free text: generator, seed, policy, command line
  int64_t n_episodes = 0;
  int action_dim = 0, proprio_dim = 0, state_dim = 0;
  int height = 0, width = 0;
};

struct Episode {
  int64_t T = 0;
  std::vector<uint8_t> frames;  // (T, H, W, 3)
  std::vector<float> actions;   // (T, A)
  std::vector<float> proprio;   // (T, Q)
  std::vector<float> state;     // (T, S)
};

class TrajectoryWriter {
 public:
  // Creates path + ".partial"; finalize() sets complete=1 and renames it to path.
  TrajectoryWriter(const std::string& path, const TrajectoryInfo& info);
  ~TrajectoryWriter();
  void write_episode(int64_t index, const Episode& ep);
  void finalize();

 private:
  struct Impl;
  std::unique_ptr<Impl> impl_;
};

class TrajectoryReader {
 public:
  explicit TrajectoryReader(const std::string& path);
  ~TrajectoryReader();
  const TrajectoryInfo& info() const;
  int64_t n_episodes() const;
  int64_t episode_length(int64_t i) const;
  // with_frames=false skips the (large) frames dataset.
  Episode read_episode(int64_t i, bool with_frames = true) const;

 private:
  struct Impl;
  std::unique_ptr<Impl> impl_;
};

// Content hash of a dataset: hex SHA-256 over the schema (env, control_hz, n_episodes, dims, frame size),
// then the per-episode digests in order (each over length, frames, actions, proprio, state). Independent of
// HDF5 layout and provenance text, so a regenerated identical dataset hashes the same; the feature cache
// records it as source_hash. Digests can be computed anywhere (one rank per episode) and combined here.
std::array<uint8_t, 32> trajectory_episode_digest(const Episode& ep);
std::string trajectory_content_hash(const TrajectoryInfo& info, const std::vector<std::array<uint8_t, 32>>& episode_digests);
std::string trajectory_content_hash(const std::string& path);

}  // namespace jwm
