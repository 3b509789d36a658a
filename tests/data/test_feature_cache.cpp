// test_feature_cache.cpp — feature cache build/read (single rank): contents against a hand-computed encoder,
// fp16/bf16 storage, resume after interruption (byte-identical), refusal of mismatched or incomplete caches,
// and the source content hash against an independent Python/hashlib implementation.
#include "data/feature_cache.h"
#include "data/feature_cache_build.h"
#include "tests/test_util.h"

#include <gtest/gtest.h>

#include <bit>
#include <cmath>
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <iterator>

#include "base/check.h"
#include "base/half.h"
#include "data/hdf5_util.h"
#include "data/trajectory.h"
#include "model/safetensors.h"

JWM_TEST_MPI_ENVIRONMENT()
using jwm::test::error_of;

namespace fs = std::filesystem;
using namespace jwm;

namespace {


constexpr int kH = 8, kW = 6;

// Token (gy, gx) of a 2x2 grid, channel c: mean of that quadrant's channel c, scaled to [0,1], times
// `gain`, plus a large offset so fp16 rounding is visible. Batched, so batching bugs show as wrong frames.
class QuadrantEncoder : public FrameEncoder {
 public:
  explicit QuadrantEncoder(float gain = 1.f, std::string name = "test_quadrant") : gain_(gain) {
    id_.name = std::move(name);
    id_.weights_hash = fmt::format("builtin:gain={}", gain);
    id_.resolution = kH;
    id_.grid_h = id_.grid_w = 2;
    id_.width = 3;
  }
  const EncoderIdentity& identity() const override { return id_; }
  void encode(float* out, const uint8_t* rgb, int64_t B, int H, int W) override {
    for (int64_t b = 0; b < B; ++b) quadrant_features(out + b * 12, rgb + b * H * W * 3, H, W, gain_);
    ++calls;
  }
  // out (4, 3) for one frame (H, W, 3)
  static void quadrant_features(float* out, const uint8_t* img, int H, int W, float gain) {
    for (int gy = 0; gy < 2; ++gy)
      for (int gx = 0; gx < 2; ++gx)
        for (int c = 0; c < 3; ++c) {
          double s = 0;
          int n = 0;
          for (int y = gy * H / 2; y < (gy + 1) * H / 2; ++y)
            for (int x = gx * W / 2; x < (gx + 1) * W / 2; ++x, ++n) s += img[(y * W + x) * 3 + c];
          out[(gy * 2 + gx) * 3 + c] = static_cast<float>(gain * s / n / 255.0 + 10.0 * c);
        }
  }
  int calls = 0;

 private:
  float gain_;
  EncoderIdentity id_;
};

std::string tmp_dir() {
  fs::path d = fs::temp_directory_path() / fmt::format("jwm_test_fcache_{}", ::getpid());
  fs::create_directories(d);
  return d.string();
}

Episode make_episode(int64_t idx, int64_t T) {
  Episode ep;
  ep.T = T;
  ep.frames.resize(T * kH * kW * 3);
  uint32_t s = 12345u + 77u * uint32_t(idx);
  for (auto& v : ep.frames) v = static_cast<uint8_t>((s = s * 1664525u + 1013904223u) >> 24);
  ep.actions.resize(T * 2);
  ep.proprio.resize(T * 3);
  ep.state.resize(T * 4);
  for (std::size_t k = 0; k < ep.actions.size(); ++k) ep.actions[k] = idx * 100.f + k;
  for (std::size_t k = 0; k < ep.proprio.size(); ++k) ep.proprio[k] = -(idx * 100.f + k);
  for (std::size_t k = 0; k < ep.state.size(); ++k) ep.state[k] = 0.5f * k + idx;
  return ep;
}

const int64_t kLengths[] = {5, 9, 3, 7};

std::string make_dataset(const std::string& name, const std::string& provenance = "unit test") {
  std::string p = tmp_dir() + "/" + name;
  TrajectoryInfo in;
  in.env = "wall";
  in.control_hz = 10;
  in.provenance = provenance;
  in.n_episodes = 4;
  in.action_dim = 2, in.proprio_dim = 3, in.state_dim = 4;
  in.height = kH, in.width = kW;
  TrajectoryWriter w(p, in);
  for (int64_t i = 0; i < 4; ++i) w.write_episode(i, make_episode(i, kLengths[i]));
  w.finalize();
  return p;
}

FeatureCacheOptions opts(const std::string& data, const std::string& out) {
  FeatureCacheOptions o;
  o.data = data;
  o.out = out;
  o.batch = 4;  // episodes of 5, 9, 3, 7 frames: partial last batches
  o.progress = false;
  o.command = "test";
  return o;
}

std::string slurp(const std::string& p) {
  std::ifstream f(p, std::ios::binary);
  return {std::istreambuf_iterator<char>(f), {}};
}


}  // namespace

