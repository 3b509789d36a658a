// feature_cache_build.cpp — `jwm cache`: encodes a trajectory dataset into the feature cache (see
// feature_cache_build.h), MPI-parallel over episodes, resumable.
#include "data/feature_cache_build.h"

#include <fmt/ranges.h>

#include <algorithm>
#include <array>
#include <cmath>
#include <cstdio>
#include <cstring>
#include <filesystem>
#include <nlohmann/json.hpp>

#include "base/check.h"
#include "base/file_atomic.h"
#include "base/file_identity.h"
#include "base/half.h"
#include "base/progress.h"
#include "base/sha256.h"
#include "data/feature_cache_format.h"
#include "data/hdf5_util.h"
#include "data/trajectory.h"

namespace fs = std::filesystem;

namespace jwm {
namespace {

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

// What every rank compares before working on one dataset: cheap (two episodes and 128 KiB read) yet it
// differs for any two files that are not copies: size, schema, lengths, head/tail bytes, first/last episode.
std::string source_identity(const std::string& path, const TrajectoryReader& src) {
  Sha256 h;
  std::error_code ec;
  const auto size = static_cast<uint64_t>(fs::file_size(path, ec));
  h.update(&size, sizeof size);
  const std::string schema = trajectory_content_hash(src.info(), {});  // schema only
  h.update(schema.data(), schema.size());
  for (int64_t i = 0; i < src.n_episodes(); ++i) {
    const int64_t T = src.episode_length(i);
    h.update(&T, sizeof T);
  }
  if (std::FILE* f = ::fdopen(file_open_read("--data", path), "rb")) {  // (opened by the reader already: a regular file)
    std::vector<uint8_t> buf(64 << 10);
    h.update(buf.data(), std::fread(buf.data(), 1, buf.size(), f));
    if (std::fseek(f, -static_cast<long>(buf.size()), SEEK_END) == 0)
      h.update(buf.data(), std::fread(buf.data(), 1, buf.size(), f));
    std::fclose(f);
  }
  for (int64_t i : {int64_t{0}, src.n_episodes() - 1}) {
    const auto d = trajectory_episode_digest(src.read_episode(i));
    h.update(d.data(), 32);
  }
  return sha256_hex(h.digest());
}

// What makes two cache runs "the same command": a resumed run must agree on all of it.
nlohmann::json build_manifest(const EncoderIdentity& id, const FeatureCacheOptions& o, const std::string& source_hash,
                              int64_t n_episodes) {
  nlohmann::json j;
  j["format_version"] = kFeatureCacheVersion;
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

// Creates <out>.parts/ with a manifest, or checks that an existing one is from the same command.
void parts_prepare(const std::string& dir, const nlohmann::json& manifest) {
  const std::string mpath = dir + "/manifest.json";
  if (fs::exists(mpath)) {
    const std::string text = file_read_all("cache resume manifest", mpath);
    nlohmann::json old;
    try {
      old = nlohmann::json::parse(text);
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
  file_write_atomic(mpath, manifest.dump(2) + "\n");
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
  const std::string tmp = file_partial_path(p);
  {
    h5::Loc f = h5::file_create(tmp);
    h5::attr_write_i64(f, "complete", 0);
    h5::attr_write_str(f, "source_hash", source_hash);
    h5::Loc g = h5::group_create(f, "episode");
    h5::DsetSpec fs;
    fs.dtype = feature_cache_storage_dtype(o.dtype);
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
  h5::file_seal(tmp);
  file_publish(tmp, p);
}

// Rank 0: parts in episode order → <out>.partial → <out>. Raw chunks are copied (no re-encoding).
void parts_merge(const std::string& dir, const FeatureCacheOptions& o, const TrajectoryReader& src,
                 const EncoderIdentity& id, const std::string& source_hash) {
  const TrajectoryInfo& in = src.info();
  const std::string tmp = file_partial_path(o.out);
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
    h5::attr_write_str(f, "format", kFeatureCacheFormat);
    h5::attr_write_i64(f, "format_version", kFeatureCacheVersion);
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
      h5::object_copy(pf, "episode", eps, feature_cache_episode_name(i));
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
  try {
    h5::file_seal(tmp);
  } catch (...) {
    std::error_code ec;
    fs::remove(tmp, ec);
    throw;
  }
  file_publish(tmp, o.out);  // (a failed rename removes tmp)
}

// 0. Every rank must read the same dataset: with node-local disks one path can name different files, and each rank
// hashes only its own episodes below, so a mix would go unnoticed. Ranks compare an identity (file size, schema,
// episode lengths, head and tail bytes, first and last episode content).
void source_agree_identity(Comm& comm, const FeatureCacheOptions& o, const TrajectoryReader& src) {
  std::string ident;
  comm.error_agree(error_capture([&] { ident = source_identity(o.data, src); }));
  const std::vector<std::string> all = comm.allgather(ident);
  comm.error_agree(error_capture([&] {
    for (int r = 1; r < comm.size(); ++r)
      JWM_CHECK(all[static_cast<std::size_t>(r)] == all[0],
                "--data {}: rank {} reads a different file than rank 0 at this path (size or content differs; "
                "node-local copies?): expected every rank to see the same dataset",
                o.data, r);
  }));
}

// 1. Source content hash: each rank hashes its episodes (i % size == rank), then all digests are shared.
std::string source_hash_episodes(Comm& comm, const TrajectoryReader& src, bool show) {
  const int64_t n_ep = src.info().n_episodes;
  const auto mine = [&](int64_t i) { return i % comm.size() == comm.rank(); };
  std::vector<std::array<uint8_t, 32>> digests(static_cast<std::size_t>(n_ep));
  int64_t my_frames = 0;
  for (int64_t i = 0; i < n_ep; ++i)
    if (mine(i)) my_frames += src.episode_length(i);
  comm.error_agree(error_capture([&] {
    ProgressBar hp(show, "cache: hashing ", my_frames, "frames");
    for (int64_t i = 0; i < n_ep; ++i)
      if (mine(i)) {
        Episode ep = src.read_episode(i);
        digests[static_cast<std::size_t>(i)] = trajectory_episode_digest(ep);
        hp.add(ep.T);
      }
  }));
  std::string blob(reinterpret_cast<const char*>(digests.data()), digests.size() * 32);
  std::vector<std::string> blobs = comm.allgather(blob);
  for (int64_t i = 0; i < n_ep; ++i) {
    const std::string& b = blobs[static_cast<std::size_t>(i % comm.size())];
    std::memcpy(digests[static_cast<std::size_t>(i)].data(), b.data() + i * 32, 32);
  }
  return trajectory_content_hash(src.info(), digests);
}

// 2. Rank 0: is o.out already this cache (same source, encoder, dtype, compression, and no parts directory of an
// unfinished build)? If not, prepares (or validates, when resuming) the parts directory. Agreed on every rank.
bool cache_check_up_to_date(Comm& comm, const FeatureCacheOptions& o, const EncoderIdentity& id,
                            const std::string& source_hash, const std::string& dir, int64_t n_ep) {
  const nlohmann::json manifest = build_manifest(id, o, source_hash, n_ep);
  int64_t up_to_date = 0;
  std::string err;
  if (comm.is_root()) {
    err = error_capture([&] {
      if (fs::exists(o.out) && !fs::exists(dir)) {
        try {
          FeatureCacheReader old(o.out);
          feature_cache_check_matches(old, id);  // built by another encoder: throws, rebuilt below
          up_to_date = old.info().source_hash == source_hash && old.info().dtype == o.dtype &&
                       old.info().compress == o.compress;
        } catch (const Error&) {
          up_to_date = 0;  // unreadable or different: rebuilt below
        }
      }
      if (!up_to_date) parts_prepare(dir, manifest);
    });
  }
  comm.error_agree(err);
  comm.bcast(&up_to_date, sizeof up_to_date);
  return up_to_date != 0;
}

struct EncodeCount {
  double frames = 0;   // frames encoded this run, all ranks
  double seconds = 0;  // rank 0's encoding time
};

// 3. Encodes this rank's unfinished episodes into their parts (a finished part is skipped: a resumed build).
EncodeCount parts_encode_mine(Comm& comm, FrameEncoder& enc, const FeatureCacheOptions& o, const TrajectoryReader& src,
                              const std::string& source_hash, const std::string& dir, bool show) {
  const int64_t n_ep = src.info().n_episodes;
  std::vector<int64_t> todo;
  int64_t todo_frames = 0, skipped = 0;
  for (int64_t i = 0; i < n_ep; ++i)
    if (i % comm.size() == comm.rank()) {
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
  comm.error_agree(error_capture([&] {
    int64_t encoded = 0;
    for (int64_t i : todo) {
      JWM_CHECK(o.stop_after < 0 || encoded < o.stop_after,
                "cache: stopped after {} episodes as requested (--stop-after); rerun without it to resume", encoded);
      part_write(part_path(dir, i), enc, o, src.info(), src.read_episode(i), source_hash, prog);
      ++encoded;
    }
  }));
  EncodeCount c;
  c.seconds = prog.seconds();
  c.frames = comm.allreduce_sum(double(todo_frames));
  return c;
}

// 4. Rank 0 merges the parts into o.out; everyone learns whether it worked. Rank 0 reports what it wrote.
void parts_merge_agreed(Comm& comm, const FeatureCacheOptions& o, const TrajectoryReader& src,
                        const EncoderIdentity& id, const std::string& source_hash, const std::string& dir,
                        const EncodeCount& c) {
  std::string err;
  if (comm.is_root()) err = error_capture([&] { parts_merge(dir, o, src, id, source_hash); });
  comm.error_agree(err);
  if (comm.is_root()) {
    std::error_code ec;
    fs::remove_all(dir, ec);  // best effort: the cache is complete either way
    if (o.progress) {
      auto bytes = fs::file_size(o.out);
      std::fprintf(stderr,
                   "cache: wrote %s: %lld episodes, %lld frames encoded this run (%.1f frames/s over %d rank%s), "
                   "%s %dx%dx%d, %.1f MiB (%lld bytes)\n",
                   o.out.c_str(), (long long)src.info().n_episodes, (long long)c.frames,
                   c.seconds > 0 ? c.frames / c.seconds : 0.0, comm.size(), comm.size() > 1 ? "s" : "",
                   feature_dtype_name(o.dtype), id.grid_h, id.grid_w, id.width, bytes / 1048576.0, (long long)bytes);
    }
  }
  comm.barrier();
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
  comm.error_agree(error_capture([&] { src_ptr = std::make_unique<TrajectoryReader>(o.data); }));
  const TrajectoryReader& src = *src_ptr;

  source_agree_identity(comm, o, src);
  const std::string source_hash = source_hash_episodes(comm, src, show);
  const std::string dir = o.out + ".parts";
  if (cache_check_up_to_date(comm, o, id, source_hash, dir, src.info().n_episodes)) {
    if (show) std::fprintf(stderr, "cache: %s is up to date (same source and encoder); nothing to do\n", o.out.c_str());
    return;
  }
  const EncodeCount c = parts_encode_mine(comm, enc, o, src, source_hash, dir, show);
  parts_merge_agreed(comm, o, src, id, source_hash, dir, c);
}

}  // namespace jwm
