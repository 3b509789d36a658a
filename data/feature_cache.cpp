// feature_cache.cpp — building (`jwm cache`) and reading the HDF5 feature cache (see feature_cache.h).
#include "data/feature_cache.h"

#include <unistd.h>

#include <algorithm>
#include <array>
#include <bit>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <cstring>
#include <filesystem>
#include <fstream>
#include <nlohmann/json.hpp>

#include "base/check.h"
#include "base/file_identity.h"
#include "base/half.h"
#include "base/progress.h"
#include "base/sha256.h"
#include "data/hdf5_util.h"
#include "data/trajectory.h"

namespace fs = std::filesystem;

namespace jwm {
namespace {

constexpr int64_t kCacheVersion = 1;
constexpr const char* kCacheFormat = "jwm-feature-cache";

std::string hex(const std::array<uint8_t, 32>& d) { return sha256_hex(d); }

template <class T>
void hash_pod(Sha256& h, const T& v) {
  h.update(&v, sizeof v);
}

void hash_str(Sha256& h, const std::string& s) {
  hash_pod(h, static_cast<uint64_t>(s.size()));
  h.update(s.data(), s.size());
}

std::array<uint8_t, 32> hash_schema(const TrajectoryInfo& in) {
  Sha256 h;
  hash_str(h, "jwm-trajectory-content-v1");
  hash_str(h, in.env);
  hash_pod(h, in.control_hz);
  for (int64_t v : {in.n_episodes, int64_t(in.action_dim), int64_t(in.proprio_dim), int64_t(in.state_dim),
                    int64_t(in.height), int64_t(in.width)})
    hash_pod(h, v);
  return h.digest();
}

std::array<uint8_t, 32> hash_episode(const Episode& ep) {
  Sha256 h;
  hash_pod(h, ep.T);
  h.update(ep.frames.data(), ep.frames.size());
  h.update(ep.actions.data(), ep.actions.size() * sizeof(float));
  h.update(ep.proprio.data(), ep.proprio.size() * sizeof(float));
  h.update(ep.state.data(), ep.state.size() * sizeof(float));
  return h.digest();
}

std::string combine_hashes(const std::array<uint8_t, 32>& schema, const std::vector<std::array<uint8_t, 32>>& eps) {
  Sha256 h;
  h.update(schema.data(), 32);
  for (const auto& d : eps) h.update(d.data(), 32);
  return hex(h.digest());
}

// What every rank compares before working on one dataset: cheap (two episodes and 128 KiB read) yet it
// differs for any two files that are not copies: size, schema, lengths, head/tail bytes, first/last episode.
std::string source_identity(const std::string& path, const TrajectoryReader& src) {
  Sha256 h;
  std::error_code ec;
  hash_pod(h, static_cast<uint64_t>(fs::file_size(path, ec)));
  const auto schema = hash_schema(src.info());
  h.update(schema.data(), 32);
  for (int64_t i = 0; i < src.n_episodes(); ++i) hash_pod(h, src.episode_length(i));
  if (std::FILE* f = std::fopen(path.c_str(), "rb")) {
    std::vector<uint8_t> buf(64 << 10);
    h.update(buf.data(), std::fread(buf.data(), 1, buf.size(), f));
    if (std::fseek(f, -static_cast<long>(buf.size()), SEEK_END) == 0)
      h.update(buf.data(), std::fread(buf.data(), 1, buf.size(), f));
    std::fclose(f);
  }
  for (int64_t i : {int64_t{0}, src.n_episodes() - 1}) {
    const auto d = hash_episode(src.read_episode(i));
    h.update(d.data(), 32);
  }
  return hex(h.digest());
}

// out (n) float32 from stored elements of type d.
void to_f32(float* out, const void* src, int64_t n, FeatureDtype d) {
  if (d == FeatureDtype::f32) {
    std::memcpy(out, src, static_cast<std::size_t>(n) * 4);
    return;
  }
  const auto* s = static_cast<const uint16_t*>(src);
  if (d == FeatureDtype::f16)
    f16_to_f32_n(out, s, n);
  else
    bf16_to_f32_n(out, s, n);
}

h5::Dtype storage_dtype(FeatureDtype d) {
  return d == FeatureDtype::f32 ? h5::Dtype::f32 : d == FeatureDtype::f16 ? h5::Dtype::f16 : h5::Dtype::u16;
}

std::string episode_name(int64_t i) { return fmt::format("{:06d}", i); }

// ---- identity attributes -------------------------------------------------------------------------------
void write_identity(const h5::Loc& f, const EncoderIdentity& id) {
  h5::attr_write_str(f, "encoder_name", id.name);
  h5::attr_write_str(f, "encoder_weights_hash", id.weights_hash);
  h5::attr_write_i64(f, "encoder_resolution", id.resolution);
  h5::attr_write_f32_vec(f, "encoder_mean", {id.mean[0], id.mean[1], id.mean[2]});
  h5::attr_write_f32_vec(f, "encoder_std", {id.std[0], id.std[1], id.std[2]});
  h5::attr_write_i64(f, "grid_h", id.grid_h);
  h5::attr_write_i64(f, "grid_w", id.grid_w);
  h5::attr_write_i64(f, "n_tokens", int64_t(id.grid_h) * id.grid_w);
  h5::attr_write_i64(f, "width", id.width);
}

EncoderIdentity read_identity(const h5::Loc& f) {
  EncoderIdentity id;
  id.name = h5::attr_read_str(f, "encoder_name");
  id.weights_hash = h5::attr_read_str(f, "encoder_weights_hash");
  id.resolution = static_cast<int>(h5::attr_read_i64(f, "encoder_resolution"));
  auto m = h5::attr_read_f32_vec(f, "encoder_mean", 3), s = h5::attr_read_f32_vec(f, "encoder_std", 3);
  for (int c = 0; c < 3; ++c) id.mean[c] = m[c], id.std[c] = s[c];
  id.grid_h = static_cast<int>(h5::attr_read_i64(f, "grid_h"));
  id.grid_w = static_cast<int>(h5::attr_read_i64(f, "grid_w"));
  id.width = static_cast<int>(h5::attr_read_i64(f, "width"));
  return id;
}

// Every differing identity field as "field X (expected Y)"; empty when identical.
std::vector<std::string> identity_diff(const EncoderIdentity& got, const EncoderIdentity& want) {
  std::vector<std::string> d;
  if (got.name != want.name) d.push_back(fmt::format("name '{}' (expected '{}')", got.name, want.name));
  if (got.weights_hash != want.weights_hash)
    d.push_back(fmt::format("weights_hash '{}' (expected '{}')", got.weights_hash, want.weights_hash));
  if (got.resolution != want.resolution)
    d.push_back(fmt::format("resolution {} (expected {})", got.resolution, want.resolution));
  auto v3 = [](const float* v) { return fmt::format("({}, {}, {})", v[0], v[1], v[2]); };
  if (!std::equal(got.mean, got.mean + 3, want.mean))
    d.push_back(fmt::format("mean {} (expected {})", v3(got.mean), v3(want.mean)));
  if (!std::equal(got.std, got.std + 3, want.std))
    d.push_back(fmt::format("std {} (expected {})", v3(got.std), v3(want.std)));
  if (got.grid_h != want.grid_h || got.grid_w != want.grid_w)
    d.push_back(fmt::format("token grid {}x{} (expected {}x{})", got.grid_h, got.grid_w, want.grid_h, want.grid_w));
  if (got.width != want.width) d.push_back(fmt::format("width {} (expected {})", got.width, want.width));
  return d;
}

// Runs f; returns "" or the error's message (so every rank reaches the next collective).
template <class F>
std::string capture(F&& f) {
  try {
    f();
  } catch (const std::exception& e) {
    return e.what();
  }
  return "";
}

// After a phase in which any rank may have failed: every rank throws the first failure.
void rethrow_any(const Comm& comm, const std::string& mine) {
  std::vector<std::string> all = comm.allgather(mine);
  for (std::size_t r = 0; r < all.size(); ++r) {
    if (all[r].empty()) continue;
    if (static_cast<int>(r) == comm.rank()) throw Error(all[r]);
    throw Error(comm.size() > 1 ? fmt::format("rank {}: {}", r, all[r]) : all[r]);
  }
}

}  // namespace

// ---------------------------------------------------------------------------------------------------------
FeatureDtype feature_dtype_parse(const std::string& s) {
  if (s == "fp32" || s == "float32" || s == "f32") return FeatureDtype::f32;
  if (s == "fp16" || s == "float16" || s == "f16") return FeatureDtype::f16;
  if (s == "bf16" || s == "bfloat16") return FeatureDtype::bf16;
  JWM_FAIL("feature dtype '{}': expected fp32, fp16 or bf16", s);
}

const char* feature_dtype_name(FeatureDtype d) {
  return d == FeatureDtype::f32 ? "float32" : d == FeatureDtype::f16 ? "float16" : "bfloat16";
}

std::string trajectory_content_hash(const std::string& path) {
  TrajectoryReader r(path);
  std::vector<std::array<uint8_t, 32>> eps;
  for (int64_t i = 0; i < r.n_episodes(); ++i) eps.push_back(hash_episode(r.read_episode(i)));
  return combine_hashes(hash_schema(r.info()), eps);
}

// ---- reader --------------------------------------------------------------------------------------------
struct FeatureCacheReader::Impl {
  FeatureCacheInfo info;
  h5::Loc file, episodes;
  std::vector<int64_t> lengths;
};

FeatureCacheReader::FeatureCacheReader(const std::string& path) : impl_(new Impl) {
  Impl& m = *impl_;
  FeatureCacheInfo& in = m.info;
  in.path = path;
  m.file = h5::file_open(path, false);
  const h5::Loc& f = m.file;
  JWM_CHECK(h5::attr_exists(f, "format") && h5::attr_read_str(f, "format") == kCacheFormat,
            "{}: key /: attribute 'format': expected '{}' (not a jwm feature cache)", path, kCacheFormat);
  JWM_CHECK(h5::attr_read_i64(f, "complete") == 1,
            "{}: key /: attribute 'complete' is not 1 (an interrupted `jwm cache`; rerun the same command to resume)",
            path);
  int64_t ver = h5::attr_read_i64(f, "format_version");
  JWM_CHECK(ver == kCacheVersion, "{}: key /: format_version: expected {}, got {}", path, kCacheVersion, ver);
  in.n_episodes = h5::attr_read_i64(f, "n_episodes");
  in.n_frames = h5::attr_read_i64(f, "n_frames");
  in.encoder = read_identity(f);
  in.grid_h = in.encoder.grid_h, in.grid_w = in.encoder.grid_w, in.width = in.encoder.width;
  in.n_tokens = static_cast<int>(h5::attr_read_i64(f, "n_tokens"));
  JWM_CHECK(in.n_tokens == in.grid_h * in.grid_w && in.n_tokens > 0 && in.width > 0,
            "{}: key /: n_tokens {} / grid {}x{} / width {}: expected n_tokens = grid_h·grid_w > 0 and width > 0", path,
            in.n_tokens, in.grid_h, in.grid_w, in.width);
  std::string dt = h5::attr_read_str(f, "dtype");
  JWM_CHECK(dt == "float32" || dt == "float16" || dt == "bfloat16",
            "{}: key /: attribute 'dtype': expected float32, float16 or bfloat16, got '{}'", path, dt);
  in.dtype = feature_dtype_parse(dt);
  in.compress = static_cast<int>(h5::attr_read_i64(f, "compress"));
  in.action_dim = static_cast<int>(h5::attr_read_i64(f, "action_dim"));
  in.proprio_dim = static_cast<int>(h5::attr_read_i64(f, "proprio_dim"));
  in.state_dim = static_cast<int>(h5::attr_read_i64(f, "state_dim"));
  in.source_path = h5::attr_read_str(f, "source_path");
  in.source_hash = h5::attr_read_str(f, "source_hash");
  in.env = h5::attr_read_str(f, "env");
  in.control_hz = h5::attr_read_f64(f, "control_hz");
  in.provenance = h5::attr_read_str(f, "provenance");
  JWM_CHECK(in.n_episodes > 0, "{}: key /: attribute 'n_episodes': expected > 0, got {}", path, in.n_episodes);
  m.episodes = h5::group_open(f, "episodes");
  const int64_t stored = h5::group_count(m.episodes);
  JWM_CHECK(in.n_episodes <= stored, "{}: key /: attribute 'n_episodes' = {}, but /episodes holds {} groups", path,
            in.n_episodes, stored);
  m.lengths.resize(static_cast<std::size_t>(in.n_episodes));
  int64_t frames = 0;
  bool unchecked = false;
  for (int64_t i = 0; i < in.n_episodes; ++i) {
    h5::Loc g = h5::group_open(m.episodes, episode_name(i));
    int64_t T = h5::attr_read_i64(g, "length");
    JWM_CHECK(T > 0, "{}: key {}: attribute 'length': expected > 0, got {}", path, g.key, T);
    h5::dset_expect(g, "features", storage_dtype(in.dtype), {T, in.n_tokens, in.width});
    if (i == 0) unchecked = !h5::dset_info(g, "features").checksum;
    h5::dset_expect(g, "actions", h5::Dtype::f32, {T, in.action_dim});
    h5::dset_expect(g, "proprio", h5::Dtype::f32, {T, in.proprio_dim});
    h5::dset_expect(g, "state", h5::Dtype::f32, {T, in.state_dim});
    m.lengths[static_cast<std::size_t>(i)] = T;
    frames += T;
  }
  JWM_CHECK(frames == in.n_frames, "{}: key /: attribute 'n_frames' = {}, but the episodes hold {} frames", path,
            in.n_frames, frames);
  if (unchecked)
    std::fprintf(stderr,
                 "jwm: warning: %s: its feature datasets carry no Fletcher-32 checksum (written before jwm added "
                 "them): corruption cannot be detected; re-run jwm cache to get checked reads\n",
                 path.c_str());
}

FeatureCacheReader::~FeatureCacheReader() = default;
const FeatureCacheInfo& FeatureCacheReader::info() const { return impl_->info; }
int64_t FeatureCacheReader::n_episodes() const { return impl_->info.n_episodes; }

int64_t FeatureCacheReader::episode_length(int64_t ep) const {
  JWM_CHECK(ep >= 0 && ep < n_episodes(), "{}: episode {} out of range [0, {})", impl_->info.path, ep, n_episodes());
  return impl_->lengths[static_cast<std::size_t>(ep)];
}

// Index of the first NaN/Inf in x[0, n), or -1. The all-finite pass is a branch-free OR over exponent
// bits, which the compiler vectorizes; only a failing block is scanned again.
static int64_t first_non_finite(const float* x, int64_t n) {
  uint32_t any = 0;
  for (int64_t i = 0; i < n; ++i) {
    uint32_t b;
    std::memcpy(&b, x + i, 4);
    any |= static_cast<uint32_t>((b & 0x7f800000u) == 0x7f800000u);
  }
  if (!any) return -1;
  for (int64_t i = 0; i < n; ++i)
    if (!std::isfinite(x[i])) return i;
  return -1;
}

void FeatureCacheReader::read_features(float* out, int64_t ep, const std::vector<int64_t>& frames) const {
  const FeatureCacheInfo& in = impl_->info;
  const int64_t T = episode_length(ep);
  for (int64_t t : frames)
    JWM_CHECK(t >= 0 && t < T, "{}: episode {}: frame {} out of range [0, {})", in.path, ep, t, T);
  h5::Loc g = h5::group_open(impl_->episodes, episode_name(ep));
  const int64_t n = static_cast<int64_t>(frames.size()) * in.n_tokens * in.width;
  if (in.dtype == FeatureDtype::f32) {
    h5::dset_read_rows(g, "features", h5::Dtype::f32, frames, out);
  } else {
    std::vector<uint16_t> raw(static_cast<std::size_t>(n));  // (B, N, E) stored bits
    h5::dset_read_rows(g, "features", storage_dtype(in.dtype), frames, raw.data());
    to_f32(out, raw.data(), n, in.dtype);
  }
  // Once per block read: a NaN/Inf feature would silently poison training.
  if (const int64_t bad = first_non_finite(out, n); bad >= 0) {
    const int64_t per_frame = static_cast<int64_t>(in.n_tokens) * in.width;
    JWM_FAIL("{}: key {}/features: episode {} frame {} holds a non-finite feature ({}): expected finite values; "
             "the cache is damaged, rebuild it",
             in.path, g.key, ep, frames[static_cast<std::size_t>(bad / per_frame)], out[bad]);
  }
}

void FeatureCacheReader::read_episode_features(float* out, int64_t ep) const {
  std::vector<int64_t> all(static_cast<std::size_t>(episode_length(ep)));
  for (std::size_t t = 0; t < all.size(); ++t) all[t] = static_cast<int64_t>(t);
  read_features(out, ep, all);
}

namespace {
std::vector<float> read_matrix(const h5::Loc& episodes, int64_t ep, int64_t T, int cols, const char* key) {
  std::vector<float> v(static_cast<std::size_t>(T * cols));
  h5::Loc g = h5::group_open(episodes, episode_name(ep));
  h5::dset_read(g, key, h5::Dtype::f32, v.data());
  return v;
}
}  // namespace

std::vector<float> FeatureCacheReader::read_actions(int64_t ep) const {
  return read_matrix(impl_->episodes, ep, episode_length(ep), impl_->info.action_dim, "actions");
}
std::vector<float> FeatureCacheReader::read_proprio(int64_t ep) const {
  return read_matrix(impl_->episodes, ep, episode_length(ep), impl_->info.proprio_dim, "proprio");
}
std::vector<float> FeatureCacheReader::read_state(int64_t ep) const {
  return read_matrix(impl_->episodes, ep, episode_length(ep), impl_->info.state_dim, "state");
}

void feature_cache_check_matches(const FeatureCacheReader& cache, const EncoderIdentity& expected) {
  std::vector<std::string> d = identity_diff(cache.info().encoder, expected);
  JWM_CHECK(d.empty(), "{}: built with a different encoder: {}", cache.info().path, fmt::join(d, ", "));
}

// ---- building ------------------------------------------------------------------------------------------
namespace {

// What makes two cache runs "the same command": a resumed run must agree on all of it.
nlohmann::json build_manifest(const EncoderIdentity& id, const FeatureCacheOptions& o, const std::string& source_hash,
                              int64_t n_episodes) {
  nlohmann::json j;
  j["format_version"] = kCacheVersion;
  j["source_hash"] = source_hash;
  j["n_episodes"] = n_episodes;
  j["dtype"] = feature_dtype_name(o.dtype);
  j["compress"] = o.compress;
  j["encoder"] = id.describe();
  j["encoder_name"] = id.name;
  j["encoder_weights_hash"] = id.weights_hash;
  j["encoder_resolution"] = id.resolution;
  j["encoder_grid"] = {id.grid_h, id.grid_w};
  j["encoder_width"] = id.width;
  j["encoder_mean"] = {id.mean[0], id.mean[1], id.mean[2]};
  j["encoder_std"] = {id.std[0], id.std[1], id.std[2]};
  return j;
}

void write_text_atomic(const std::string& path, const std::string& text) {
  std::string tmp = path + ".partial";
  {
    std::ofstream f(tmp, std::ios::binary | std::ios::trunc);
    JWM_CHECK(f.good(), "{}: cannot write", tmp);
    f << text;
    f.flush();
    JWM_CHECK(f.good(), "{}: write failed (disk full?)", tmp);
  }
  std::error_code ec;
  fs::rename(tmp, path, ec);
  JWM_CHECK(!ec, "{}: cannot rename from {}: {}", path, tmp, ec.message());
}

// Creates <out>.parts/ with a manifest, or checks that an existing one is from the same command.
void parts_prepare(const std::string& dir, const nlohmann::json& manifest) {
  const std::string mpath = dir + "/manifest.json";
  if (fs::exists(mpath)) {
    nlohmann::json old;
    try {
      std::ifstream f(mpath);
      old = nlohmann::json::parse(f);
    } catch (const std::exception& e) {
      JWM_FAIL("{}: unreadable resume manifest ({}); remove {} to start over", mpath, e.what(), dir);
    }
    std::vector<std::string> diff;
    for (auto it = manifest.begin(); it != manifest.end(); ++it)
      if (!old.contains(it.key()) || old[it.key()] != it.value())
        diff.push_back(fmt::format("{} {} (this run: {})", it.key(), old.contains(it.key()) ? old[it.key()].dump() : "missing",
                                   it.value().dump()));
    JWM_CHECK(diff.empty(), "{}: parts of an interrupted run with different settings: {}; remove {} to start over",
              mpath, fmt::join(diff, ", "), dir);
    return;
  }
  std::error_code ec;
  fs::create_directories(dir, ec);
  JWM_CHECK(!ec, "{}: cannot create directory: {}", dir, ec.message());
  write_text_atomic(mpath, manifest.dump(2) + "\n");
}

std::string part_path(const std::string& dir, int64_t ep) { return fmt::format("{}/ep_{:06d}.h5", dir, ep); }

// A part counts as finished only if it opens and carries complete=1 and this run's source hash.
bool part_done(const std::string& p, const std::string& source_hash) {
  if (!fs::exists(p)) return false;
  try {
    h5::Loc f = h5::file_open(p, false);
    return h5::attr_read_i64(f, "complete") == 1 && h5::attr_read_str(f, "source_hash") == source_hash &&
           h5::exists(f, "episode");
  } catch (const Error&) {
    return false;
  }
}

// Encodes one episode into a part file (written as .partial, renamed when whole).
void part_write(const std::string& p, FrameEncoder& enc, const FeatureCacheOptions& o, const TrajectoryInfo& src,
                const Episode& ep, const std::string& source_hash, ProgressBar& prog) {
  const EncoderIdentity& id = enc.identity();
  const int64_t N = int64_t(id.grid_h) * id.grid_w, E = id.width, T = ep.T;
  const std::string tmp = p + ".partial";
  {
    h5::Loc f = h5::file_create(tmp);
    h5::attr_write_i64(f, "complete", 0);
    h5::attr_write_str(f, "source_hash", source_hash);
    h5::Loc g = h5::group_create(f, "episode");
    h5::DsetSpec fs;
    fs.dtype = storage_dtype(o.dtype);
    fs.dims = {hsize_t(T), hsize_t(N), hsize_t(E)};
    fs.chunk = {1, hsize_t(N), hsize_t(E)};  // one frame per chunk: the loader reads scattered frames
    fs.deflate = o.compress;
    h5::DsetWriter w(g, "features", fs);
    const int64_t B = std::max(1, o.batch);
    const std::size_t frame_bytes = std::size_t(src.height) * src.width * 3;
    std::vector<float> feat(static_cast<std::size_t>(B * N * E));      // (B, N, E)
    std::vector<uint16_t> half(o.dtype == FeatureDtype::f32 ? 0 : feat.size());  // (B, N, E) stored bits
    for (int64_t t0 = 0; t0 < T; t0 += B) {
      const int64_t b = std::min(B, T - t0);
      enc.encode(feat.data(), ep.frames.data() + t0 * frame_bytes, b, src.height, src.width);
      const int64_t n = b * N * E;
      for (int64_t k = 0; k < n; ++k)
        JWM_CHECK(std::isfinite(feat[k]), "{}: encoder {} produced a non-finite feature at frame {}", o.data, id.name,
                  t0 + k / (N * E));
      if (o.dtype == FeatureDtype::f32) {
        w.write_rows(t0, b, feat.data());
      } else {
        if (o.dtype == FeatureDtype::f16)
          for (int64_t k = 0; k < n; ++k) half[k] = f32_to_f16(feat[k]);
        else
          for (int64_t k = 0; k < n; ++k) half[k] = f32_to_bf16(feat[k]);
        w.write_rows(t0, b, half.data());
      }
      prog.add(b);
    }
    auto mat = [&](const char* key, const std::vector<float>& v, int cols) {
      h5::DsetSpec s{h5::Dtype::f32, {hsize_t(T), hsize_t(cols)}, {}, 0};
      if (cols > 0) s.chunk = s.dims;
      h5::dset_write(g, key, s, v.data());
    };
    mat("actions", ep.actions, src.action_dim);  // (T, A)
    mat("proprio", ep.proprio, src.proprio_dim);  // (T, Q)
    mat("state", ep.state, src.state_dim);  // (T, S)
    h5::attr_write_i64(g, "length", T);
    h5::attr_write_i64(f, "complete", 1);
    h5::file_flush(f);
  }
  std::error_code ec;
  fs::rename(tmp, p, ec);
  JWM_CHECK(!ec, "{}: cannot rename from {}: {}", p, tmp, ec.message());
}

// Rank 0: parts in episode order → <out>.partial → <out>. Raw chunks are copied (no re-encoding).
void parts_merge(const std::string& dir, const FeatureCacheOptions& o, const TrajectoryReader& src,
                 const EncoderIdentity& id, const std::string& source_hash) {
  const TrajectoryInfo& in = src.info();
  const std::string tmp = o.out + ".partial";
  int64_t n_frames = 0;
  {
    // HDF5 1.10 crashes inside H5Ocopy when the disk fills mid-copy, so the space is checked first.
  {
    uintmax_t need = 0;
    std::error_code ec;
    for (int64_t i = 0; i < in.n_episodes; ++i) {
      const uintmax_t sz = fs::file_size(part_path(dir, i), ec);
      if (!ec) need += sz;  // a missing part is reported below
    }
    const fs::path parent = fs::absolute(o.out).parent_path();
    const fs::space_info sp = fs::space(parent, ec);
    JWM_CHECK(ec || sp.available >= need + need / 16 + (1u << 20),
              "{}: not enough free space to merge the cache: need about {} MiB, {} MiB available in {}", o.out,
              (need + need / 16) >> 20, sp.available >> 20, parent.string());
  }
  h5::Loc f = h5::file_create(tmp);
    h5::attr_write_str(f, "format", kCacheFormat);
    h5::attr_write_i64(f, "format_version", kCacheVersion);
    h5::attr_write_i64(f, "complete", 0);
    h5::attr_write_i64(f, "n_episodes", in.n_episodes);
    write_identity(f, id);
    h5::attr_write_str(f, "dtype", feature_dtype_name(o.dtype));
    h5::attr_write_i64(f, "compress", o.compress);
    h5::attr_write_i64(f, "action_dim", in.action_dim);
    h5::attr_write_i64(f, "proprio_dim", in.proprio_dim);
    h5::attr_write_i64(f, "state_dim", in.state_dim);
    h5::attr_write_str(f, "source_path", o.data);
    h5::attr_write_str(f, "source_hash", source_hash);
    h5::attr_write_str(f, "env", in.env);
    h5::attr_write_f64(f, "control_hz", in.control_hz);
    h5::attr_write_str(f, "provenance", fmt::format("{} | cache: {}", in.provenance, o.command));
    h5::Loc eps = h5::group_create(f, "episodes");
    for (int64_t i = 0; i < in.n_episodes; ++i) {
      const std::string p = part_path(dir, i);
      JWM_CHECK(part_done(p, source_hash), "{}: part of episode {} missing or incomplete after encoding", p, i);
      h5::Loc pf = h5::file_open(p, false);
      h5::object_copy(pf, "episode", eps, episode_name(i));
      n_frames += src.episode_length(i);
    }
    h5::attr_write_i64(f, "n_frames", n_frames);
    try {
      h5::attr_write_i64(f, "complete", 1);  // last, and removed again below if anything after it fails
      h5::file_flush(f);
    } catch (...) {
      std::error_code ec;
      fs::remove(tmp, ec);
      throw;
    }
  }
  std::error_code ec;
  fs::rename(tmp, o.out, ec);
  if (ec) {
    std::error_code ec2;
    fs::remove(tmp, ec2);
    JWM_FAIL("{}: cannot rename from {}: {}", o.out, tmp, ec.message());
  }
}

}  // namespace

void feature_cache_build(Comm& comm, FrameEncoder& enc, const FeatureCacheOptions& o) {
  JWM_CHECK(o.compress >= 0 && o.compress <= 9, "--compress {}: expected 0..9", o.compress);
  JWM_CHECK(o.batch >= 1, "--batch {}: expected >= 1", o.batch);
  JWM_CHECK(!o.out.empty(), "--out: expected an output path");
  JWM_CHECK(!fs::is_directory(o.out), "--out {}: is a directory: expected a file path for the cache", o.out);
  // By identity, not path string: "./v.h5", "../d/v.h5" or a symlink all name the dataset itself.
  file_check_not_input("--out", o.out, {{"--data", o.data}});
  const EncoderIdentity id = enc.identity();
  JWM_CHECK(id.grid_h > 0 && id.grid_w > 0 && id.width > 0, "encoder {}: token grid {}x{} and width {} must be > 0",
            id.name, id.grid_h, id.grid_w, id.width);
  const bool show = o.progress && comm.is_root();
  // Opened under capture: a file visible on some ranks only must fail everywhere, not hang the others.
  std::unique_ptr<TrajectoryReader> src_ptr;
  rethrow_any(comm, capture([&] { src_ptr = std::make_unique<TrajectoryReader>(o.data); }));
  const TrajectoryReader& src = *src_ptr;
  const TrajectoryInfo& in = src.info();
  const int64_t n_ep = in.n_episodes;
  auto mine = [&](int64_t i) { return i % comm.size() == comm.rank(); };
  std::string err;

  // 0. Every rank must read the same dataset: with node-local disks one path can name different files,
  // and each rank hashes only its own episodes below, so a mix would go unnoticed. Ranks compare an
  // identity (file size, schema, episode lengths, head and tail bytes, first and last episode content).
  err = capture([&] {
    const std::string ident = source_identity(o.data, src);
    const std::vector<std::string> all = comm.allgather(ident);
    for (int r = 1; r < comm.size(); ++r)
      JWM_CHECK(all[static_cast<std::size_t>(r)] == all[0],
                "--data {}: rank {} reads a different file than rank 0 at this path (size or content differs; "
                "node-local copies?): expected every rank to see the same dataset",
                o.data, r);
  });
  rethrow_any(comm, err);

  // 1. Source content hash: each rank hashes its episodes, then all digests are shared.
  std::vector<std::array<uint8_t, 32>> digests(static_cast<std::size_t>(n_ep));
  int64_t my_frames = 0;
  for (int64_t i = 0; i < n_ep; ++i)
    if (mine(i)) my_frames += src.episode_length(i);
  err = capture([&] {
    ProgressBar hp(show, "cache: hashing ", my_frames, "frames");
    for (int64_t i = 0; i < n_ep; ++i)
      if (mine(i)) {
        Episode ep = src.read_episode(i);
        digests[static_cast<std::size_t>(i)] = hash_episode(ep);
        hp.add(ep.T);
      }
  });
  rethrow_any(comm, err);
  std::string blob(reinterpret_cast<const char*>(digests.data()), digests.size() * 32);
  std::vector<std::string> blobs = comm.allgather(blob);
  for (int64_t i = 0; i < n_ep; ++i) {
    const std::string& b = blobs[static_cast<std::size_t>(i % comm.size())];
    std::memcpy(digests[static_cast<std::size_t>(i)].data(), b.data() + i * 32, 32);
  }
  const std::string source_hash = combine_hashes(hash_schema(in), digests);

  // 2. Up to date already? Else prepare (or validate, when resuming) the parts directory.
  const std::string dir = o.out + ".parts";
  const nlohmann::json manifest = build_manifest(id, o, source_hash, n_ep);
  int64_t up_to_date = 0;
  err = "";
  if (comm.is_root()) {
    err = capture([&] {
      if (fs::exists(o.out) && !fs::exists(dir)) {
        try {
          FeatureCacheReader old(o.out);
          up_to_date = old.info().source_hash == source_hash && identity_diff(old.info().encoder, id).empty() &&
                       old.info().dtype == o.dtype && old.info().compress == o.compress;
        } catch (const Error&) {
          up_to_date = 0;  // unreadable or different: rebuilt below
        }
      }
      if (!up_to_date) parts_prepare(dir, manifest);
    });
  }
  rethrow_any(comm, err);
  comm.bcast(&up_to_date, sizeof up_to_date);
  if (up_to_date) {
    if (show) std::fprintf(stderr, "cache: %s is up to date (same source and encoder); nothing to do\n", o.out.c_str());
    return;
  }

  // 3. Encode this rank's unfinished episodes.
  std::vector<int64_t> todo;
  int64_t todo_frames = 0, skipped = 0;
  for (int64_t i = 0; i < n_ep; ++i)
    if (mine(i)) {
      if (part_done(part_path(dir, i), source_hash)) {
        ++skipped;
      } else {
        todo.push_back(i);
        todo_frames += src.episode_length(i);
      }
    }
  const int64_t skipped_all = static_cast<int64_t>(comm.allreduce_sum(double(skipped)));
  if (show && skipped_all > 0)
    std::fprintf(stderr, "cache: resuming: %lld of %lld episodes already encoded\n", (long long)skipped_all,
                 (long long)n_ep);
  ProgressBar prog(show, comm.size() > 1 ? fmt::format("cache: rank 0 of {}", comm.size()) : "cache:", todo_frames, "frames");
  err = capture([&] {
    int64_t encoded = 0;
    for (int64_t i : todo) {
      JWM_CHECK(o.stop_after < 0 || encoded < o.stop_after,
                "cache: stopped after {} episodes as requested (--stop-after); rerun without it to resume", encoded);
      part_write(part_path(dir, i), enc, o, in, src.read_episode(i), source_hash, prog);
      ++encoded;
    }
  });
  rethrow_any(comm, err);
  const double enc_seconds = prog.seconds();
  const double all_frames = comm.allreduce_sum(double(todo_frames));

  // 4. Rank 0 merges; everyone learns whether it worked.
  err = "";
  if (comm.is_root()) err = capture([&] { parts_merge(dir, o, src, id, source_hash); });
  rethrow_any(comm, err);
  if (comm.is_root()) {
    std::error_code ec;
    fs::remove_all(dir, ec);  // best effort: the cache is complete either way
    if (o.progress) {
      auto bytes = fs::file_size(o.out);
      std::fprintf(stderr,
                   "cache: wrote %s: %lld episodes, %lld frames encoded this run (%.1f frames/s over %d rank%s), "
                   "%s %dx%dx%d, %.1f MiB (%lld bytes)\n",
                   o.out.c_str(), (long long)n_ep, (long long)all_frames, enc_seconds > 0 ? all_frames / enc_seconds : 0.0,
                   comm.size(), comm.size() > 1 ? "s" : "", feature_dtype_name(o.dtype), id.grid_h, id.grid_w, id.width,
                   bytes / 1048576.0, (long long)bytes);
    }
  }
  comm.barrier();
}

}  // namespace jwm