TEST(FeatureCache, Fp32ContentsMatchPerFrameEncoding) {
  std::string data = make_dataset("a.h5"), out = tmp_dir() + "/a_cache.h5";
  fs::remove(out);
  Comm comm;
  QuadrantEncoder enc;
  feature_cache_build(comm, enc, opts(data, out));
  EXPECT_EQ(enc.calls, 2 + 3 + 1 + 2);  // ceil(T / 4) per episode
  EXPECT_FALSE(fs::exists(out + ".partial"));
  EXPECT_FALSE(fs::exists(out + ".parts"));

  FeatureCacheReader r(out);
  const FeatureCacheInfo& in = r.info();
  EXPECT_EQ(in.n_episodes, 4);
  EXPECT_EQ(in.n_frames, 5 + 9 + 3 + 7);
  EXPECT_EQ(in.n_tokens, 4);
  EXPECT_EQ(in.width, 3);
  EXPECT_EQ(in.dtype, FeatureDtype::f32);
  EXPECT_EQ(in.encoder.name, "test_quadrant");
  EXPECT_EQ(in.encoder.weights_hash, "builtin:gain=1");
  EXPECT_EQ(in.env, "wall");
  EXPECT_EQ(in.source_path, data);
  EXPECT_EQ(in.source_hash, trajectory_content_hash(data));
  EXPECT_EQ(in.action_dim, 2);
  for (int64_t i = 0; i < 4; ++i) {
    Episode ep = make_episode(i, kLengths[i]);
    ASSERT_EQ(r.episode_length(i), ep.T);
    std::vector<float> got(ep.T * 12);  // (T, 4, 3)
    r.read_episode_features(got.data(), i);
    for (int64_t t = 0; t < ep.T; ++t) {
      float want[12];
      QuadrantEncoder::quadrant_features(want, ep.frames.data() + t * kH * kW * 3, kH, kW, 1.f);
      for (int k = 0; k < 12; ++k) EXPECT_EQ(got[t * 12 + k], want[k]) << "ep " << i << " t " << t << " k " << k;
    }
    EXPECT_EQ(r.read_actions(i), ep.actions);
    EXPECT_EQ(r.read_proprio(i), ep.proprio);
    EXPECT_EQ(r.read_state(i), ep.state);
  }
  // Scattered, unsorted, repeated frame lists come back in the asked order.
  std::vector<int64_t> idx = {6, 1, 2, 3, 1, 8};
  std::vector<float> got(idx.size() * 12), all(9 * 12);
  r.read_features(got.data(), 1, idx);
  r.read_episode_features(all.data(), 1);
  for (std::size_t j = 0; j < idx.size(); ++j)
    for (int k = 0; k < 12; ++k) EXPECT_EQ(got[j * 12 + k], all[idx[j] * 12 + k]);
  std::string e = error_of([&] { r.read_features(got.data(), 1, {9}); });
  EXPECT_NE(e.find("frame 9 out of range"), std::string::npos) << e;
}

