// trajectory.cpp — HDF5 trajectory datasets (schema in data/trajectory.h and docs/data-formats.md).
#include "data/trajectory.h"

#include <algorithm>
#include <cstdio>
#include <filesystem>
#include <set>

#include "base/check.h"
#include "base/file_atomic.h"
#include "base/sha256.h"
#include "data/hdf5_util.h"

namespace jwm {
namespace {

constexpr int64_t kFormatVersion = 1;
// Frames are chunked a few frames at a time (≤ ~1 MiB per chunk) so reading frame t of an episode
// never decodes the whole episode and every chunk fits HDF5's default 1 MiB chunk cache.
constexpr std::size_t kChunkBytes = 1 << 20;

std::string episode_name(int64_t i) { return fmt::format("{:06d}", i); }

hsize_t rows_per_chunk(int64_t T, std::size_t row_bytes) {
  std::size_t r = std::max<std::size_t>(1, kChunkBytes / std::max<std::size_t>(1, row_bytes));
  return static_cast<hsize_t>(std::min<int64_t>(std::max<int64_t>(T, 1), static_cast<int64_t>(r)));
}

void write_matrix(const h5::Loc& g, const std::string& name, const float* data, int64_t T, int cols) {
  h5::DsetSpec s;
  s.dtype = h5::Dtype::f32;
  s.dims = {static_cast<hsize_t>(T), static_cast<hsize_t>(cols)};
  // Whole episode in one chunk: a (T, A) matrix is small and always read whole.
  s.chunk = {static_cast<hsize_t>(std::max<int64_t>(T, 1)), static_cast<hsize_t>(std::max(cols, 1))};
  if (cols == 0) s.chunk.clear();
  h5::dset_write(g, name, s, data);
}

}  // namespace

// ---------------------------------------------------------------------------------------------------------
struct TrajectoryWriter::Impl {
  std::string path, partial;
  TrajectoryInfo info;
  h5::Loc file, episodes;
  std::set<int64_t> written;
  bool finalized = false;
};

TrajectoryWriter::TrajectoryWriter(const std::string& path, const TrajectoryInfo& info) : impl_(new Impl) {
  JWM_CHECK(info.height > 0 && info.width > 0, "{}: frame size must be positive, got {}x{}", path, info.height,
            info.width);
  JWM_CHECK(info.action_dim >= 0 && info.proprio_dim >= 0 && info.state_dim >= 0,
            "{}: negative action/proprio/state dim", path);
  JWM_CHECK(info.n_episodes >= 0, "{}: negative n_episodes {}", path, info.n_episodes);
  impl_->path = path;
  impl_->partial = file_partial_path(path);
  impl_->info = info;
  impl_->file = h5::file_create(impl_->partial);
  const h5::Loc& f = impl_->file;
  h5::attr_write_i64(f, "format_version", kFormatVersion);
  h5::attr_write_i64(f, "complete", 0);
  h5::attr_write_str(f, "env", info.env);
  h5::attr_write_f64(f, "control_hz", info.control_hz);
  h5::attr_write_str(f, "provenance", info.provenance);
  h5::attr_write_i64(f, "n_episodes", info.n_episodes);
  h5::attr_write_i64(f, "action_dim", info.action_dim);
  h5::attr_write_i64(f, "proprio_dim", info.proprio_dim);
  h5::attr_write_i64(f, "state_dim", info.state_dim);
  h5::attr_write_i64(f, "height", info.height);
  h5::attr_write_i64(f, "width", info.width);
  impl_->episodes = h5::group_create(f, "episodes");
}

TrajectoryWriter::~TrajectoryWriter() = default;  // unfinalized: the .partial file stays, complete=0

void TrajectoryWriter::write_episode(int64_t index, const Episode& ep) {
  Impl& m = *impl_;
  const TrajectoryInfo& in = m.info;
  JWM_CHECK(!m.finalized, "{}: write_episode after finalize", m.path);
  JWM_CHECK(index >= 0 && (in.n_episodes == 0 || index < in.n_episodes),
            "{}: episode index {} out of range [0, {})", m.path, index, in.n_episodes);
  JWM_CHECK(!m.written.count(index), "{}: episode {} written twice", m.path, index);
  const int64_t T = ep.T;
  JWM_CHECK(T > 0, "{}: episode {}: expected length T > 0, got {}", m.path, index, T);
  const std::size_t t = static_cast<std::size_t>(T);
  const std::size_t frame_elems = static_cast<std::size_t>(in.height) * in.width * 3;
  JWM_CHECK(ep.frames.size() == t * frame_elems, "{}: episode {}: frames: expected {} bytes (T={}, {}x{}x3), got {}",
            m.path, index, t * frame_elems, T, in.height, in.width, ep.frames.size());
  JWM_CHECK(ep.actions.size() == t * in.action_dim, "{}: episode {}: actions: expected {} values (T={}, A={}), got {}",
            m.path, index, t * in.action_dim, T, in.action_dim, ep.actions.size());
  JWM_CHECK(ep.proprio.size() == t * in.proprio_dim,
            "{}: episode {}: proprio: expected {} values (T={}, Q={}), got {}", m.path, index, t * in.proprio_dim, T,
            in.proprio_dim, ep.proprio.size());
  JWM_CHECK(ep.state.size() == t * in.state_dim, "{}: episode {}: state: expected {} values (T={}, S={}), got {}",
            m.path, index, t * in.state_dim, T, in.state_dim, ep.state.size());

  h5::Loc g = h5::group_create(m.episodes, episode_name(index));
  h5::DsetSpec fs;
  fs.dtype = h5::Dtype::u8;
  fs.dims = {t, static_cast<hsize_t>(in.height), static_cast<hsize_t>(in.width), 3};
  fs.chunk = fs.dims;
  fs.chunk[0] = rows_per_chunk(T, frame_elems);
  h5::dset_write(g, "frames", fs, ep.frames.data());  // (T, H, W, 3)
  write_matrix(g, "actions", ep.actions.data(), T, in.action_dim);  // (T, A)
  write_matrix(g, "proprio", ep.proprio.data(), T, in.proprio_dim);  // (T, Q)
  write_matrix(g, "state", ep.state.data(), T, in.state_dim);  // (T, S)
  h5::attr_write_i64(g, "length", T);
  m.written.insert(index);
}

void TrajectoryWriter::finalize() {
  Impl& m = *impl_;
  JWM_CHECK(!m.finalized, "{}: finalize called twice", m.path);
  const int64_t n = m.info.n_episodes > 0 ? m.info.n_episodes : static_cast<int64_t>(m.written.size());
  JWM_CHECK(n > 0, "{}: finalize with no episodes written", m.path);
  // Indices are checked dense so a reader can address episode i as /episodes/<i:06d> for i < n_episodes.
  for (int64_t i = 0; i < n; ++i)
    JWM_CHECK(m.written.count(i), "{}: finalize: episode {} of {} was never written", m.path, i, n);
  JWM_CHECK(static_cast<int64_t>(m.written.size()) == n, "{}: finalize: {} episodes written, expected {}", m.path,
            m.written.size(), n);
  h5::attr_write_i64(m.file, "n_episodes", n);
  std::error_code ec;
  try {
    // The complete mark goes last; if anything after it fails (a full disk at flush, a rename onto a
    // directory) the marked file is removed so nothing that looks complete is left behind.
    h5::attr_write_i64(m.file, "complete", 1);
    h5::file_flush(m.file);
    m.episodes = h5::Loc{};
    m.file = h5::Loc{};
    h5::file_seal(m.partial);
    file_publish(m.partial, m.path);
  } catch (...) {
    std::filesystem::remove(m.partial, ec);
    throw;
  }
  m.finalized = true;
}

// ---------------------------------------------------------------------------------------------------------
struct TrajectoryReader::Impl {
  std::string path;
  TrajectoryInfo info;
  h5::Loc file, episodes;
  std::vector<int64_t> lengths;
};

TrajectoryReader::TrajectoryReader(const std::string& path) : impl_(new Impl) {
  Impl& m = *impl_;
  m.path = path;
  m.file = h5::file_open(path, false);
  const h5::Loc& f = m.file;
  JWM_CHECK(h5::attr_exists(f, "complete"), "{}: key /: missing attribute 'complete' (not a jwm trajectory file)",
            path);
  JWM_CHECK(h5::attr_read_i64(f, "complete") == 1,
            "{}: key /: attribute 'complete' is not 1 (the writer was interrupted; regenerate the dataset)", path);
  int64_t ver = h5::attr_read_i64(f, "format_version");
  JWM_CHECK(ver == kFormatVersion, "{}: key /: format_version: expected {}, got {}", path, kFormatVersion, ver);
  TrajectoryInfo& in = m.info;
  in.env = h5::attr_read_str(f, "env");
  in.control_hz = h5::attr_read_f64(f, "control_hz");
  in.provenance = h5::attr_read_str(f, "provenance");
  in.n_episodes = h5::attr_read_i64(f, "n_episodes");
  auto read_dim = [&](const char* key) { return h5::attr_read_dim(f, key, path); };
  in.action_dim = read_dim("action_dim");
  in.proprio_dim = read_dim("proprio_dim");
  in.state_dim = read_dim("state_dim");
  in.height = read_dim("height");
  in.width = read_dim("width");
  JWM_CHECK(in.n_episodes > 0, "{}: key /: attribute 'n_episodes': expected > 0, got {}", path, in.n_episodes);
  JWM_CHECK(in.height > 0 && in.width > 0, "{}: key /: height/width: expected > 0, got {}x{}", path, in.height,
            in.width);
  m.episodes = h5::group_open(f, "episodes");
  // Validate every episode's layout up front: a malformed file fails at open, not mid-training.
  // Before allocating per-episode tables: a crafted count must not become a multi-GiB allocation.
  const int64_t stored = h5::group_count(m.episodes);
  JWM_CHECK(in.n_episodes <= stored, "{}: key /: attribute 'n_episodes' = {}, but /episodes holds {} groups", path,
            in.n_episodes, stored);
  m.lengths.resize(static_cast<std::size_t>(in.n_episodes));
  for (int64_t i = 0; i < in.n_episodes; ++i) {
    h5::Loc g = h5::group_open(m.episodes, episode_name(i));
    int64_t T = h5::attr_read_i64(g, "length");
    JWM_CHECK(T > 0, "{}: key {}: attribute 'length': expected > 0, got {}", path, g.key, T);
    h5::dset_expect(g, "frames", h5::Dtype::u8, {T, in.height, in.width, 3});
    if (i == 0 && !h5::dset_info(g, "frames").checksum)
      std::fprintf(stderr,
                   "jwm: warning: %s: its datasets carry no Fletcher-32 checksum (written before jwm added them, or "
                   "by another tool): corruption cannot be detected\n",
                   path.c_str());
    h5::dset_expect(g, "actions", h5::Dtype::f32, {T, in.action_dim});
    h5::dset_expect(g, "proprio", h5::Dtype::f32, {T, in.proprio_dim});
    h5::dset_expect(g, "state", h5::Dtype::f32, {T, in.state_dim});
    m.lengths[static_cast<std::size_t>(i)] = T;
  }
}

TrajectoryReader::~TrajectoryReader() = default;

const TrajectoryInfo& TrajectoryReader::info() const { return impl_->info; }
int64_t TrajectoryReader::n_episodes() const { return impl_->info.n_episodes; }

int64_t TrajectoryReader::episode_length(int64_t i) const {
  JWM_CHECK(i >= 0 && i < n_episodes(), "{}: episode {} out of range [0, {})", impl_->path, i, n_episodes());
  return impl_->lengths[static_cast<std::size_t>(i)];
}

Episode TrajectoryReader::read_episode(int64_t i, bool with_frames) const {
  const Impl& m = *impl_;
  const TrajectoryInfo& in = m.info;
  Episode ep;
  ep.T = episode_length(i);
  const std::size_t t = static_cast<std::size_t>(ep.T);
  h5::Loc g = h5::group_open(m.episodes, episode_name(i));
  if (with_frames) {
    ep.frames.resize(t * in.height * in.width * 3);  // (T, H, W, 3)
    h5::dset_read(g, "frames", h5::Dtype::u8, ep.frames.data());
  }
  ep.actions.resize(t * in.action_dim);  // (T, A)
  ep.proprio.resize(t * in.proprio_dim);  // (T, Q)
  ep.state.resize(t * in.state_dim);  // (T, S)
  h5::dset_read(g, "actions", h5::Dtype::f32, ep.actions.data());
  h5::dset_read(g, "proprio", h5::Dtype::f32, ep.proprio.data());
  h5::dset_read(g, "state", h5::Dtype::f32, ep.state.data());
  return ep;
}

// ---- content hash ---------------------------------------------------------------------------------------
namespace {

template <class T>
void hash_pod(Sha256& h, const T& v) {
  h.update(&v, sizeof v);
}

void hash_str(Sha256& h, const std::string& s) {
  hash_pod(h, static_cast<uint64_t>(s.size()));
  h.update(s.data(), s.size());
}

std::array<uint8_t, 32> trajectory_schema_digest(const TrajectoryInfo& in) {
  Sha256 h;
  hash_str(h, "jwm-trajectory-content-v1");
  hash_str(h, in.env);
  hash_pod(h, in.control_hz);
  for (int64_t v : {in.n_episodes, int64_t(in.action_dim), int64_t(in.proprio_dim), int64_t(in.state_dim),
                    int64_t(in.height), int64_t(in.width)})
    hash_pod(h, v);
  return h.digest();
}

}  // namespace

std::array<uint8_t, 32> trajectory_episode_digest(const Episode& ep) {
  Sha256 h;
  hash_pod(h, ep.T);
  h.update(ep.frames.data(), ep.frames.size());
  h.update(ep.actions.data(), ep.actions.size() * sizeof(float));
  h.update(ep.proprio.data(), ep.proprio.size() * sizeof(float));
  h.update(ep.state.data(), ep.state.size() * sizeof(float));
  return h.digest();
}

std::string trajectory_content_hash(const TrajectoryInfo& info, const std::vector<std::array<uint8_t, 32>>& episode_digests) {
  Sha256 h;
  h.update(trajectory_schema_digest(info).data(), 32);
  for (const auto& d : episode_digests) h.update(d.data(), 32);
  return sha256_hex(h.digest());
}

std::string trajectory_content_hash(const std::string& path) {
  TrajectoryReader r(path);
  std::vector<std::array<uint8_t, 32>> eps;
  for (int64_t i = 0; i < r.n_episodes(); ++i) eps.push_back(trajectory_episode_digest(r.read_episode(i)));
  return trajectory_content_hash(r.info(), eps);
}

}  // namespace jwm
