// feature_cache.cpp — reading the HDF5 feature cache (see feature_cache.h). No MPI, no encoder.
#include "data/feature_cache.h"

#include <fmt/ranges.h>

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <cstring>

#include "base/check.h"
#include "base/half.h"
#include "data/feature_cache_format.h"
#include "data/hdf5_util.h"

namespace jwm {
namespace {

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

}  // namespace

FeatureDtype feature_dtype_parse(const std::string& s) {
  if (s == "fp32" || s == "float32" || s == "f32") return FeatureDtype::f32;
  if (s == "fp16" || s == "float16" || s == "f16") return FeatureDtype::f16;
  if (s == "bf16" || s == "bfloat16") return FeatureDtype::bf16;
  JWM_FAIL("feature dtype '{}': expected fp32, fp16 or bf16", s);
}

const char* feature_dtype_name(FeatureDtype d) {
  return d == FeatureDtype::f32 ? "float32" : d == FeatureDtype::f16 ? "float16" : "bfloat16";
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
  JWM_CHECK(h5::attr_exists(f, "format") && h5::attr_read_str(f, "format") == kFeatureCacheFormat,
            "{}: key /: attribute 'format': expected '{}' (not a jwm feature cache)", path, kFeatureCacheFormat);
  JWM_CHECK(h5::attr_read_i64(f, "complete") == 1,
            "{}: key /: attribute 'complete' is not 1 (an interrupted `jwm cache`; rerun the same command to resume)",
            path);
  int64_t ver = h5::attr_read_i64(f, "format_version");
  JWM_CHECK(ver == kFeatureCacheVersion, "{}: key /: format_version: expected {}, got {}", path, kFeatureCacheVersion, ver);
  in.n_episodes = h5::attr_read_i64(f, "n_episodes");
  in.n_frames = h5::attr_read_i64(f, "n_frames");
  in.encoder = read_identity(f);
  in.grid_h = in.encoder.grid_h, in.grid_w = in.encoder.grid_w, in.width = in.encoder.width;
  in.n_tokens = static_cast<int>(h5::attr_read_i64(f, "n_tokens"));
  JWM_CHECK(in.grid_h > 0 && in.grid_w > 0 && int64_t(in.n_tokens) == int64_t(in.grid_h) * in.grid_w && in.width > 0,
            "{}: key /: n_tokens {} / grid {}x{} / width {}: expected n_tokens = grid_h·grid_w > 0 and width > 0", path,
            in.n_tokens, in.grid_h, in.grid_w, in.width);
  std::string dt = h5::attr_read_str(f, "dtype");
  JWM_CHECK(dt == "float32" || dt == "float16" || dt == "bfloat16",
            "{}: key /: attribute 'dtype': expected float32, float16 or bfloat16, got '{}'", path, dt);
  in.dtype = feature_dtype_parse(dt);
  in.compress = static_cast<int>(h5::attr_read_i64(f, "compress"));
  // checked before narrowing: a negative size would also match any shape below (dset_expect: < 0 = any) and
  // then size a vector by T · (−1) (found by the in-process fuzz harness, tests/fuzz/fuzz_feature_cache.cpp)
  auto read_dim = [&](const char* key) { return h5::attr_read_dim(f, key, path); };
  in.action_dim = read_dim("action_dim");
  in.proprio_dim = read_dim("proprio_dim");
  in.state_dim = read_dim("state_dim");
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
    h5::Loc g = h5::group_open(m.episodes, feature_cache_episode_name(i));
    int64_t T = h5::attr_read_i64(g, "length");
    JWM_CHECK(T > 0, "{}: key {}: attribute 'length': expected > 0, got {}", path, g.key, T);
    h5::dset_expect(g, "features", feature_cache_storage_dtype(in.dtype), {T, in.n_tokens, in.width});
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
  h5::Loc g = h5::group_open(impl_->episodes, feature_cache_episode_name(ep));
  const int64_t n = static_cast<int64_t>(frames.size()) * in.n_tokens * in.width;
  if (in.dtype == FeatureDtype::f32) {
    h5::dset_read_rows(g, "features", h5::Dtype::f32, frames, out);
  } else {
    std::vector<uint16_t> raw(static_cast<std::size_t>(n));  // (B, N, E) stored bits
    h5::dset_read_rows(g, "features", feature_cache_storage_dtype(in.dtype), frames, raw.data());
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
  h5::Loc g = h5::group_open(episodes, feature_cache_episode_name(ep));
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

}  // namespace jwm