TEST(FeatureCache, HalfStorageRoundsAsExpected) {
  std::string data = make_dataset("h.h5");
  for (FeatureDtype dt : {FeatureDtype::f16, FeatureDtype::bf16}) {
    std::string out = tmp_dir() + fmt::format("/h_{}.h5", feature_dtype_name(dt));
    fs::remove(out);
    Comm comm;
    QuadrantEncoder enc;
    FeatureCacheOptions o = opts(data, out);
    o.dtype = dt;
    o.compress = 4;
    feature_cache_build(comm, enc, o);
    FeatureCacheReader r(out);
    EXPECT_EQ(r.info().dtype, dt);
    // Half-precision relative spacing: 2^-10 (fp16), 2^-7 (bf16); round to nearest ⇒ error ≤ half of it.
    const double rel = dt == FeatureDtype::f16 ? std::ldexp(1.0, -11) : std::ldexp(1.0, -8);
    double worst = 0;
    int inexact = 0;
    for (int64_t i = 0; i < 4; ++i) {
      Episode ep = make_episode(i, kLengths[i]);
      std::vector<float> got(ep.T * 12);
      r.read_episode_features(got.data(), i);
      for (int64_t t = 0; t < ep.T; ++t) {
        float want[12];
        QuadrantEncoder::quadrant_features(want, ep.frames.data() + t * kH * kW * 3, kH, kW, 1.f);
        for (int k = 0; k < 12; ++k) {
          double err = std::abs(double(got[t * 12 + k]) - want[k]) / std::abs(want[k]);
          worst = std::max(worst, err);
          inexact += got[t * 12 + k] != want[k];
        }
      }
    }
    EXPECT_LE(worst, rel * 1.0000001) << feature_dtype_name(dt);
    EXPECT_GT(inexact, 0) << "no rounding happened: storage is not " << feature_dtype_name(dt);
  }
}

// Exact fp16 conversion of special values, checked through h5py's own float16 decoding.
TEST(FeatureCache, Fp16ReadableByH5py) {
  ASSERT_TRUE(fs::exists("/usr/bin/python3")) << "/usr/bin/python3 missing (bash scripts/install-deps.sh)";
  std::string data = make_dataset("py.h5"), out = tmp_dir() + "/py_cache.h5";
  fs::remove(out);
  Comm comm;
  QuadrantEncoder enc;
  FeatureCacheOptions o = opts(data, out);
  o.dtype = FeatureDtype::f16;
  feature_cache_build(comm, enc, o);
  FeatureCacheReader r(out);
  std::vector<float> mine(5 * 12);
  r.read_episode_features(mine.data(), 0);
  std::string ref = tmp_dir() + "/py_ref.bin";
  std::ofstream(ref, std::ios::binary).write(reinterpret_cast<const char*>(mine.data()), mine.size() * 4);
  std::string cmd = fmt::format(
      "/usr/bin/python3 -c \"import h5py,numpy as np,sys; f=h5py.File('{}','r'); x=f['episodes/000000/features'];"
      "assert x.dtype==np.float16, x.dtype; assert x.shape==(5,4,3), x.shape;"
      "r=np.fromfile('{}',dtype=np.float32).reshape(5,4,3); assert (x[()].astype(np.float32)==r).all();"
      "assert f.attrs['dtype'] in ('float16', b'float16'); print('ok')\" 2>&1",
      out, ref);
  FILE* p = popen(cmd.c_str(), "r");
  ASSERT_NE(p, nullptr);
  char buf[4096];
  std::string s;
  while (fgets(buf, sizeof buf, p)) s += buf;
  EXPECT_EQ(pclose(p), 0) << s;
  EXPECT_NE(s.find("ok"), std::string::npos) << s;
}

TEST(FeatureCache, InterruptedRunResumesToIdenticalFile) {
  std::string data = make_dataset("r.h5");
  std::string ref = tmp_dir() + "/r_ref.h5", out = tmp_dir() + "/r_resumed.h5";
  fs::remove(ref), fs::remove(out), fs::remove_all(out + ".parts");
  Comm comm;
  {
    QuadrantEncoder enc;
    feature_cache_build(comm, enc, opts(data, ref));
  }
  FeatureCacheOptions o = opts(data, out);
  o.stop_after = 2;
  QuadrantEncoder enc1;
  std::string e = error_of([&] { feature_cache_build(comm, enc1, o); });
  EXPECT_NE(e.find("stopped after 2"), std::string::npos) << e;
  EXPECT_FALSE(fs::exists(out)) << "an interrupted cache must not look complete";
  EXPECT_TRUE(fs::exists(out + ".parts/ep_000000.h5"));
  EXPECT_TRUE(fs::exists(out + ".parts/ep_000001.h5"));
  EXPECT_FALSE(fs::exists(out + ".parts/ep_000002.h5"));

  // A resume with other settings is refused, naming what differs.
  FeatureCacheOptions bad = opts(data, out);
  bad.dtype = FeatureDtype::bf16;
  QuadrantEncoder enc_bad;
  e = error_of([&] { feature_cache_build(comm, enc_bad, bad); });
  EXPECT_NE(e.find("dtype"), std::string::npos) << e;
  EXPECT_NE(e.find("bfloat16"), std::string::npos) << e;

  QuadrantEncoder enc2;
  feature_cache_build(comm, enc2, opts(data, out));
  EXPECT_EQ(enc2.calls, 1 + 2) << "the resumed run must encode only episodes 2 and 3";
  EXPECT_FALSE(fs::exists(out + ".parts"));
  std::string a = slurp(ref), b = slurp(out);
  ASSERT_FALSE(a.empty());
  EXPECT_TRUE(a == b) << "resumed cache differs from the uninterrupted one (" << a.size() << " vs " << b.size()
                      << " bytes)";

  // Rerunning a finished command does nothing.
  QuadrantEncoder enc3;
  feature_cache_build(comm, enc3, opts(data, out));
  EXPECT_EQ(enc3.calls, 0);
  // ... but other settings rebuild it.
  FeatureCacheOptions o4 = opts(data, out);
  o4.compress = 3;
  QuadrantEncoder enc4;
  feature_cache_build(comm, enc4, o4);
  EXPECT_EQ(enc4.calls, 2 + 3 + 1 + 2);
  EXPECT_EQ(FeatureCacheReader(out).info().compress, 3);
}

TEST(FeatureCache, CheckMatchesNamesEveryDifference) {
  std::string data = make_dataset("m.h5"), out = tmp_dir() + "/m_cache.h5";
  fs::remove(out);
  Comm comm;
  QuadrantEncoder enc;
  feature_cache_build(comm, enc, opts(data, out));
  FeatureCacheReader r(out);
  EXPECT_NO_THROW(feature_cache_check_matches(r, enc.identity()));
  EncoderIdentity other = QuadrantEncoder(2.f, "other").identity();
  other.resolution = 224;
  other.mean[1] = 0.456f;
  std::string e = error_of([&] { feature_cache_check_matches(r, other); });
  EXPECT_NE(e.find(out), std::string::npos) << e;
  EXPECT_NE(e.find("name 'test_quadrant' (expected 'other')"), std::string::npos) << e;
  EXPECT_NE(e.find("weights_hash"), std::string::npos) << e;
  EXPECT_NE(e.find("resolution 8 (expected 224)"), std::string::npos) << e;
  EXPECT_NE(e.find("mean"), std::string::npos) << e;
  EXPECT_EQ(e.find("width"), std::string::npos) << "width is equal and must not be listed: " << e;
  other = enc.identity();
  other.width = 384;
  e = error_of([&] { feature_cache_check_matches(r, other); });
  EXPECT_NE(e.find("width 3 (expected 384)"), std::string::npos) << e;
}

TEST(FeatureCache, ReaderRefusesIncompleteAndForeignFiles) {
  std::string data = make_dataset("x.h5"), out = tmp_dir() + "/x_cache.h5";
  fs::remove(out);
  Comm comm;
  QuadrantEncoder enc;
  feature_cache_build(comm, enc, opts(data, out));
  std::string inc = tmp_dir() + "/x_incomplete.h5";
  fs::copy_file(out, inc, fs::copy_options::overwrite_existing);
  {
    h5::Loc f = h5::file_open(inc, true);
    h5::attr_write_i64(f, "complete", 0);
  }
  std::string e = error_of([&] { FeatureCacheReader r(inc); });
  EXPECT_NE(e.find("complete"), std::string::npos) << e;
  e = error_of([&] { FeatureCacheReader r(data); });  // a trajectory file is not a cache
  EXPECT_NE(e.find("format"), std::string::npos) << e;
  std::string bad = tmp_dir() + "/x_badshape.h5";
  fs::copy_file(out, bad, fs::copy_options::overwrite_existing);
  {
    h5::Loc f = h5::file_open(bad, true);
    H5Ldelete(f.id(), "/episodes/000002/features", H5P_DEFAULT);
    h5::Loc g = h5::group_open(h5::group_open(f, "episodes"), "000002");
    std::vector<float> v(3 * 4 * 2);
    h5::dset_write(g, "features", {h5::Dtype::f32, {3, 4, 2}, {}, 0}, v.data());
  }
  e = error_of([&] { FeatureCacheReader r(bad); });
  EXPECT_NE(e.find("/episodes/000002/features"), std::string::npos) << e;
  EXPECT_NE(e.find("expected shape (3, 4, 3)"), std::string::npos) << e;
  // Negative or wrapping sizes (found by tests/fuzz/fuzz_feature_cache.cpp): a negative action_dim matched any
  // shape and then sized the actions vector by T · (−1) (std::length_error, naming nothing); 2^32 + 2 wrapped to 2.
  for (int64_t v : {int64_t(-1), (int64_t(1) << 32) + 2}) {
    const std::string neg = tmp_dir() + "/x_negdim.h5";
    fs::copy_file(out, neg, fs::copy_options::overwrite_existing);
    {
      h5::Loc f = h5::file_open(neg, true);
      h5::attr_write_i64(f, "action_dim", v);
    }
    h5::file_seal(neg);  // the reader trusts a sealed file's layout only as far as its own checks go
    e = error_of([&] {
      FeatureCacheReader r(neg);
      (void)r.read_actions(0);
    });
    EXPECT_NE(e.find(fmt::format("attribute 'action_dim': expected a non-negative size, got {}", v)), std::string::npos)
        << e;
  }
  // Bad build inputs.
  e = error_of([&] { feature_cache_build(comm, enc, opts(tmp_dir() + "/nope.h5", tmp_dir() + "/nope_out.h5")); });
  EXPECT_NE(e.find("not found"), std::string::npos) << e;
  EXPECT_FALSE(fs::exists(tmp_dir() + "/nope_out.h5"));
}

// The content hash ignores provenance text, changes with one pixel, and equals an independent
// h5py + hashlib implementation of the documented definition (docs/data-formats.md).
TEST(FeatureCache, SourceContentHash) {
  std::string a = make_dataset("ha.h5", "provenance one"), b = make_dataset("hb.h5", "provenance two");
  std::string ha = trajectory_content_hash(a);
  EXPECT_EQ(ha.size(), 64u);
  EXPECT_EQ(ha, trajectory_content_hash(b));
  std::string c = tmp_dir() + "/hc.h5";
  fs::copy_file(a, c, fs::copy_options::overwrite_existing);
  {
    h5::Loc f = h5::file_open(c, true);
    h5::Loc g = h5::group_open(h5::group_open(f, "episodes"), "000003");
    Episode ep = make_episode(3, 7);
    ep.frames[100] ^= 1;
    H5Ldelete(g.id(), "frames", H5P_DEFAULT);
    h5::dset_write(g, "frames", {h5::Dtype::u8, {7, kH, kW, 3}, {}, 0}, ep.frames.data());
  }
  EXPECT_NE(trajectory_content_hash(c), ha);

  // The independent implementation is the point of this test: a missing interpreter is a failure.
  ASSERT_TRUE(fs::exists("/usr/bin/python3")) << "/usr/bin/python3 (with h5py, numpy) is required by this test";
  std::string script = tmp_dir() + "/hash.py";
  std::ofstream(script) << R"(import sys, h5py, hashlib, struct, numpy as np
f = h5py.File(sys.argv[1], 'r'); a = f.attrs
def s(x): x = x.decode() if isinstance(x, bytes) else x; b = x.encode(); return struct.pack('<Q', len(b)) + b
h = hashlib.sha256()
h.update(s('jwm-trajectory-content-v1') + s(a['env']) + struct.pack('<d', float(a['control_hz'])))
for k in ['n_episodes', 'action_dim', 'proprio_dim', 'state_dim', 'height', 'width']: h.update(struct.pack('<q', int(a[k])))
top = hashlib.sha256(); top.update(h.digest())
for i in range(int(a['n_episodes'])):
    g = f['episodes/%06d' % i]; e = hashlib.sha256(); e.update(struct.pack('<q', int(g.attrs['length'])))
    for k in ['frames', 'actions', 'proprio', 'state']: e.update(np.ascontiguousarray(g[k][()]).tobytes())
    top.update(e.digest())
print(top.hexdigest())
)";
  FILE* p = popen(fmt::format("/usr/bin/python3 {} {} 2>&1", script, a).c_str(), "r");
  char buf[4096];
  std::string out;
  while (fgets(buf, sizeof buf, p)) out += buf;
  EXPECT_EQ(pclose(p), 0) << out;
  EXPECT_EQ(out, ha + "\n");
}

namespace {
// Emits a fixed list of awkward values (subnormals, ties, overflow edges) regardless of the pixels.
class ValuesEncoder : public FrameEncoder {
 public:
  ValuesEncoder() {
    uint32_t s = 7;
    for (float v : {0.f, -0.f, 1.f, -1.f, 65504.f, 65519.f, 65520.f, 1e6f, -1e6f, 6.1035156e-05f, 6.0e-05f, 5.96e-08f,
                    2.98e-08f, 2.99e-08f, 1e-10f, 1.00048828125f, 1.00146484375f, 3.3895314e38f, 1.0039062f, 1.01171875f})
      vals_.push_back(v);
    while (vals_.size() < 256) {  // random magnitudes over the whole fp16 range and beyond
      s = s * 1664525u + 1013904223u;
      float m = std::ldexp(1.f + (s >> 8) / 16777216.f, int(s % 60) - 30);
      vals_.push_back((s & 1) ? -m : m);
    }
    id_.name = "values";
    id_.weights_hash = "builtin:values";
    id_.resolution = kH;
    id_.grid_h = id_.grid_w = 1;
    id_.width = static_cast<int>(vals_.size());
  }
  const EncoderIdentity& identity() const override { return id_; }
  void encode(float* out, const uint8_t*, int64_t B, int, int) override {
    for (int64_t b = 0; b < B; ++b) std::copy(vals_.begin(), vals_.end(), out + b * vals_.size());
  }
  std::vector<float> vals_;

 private:
  EncoderIdentity id_;
};
}  // namespace

// Stored fp16/bf16 bits equal numpy's float16 and torch's bfloat16 conversions (both round to nearest even).
TEST(FeatureCache, HalfBitsMatchNumpyAndTorch) {
  ASSERT_TRUE(fs::exists("/usr/bin/python3")) << "/usr/bin/python3 (numpy, torch) is required by this test";
  std::string data = make_dataset("bits.h5");
  ValuesEncoder enc;
  std::string ref = tmp_dir() + "/bits_ref.bin";
  std::ofstream(ref, std::ios::binary).write(reinterpret_cast<const char*>(enc.vals_.data()), enc.vals_.size() * 4);
  for (const char* dt : {"fp16", "bf16"}) {
    std::string out = tmp_dir() + fmt::format("/bits_{}.h5", dt);
    fs::remove(out);
    Comm comm;
    FeatureCacheOptions o = opts(data, out);
    o.dtype = feature_dtype_parse(dt);
    feature_cache_build(comm, enc, o);
    {
      // Our reader's decoding equals the scalar reference decoders (model/safetensors.h) on every value.
      FeatureCacheReader r(out);
      std::vector<float> got(enc.vals_.size());
      std::vector<uint16_t> bits(enc.vals_.size());
      h5::Loc f = h5::file_open(out, false);
      h5::dset_read_rows(h5::group_open(h5::group_open(f, "episodes"), "000001"), "features",
                         std::string(dt) == "fp16" ? h5::Dtype::f16 : h5::Dtype::u16, {3}, bits.data());
      bool any_inf = false;
      for (uint16_t b : bits) any_inf |= std::string(dt) == "fp16" && (b & 0x7c00) == 0x7c00;
      if (any_inf) {
        // Values beyond ±65504 are stored as ±inf in fp16; the training reader refuses them, naming the episode.
        try {
          r.read_features(got.data(), 1, {3});
          ADD_FAILURE() << "a non-finite fp16 feature was read without complaint";
        } catch (const Error& e) {
          EXPECT_NE(std::string(e.what()).find("episode 1 frame 3"), std::string::npos) << e.what();
        }
      } else {
        r.read_features(got.data(), 1, {3});
      }
      int subnormal = 0;
      for (std::size_t k = 0; k < bits.size(); ++k) {
        const float want = std::string(dt) == "fp16" ? f16_to_f32(bits[k]) : bf16_to_f32(bits[k]);
        if (!any_inf) EXPECT_EQ(std::bit_cast<uint32_t>(got[k]), std::bit_cast<uint32_t>(want)) << dt << " value " << k;
        subnormal += std::string(dt) == "fp16" && (bits[k] & 0x7c00) == 0 && (bits[k] & 0x3ff) != 0;
      }
      if (std::string(dt) == "fp16") {
        EXPECT_GT(subnormal, 0) << "the value list must exercise fp16 subnormals";
      }
    }
    std::string py = std::string(dt) == "fp16"
                         ? "want=r.astype(np.float16).view(np.uint16)"
                         : "import torch; want=torch.from_numpy(r).to(torch.bfloat16).view(torch.int16).numpy().view(np.uint16)";
    std::string cmd = fmt::format(
        "/usr/bin/python3 -W ignore -c \"import h5py,numpy as np; f=h5py.File('{}','r'); x=f['episodes/000001/features'][()];"
        "r=np.fromfile('{}',dtype=np.float32); {}; got=x.view(np.uint16)[3,0];"
        "bad=np.nonzero(got!=want)[0]; print('mismatch', [(float(r[i]), hex(got[i]), hex(want[i])) for i in bad[:5]]) if len(bad) else print('ok')\" 2>&1",
        out, ref, py);
    FILE* p = popen(cmd.c_str(), "r");
    char buf[4096];
    std::string s;
    while (fgets(buf, sizeof buf, p)) s += buf;
    EXPECT_EQ(pclose(p), 0) << s;
    EXPECT_EQ(s, "ok\n") << dt;
  }
}

namespace {
// Removes this process's scratch directory after all tests.
struct ScratchCleanup : ::testing::Environment {
  void TearDown() override { std::error_code ec; fs::remove_all(fs::temp_directory_path() / fmt::format("jwm_test_fcache_{}", ::getpid()), ec); }
};
const auto* const kScratchCleanup = ::testing::AddGlobalTestEnvironment(new ScratchCleanup);
}  // namespace
