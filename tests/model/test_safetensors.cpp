// test_safetensors.cpp — safetensors reader/writer: round trip, dtype conversion, malformed files,
// and interop with files written by the Python reference (tests/golden/layers.safetensors).
#include <gtest/gtest.h>

#include <cmath>
#include <cstring>
#include <filesystem>
#include <fstream>
#include <random>

#include "base/check.h"
#include "base/half.h"
#include "model/safetensors.h"

namespace fs = std::filesystem;
using namespace jwm;

namespace {

std::string tmp_path(const std::string& name) {
  fs::path d = fs::temp_directory_path() / ("jwm_test_st_" + std::to_string(::getpid()));
  fs::create_directories(d);
  return (d / name).string();
}

void write_bytes(const std::string& path, const std::string& bytes) {
  std::ofstream f(path, std::ios::binary);
  f.write(bytes.data(), std::streamsize(bytes.size()));
}

std::string read_bytes(const std::string& path) {
  std::ifstream f(path, std::ios::binary);
  return std::string(std::istreambuf_iterator<char>(f), {});
}

// A raw file: u64 header size, header text, then `data_bytes` zero bytes of buffer.
std::string raw_file(const std::string& header, size_t data_bytes, uint64_t size_override = 0) {
  uint64_t n = size_override ? size_override : header.size();
  std::string s(8, '\0');
  std::memcpy(s.data(), &n, 8);
  return s + header + std::string(data_bytes, '\0');
}

// Expects opening `bytes` as a file to throw a jwm::Error whose message names the file and contains `what`.
void expect_bad(const std::string& name, const std::string& bytes, const std::string& what) {
  const std::string p = tmp_path(name + ".safetensors");
  write_bytes(p, bytes);
  try {
    SafetensorsFile f(p);
    ADD_FAILURE() << name << ": expected an error containing '" << what << "'";
  } catch (const Error& e) {
    std::string msg = e.what();
    EXPECT_NE(msg.find(p), std::string::npos) << name << ": message does not name the file: " << msg;
    EXPECT_NE(msg.find(what), std::string::npos) << name << ": message lacks '" << what << "': " << msg;
    EXPECT_EQ(msg.find('\n'), std::string::npos) << name << ": message is not one line: " << msg;
  }
}

}  // namespace

TEST(Safetensors, RoundTripAllDtypesAndMetadata) {
  const std::string p = tmp_path("rt.safetensors");
  std::vector<float> a = {1.5f, -2.25f, 3.0f, 0.0f, 1e-30f, -7.0f};  // (2, 3)
  std::vector<double> b = {M_PI, -M_E, 1e300};                          // (3)
  std::vector<int64_t> c = {-1, 1LL << 40};                             // (2, 1)
  std::vector<uint16_t> h = {0x3C00, 0xC000};                           // F16 (2)
  double scalar = 42.0;                                                 // shape []
  std::vector<StWrite> w = {
      {"z.first", "F32", {2, 3}, a.data(), 24},
      {"b", "F64", {3}, b.data(), 24},
      {"empty", "F32", {0, 5}, nullptr, 0},
      {"c", "I64", {2, 1}, c.data(), 16},
      {"h", "F16", {2}, h.data(), 4},
      {"s", "F64", {}, &scalar, 8},
  };
  safetensors_write(p, w, {{"config", "{\"x\": 1}"}, {"k", "v"}});
  EXPECT_FALSE(fs::exists(p + ".partial"));

  // Header length is a multiple of 8 and the JSON is space padded.
  std::string raw = read_bytes(p);
  uint64_t n;
  std::memcpy(&n, raw.data(), 8);
  EXPECT_EQ(n % 8, 0u);
  EXPECT_EQ(raw.size(), 8 + n + 24 + 24 + 16 + 4 + 8);

  SafetensorsFile f(p);
  ASSERT_EQ(f.tensors().size(), 6u);
  // Offset order = write order (the zero-size tensor sits between b and c).
  std::vector<std::string> order;
  for (const auto& t : f.tensors()) order.push_back(t.name);
  EXPECT_EQ(order, (std::vector<std::string>{"z.first", "b", "empty", "c", "h", "s"}));
  EXPECT_EQ(f.metadata().at("config"), "{\"x\": 1}");
  EXPECT_EQ(f.metadata().at("k"), "v");
  EXPECT_EQ(f.find("nope"), nullptr);

  std::vector<float> a2(6);
  f.read_f32("z.first", a2.data(), {2, 3});
  EXPECT_EQ(a2, a);
  std::vector<double> b2(3);
  f.read_f64("b", b2.data(), {3});
  EXPECT_EQ(b2, b);
  std::vector<float> bf(3);
  f.read_f32("b", bf.data(), {3});  // F64 → float narrows
  EXPECT_EQ(bf[0], float(M_PI));
  EXPECT_TRUE(std::isinf(bf[2]));
  const StTensor* ct = f.find("c");
  ASSERT_NE(ct, nullptr);
  EXPECT_EQ(ct->dtype, "I64");
  EXPECT_EQ(ct->shape, (std::vector<int64_t>{2, 1}));
  int64_t c2[2];
  std::memcpy(c2, f.data(*ct), 16);
  EXPECT_EQ(c2[1], 1LL << 40);
  double s2 = 0;
  f.read_f64("s", &s2, {});
  EXPECT_EQ(s2, 42.0);
  f.read_f32("empty", nullptr, {0, 5});
  std::vector<double> h2(2);
  f.read_f64("h", h2.data(), {2});
  EXPECT_EQ(h2, (std::vector<double>{1.0, -2.0}));

  // Overwriting an existing file works and replaces it whole.
  safetensors_write(p, {{"only", "F32", {1}, a.data(), 4}});
  SafetensorsFile g(p);
  EXPECT_EQ(g.tensors().size(), 1u);
  EXPECT_TRUE(g.metadata().empty());
}

TEST(Safetensors, HalfAndBfloat16Conversion) {
  // Bit patterns with hand-known values (IEEE binary16 / bfloat16).
  const std::vector<std::pair<uint16_t, float>> f16 = {
      {0x3C00, 1.0f},        {0xC000, -2.0f},        {0x3800, 0.5f},    {0x7BFF, 65504.0f},
      {0x0400, 0x1p-14f},    {0x0001, 0x1p-24f},     {0x03FF, 1023 * 0x1p-24f},
      {0x3555, 0x1.554p-2f}, {0x0000, 0.0f},         {0xBC01, -(1 + 0x1p-10f)}};
  for (auto [bits, v] : f16) EXPECT_EQ(f16_to_f32(bits), v) << std::hex << bits;
  EXPECT_TRUE(std::signbit(f16_to_f32(0x8000)));
  EXPECT_TRUE(std::isinf(f16_to_f32(0x7C00)) && f16_to_f32(0x7C00) > 0);
  EXPECT_TRUE(std::isinf(f16_to_f32(0xFC00)) && f16_to_f32(0xFC00) < 0);
  EXPECT_TRUE(std::isnan(f16_to_f32(0x7E00)));

  EXPECT_EQ(bf16_to_f32(0x3F80), 1.0f);
  EXPECT_EQ(bf16_to_f32(0x4049), 3.140625f);
  EXPECT_EQ(bf16_to_f32(0xC2F7), -123.5f);
  EXPECT_EQ(f32_to_bf16(1.0f), 0x3F80);
  EXPECT_EQ(f32_to_bf16(1.0f + 0x1p-8f), 0x3F80);      // tie → even (down)
  EXPECT_EQ(f32_to_bf16(1.0f + 3 * 0x1p-8f), 0x3F82);  // tie → even (up)
  EXPECT_EQ(f32_to_bf16(1.0f + 0x1p-8f + 0x1p-20f), 0x3F81);  // above the tie → up
  EXPECT_TRUE(std::isnan(bf16_to_f32(f32_to_bf16(NAN))));

  // Through a file: read_f32 / read_f64 convert F16 and BF16.
  const std::string p = tmp_path("half.safetensors");
  std::vector<uint16_t> hb, bb = {0x3F80, 0x4049, 0xC2F7};
  for (auto [bits, v] : f16) hb.push_back(bits);
  safetensors_write(p, {{"h", "F16", {int64_t(hb.size())}, hb.data(), int64_t(2 * hb.size())},
                        {"bf", "BF16", {3, 1}, bb.data(), 6}});
  SafetensorsFile f(p);
  std::vector<float> hv(hb.size());
  f.read_f32("h", hv.data(), {int64_t(hb.size())});
  for (size_t i = 0; i < f16.size(); ++i) EXPECT_EQ(hv[i], f16[i].second);
  std::vector<double> bv(3);
  f.read_f64("bf", bv.data(), {3, 1});
  EXPECT_EQ(bv, (std::vector<double>{1.0, 3.140625, -123.5}));
}

TEST(Safetensors, ReadErrorsNameFileTensorAndShapes) {
  const std::string p = tmp_path("err.safetensors");
  std::vector<float> a(6, 1.0f);
  std::vector<int64_t> ix(2, 3);
  safetensors_write(p, {{"w", "F32", {2, 3}, a.data(), 24}, {"ix", "I64", {2}, ix.data(), 16}});
  SafetensorsFile f(p);
  std::vector<float> dst(6);
  try {
    f.read_f32("w", dst.data(), {3, 2});
    ADD_FAILURE();
  } catch (const Error& e) {
    std::string m = e.what();
    EXPECT_NE(m.find(p), std::string::npos) << m;
    EXPECT_NE(m.find("'w'"), std::string::npos) << m;
    EXPECT_NE(m.find("[2, 3]"), std::string::npos) << m;
    EXPECT_NE(m.find("[3, 2]"), std::string::npos) << m;
  }
  try {
    f.read_f32("missing.weight", dst.data(), {6});
    ADD_FAILURE();
  } catch (const Error& e) {
    std::string m = e.what();
    EXPECT_NE(m.find("missing.weight"), std::string::npos) << m;
    EXPECT_NE(m.find("not found"), std::string::npos) << m;
  }
  EXPECT_THROW(f.read_f32("ix", dst.data(), {2}), Error);  // integer dtype is not converted
  EXPECT_THROW(SafetensorsFile(tmp_path("does_not_exist.safetensors")), Error);
}

TEST(Safetensors, WriterRejectsBadInput) {
  const std::string p = tmp_path("werr.safetensors");
  float x[4] = {};
  EXPECT_THROW(safetensors_write(p, {{"a", "F32", {2, 2}, x, 12}}), Error);  // byte count ≠ shape
  EXPECT_THROW(safetensors_write(p, {{"a", "F32", {1}, x, 4}, {"a", "F32", {1}, x, 4}}), Error);
  EXPECT_THROW(safetensors_write(p, {{"a", "Q7", {1}, x, 4}}), Error);
  EXPECT_THROW(safetensors_write(p, {{"__metadata__", "F32", {1}, x, 4}}), Error);
  EXPECT_FALSE(fs::exists(p));
  EXPECT_FALSE(fs::exists(p + ".partial"));
  EXPECT_THROW(safetensors_write(tmp_path("no_such_dir/x.safetensors"), {{"a", "F32", {1}, x, 4}}), Error);
}

TEST(Safetensors, MalformedFilesAreErrors) {
  const std::string ok = R"({"a":{"dtype":"F32","shape":[2],"data_offsets":[0,8]}})";
  {  // sanity: the baseline is accepted
    const std::string p = tmp_path("baseline.safetensors");
    write_bytes(p, raw_file(ok, 8));
    SafetensorsFile f(p);
    EXPECT_EQ(f.tensors().size(), 1u);
  }
  expect_bad("empty", "", "truncated");
  expect_bad("short", std::string(5, '\0'), "truncated");
  expect_bad("huge_header", raw_file(ok, 8, 200'000'000), "exceeds the limit");
  expect_bad("header_past_eof", raw_file(ok, 8, ok.size() + 100), "exceeds the file");
  expect_bad("not_brace", raw_file(R"(["a"]   )", 0), "does not start with");
  expect_bad("bad_json", raw_file(R"({"a":{"dtype":"F32",)", 0), "not valid JSON");
  expect_bad("trailing_garbage", raw_file(ok + "x", 8), "not valid JSON");
  expect_bad("entry_not_object", raw_file(R"({"a":3})", 0), "not a JSON object");
  expect_bad("no_dtype", raw_file(R"({"a":{"shape":[2],"data_offsets":[0,8]}})", 8), "dtype");
  expect_bad("no_shape", raw_file(R"({"a":{"dtype":"F32","data_offsets":[0,8]}})", 8), "shape");
  expect_bad("no_offsets", raw_file(R"({"a":{"dtype":"F32","shape":[2]}})", 8), "data_offsets");
  expect_bad("offsets_len3", raw_file(R"({"a":{"dtype":"F32","shape":[2],"data_offsets":[0,8,9]}})", 8),
             "data_offsets");
  expect_bad("unknown_dtype", raw_file(R"({"a":{"dtype":"F33","shape":[2],"data_offsets":[0,8]}})", 8),
             "unknown dtype");
  expect_bad("negative_dim", raw_file(R"({"a":{"dtype":"F32","shape":[-2],"data_offsets":[0,8]}})", 8),
             "non-negative");
  expect_bad("float_dim", raw_file(R"({"a":{"dtype":"F32","shape":[2.5],"data_offsets":[0,8]}})", 8), "non-negative");
  expect_bad("overflow_dims",
             raw_file(R"({"a":{"dtype":"F32","shape":[4294967296,4294967296,4],"data_offsets":[0,8]}})", 8),
             "overflows");
  expect_bad("offset_out_of_range", raw_file(R"({"a":{"dtype":"F32","shape":[2],"data_offsets":[0,16]}})", 8),
             "outside the data buffer");
  expect_bad("offset_reversed", raw_file(R"({"a":{"dtype":"F32","shape":[2],"data_offsets":[8,0]}})", 8),
             "outside the data buffer");
  expect_bad("negative_offset", raw_file(R"({"a":{"dtype":"F32","shape":[2],"data_offsets":[-8,0]}})", 8),
             "non-negative");
  expect_bad("wrong_byte_count", raw_file(R"({"a":{"dtype":"F32","shape":[3],"data_offsets":[0,8]}})", 8),
             "needs 12");
  expect_bad("overlap",
             raw_file(R"({"a":{"dtype":"F32","shape":[2],"data_offsets":[0,8]},)"
                      R"("b":{"dtype":"F32","shape":[2],"data_offsets":[4,12]}})",
                      12),
             "overlaps");
  expect_bad("same_range",
             raw_file(R"({"a":{"dtype":"F32","shape":[2],"data_offsets":[0,8]},)"
                      R"("b":{"dtype":"F32","shape":[2],"data_offsets":[0,8]}})",
                      8),
             "overlaps");
  expect_bad("hole",
             raw_file(R"({"a":{"dtype":"F32","shape":[1],"data_offsets":[0,4]},)"
                      R"("b":{"dtype":"F32","shape":[1],"data_offsets":[8,12]}})",
                      12),
             "hole");
  expect_bad("trailing_bytes", raw_file(ok, 12), "index only 8");
  expect_bad("duplicate_key",
             raw_file(R"({"a":{"dtype":"F32","shape":[1],"data_offsets":[0,4]},)"
                      R"("a":{"dtype":"F32","shape":[1],"data_offsets":[4,8]}})",
                      8),
             "duplicate key 'a'");
  expect_bad("duplicate_field", raw_file(R"({"a":{"dtype":"F32","dtype":"F16","shape":[1],"data_offsets":[0,4]}})", 4),
             "duplicate key 'dtype'");
  expect_bad("metadata_not_string", raw_file(R"({"__metadata__":{"k":3}})", 0), "not a string");
  expect_bad("metadata_not_object", raw_file(R"({"__metadata__":"k"})", 0), "__metadata__");
  expect_bad("unknown_field", raw_file(R"({"a":{"dtype":"F32","shape":[2],"data_offsets":[0,8],"x":1}})", 8),
             "unknown field");
}

TEST(Safetensors, TruncationsAndCorruptionNeverCrash) {
  const std::string p = tmp_path("good.safetensors");
  std::vector<float> a(10, 2.0f);
  std::vector<double> b(3, -1.0);
  safetensors_write(p, {{"a", "F32", {2, 5}, a.data(), 40}, {"b", "F64", {3}, b.data(), 24}}, {{"m", "x"}});
  const std::string good = read_bytes(p);
  // Every proper prefix is rejected (either the header or the buffer size no longer matches).
  for (size_t len = 0; len < good.size(); ++len) {
    const std::string q = tmp_path("trunc.safetensors");
    write_bytes(q, good.substr(0, len));
    EXPECT_THROW(SafetensorsFile{q}, Error) << "prefix of length " << len << " was accepted";
  }
  // Random byte corruption inside the size field + header: must succeed or throw jwm::Error, never crash.
  uint64_t n;
  std::memcpy(&n, good.data(), 8);
  std::mt19937 rng(7);
  int rejected = 0;
  for (int it = 0; it < 400; ++it) {
    std::string bad = good;
    const int flips = 1 + int(rng() % 3);
    for (int k = 0; k < flips; ++k) bad[rng() % (8 + n)] = char(rng() & 0xff);
    const std::string q = tmp_path("corrupt.safetensors");
    write_bytes(q, bad);
    try {
      SafetensorsFile f(q);
      for (const auto& t : f.tensors()) ASSERT_LE(t.offset + t.nbytes, int64_t(good.size() - 8 - n));
    } catch (const Error&) {
      ++rejected;
    }
  }
  EXPECT_GT(rejected, 200);  // most corruptions break the JSON or the offsets
}

// Interop: tests/golden/layers.safetensors is written by tests/reference/gen_golden.py with Python's
// struct+json (not this writer). The values are checked against closed forms computed here.
TEST(Safetensors, ReadsFilesWrittenByPython) {
  const std::string p = std::string(JWM_SOURCE_DIR) + "/tests/golden/layers.safetensors";
  ASSERT_TRUE(fs::exists(p)) << p << " missing: run /usr/bin/python3 tests/reference/gen_golden.py";
  SafetensorsFile f(p);
  EXPECT_NE(f.metadata().count("dims"), 0u);

  // linear: y = x wᵀ + b, x (5, 7), w (6, 7), b (6).
  std::vector<double> x(35), w(42), b(6), y(30);
  f.read_f64("linear.x", x.data(), {5, 7});
  f.read_f64("linear.w", w.data(), {6, 7});
  f.read_f64("linear.b", b.data(), {6});
  f.read_f64("linear.y", y.data(), {5, 6});
  for (int m = 0; m < 5; ++m)
    for (int o = 0; o < 6; ++o) {
      double s = b[o];
      for (int i = 0; i < 7; ++i) s += x[m * 7 + i] * w[o * 7 + i];
      EXPECT_NEAR(y[m * 6 + o], s, 1e-12);
    }
  // gelu: y = x Φ(x) (exact erf).
  std::vector<double> gx(50), gy(50);
  f.read_f64("gelu.x", gx.data(), {50});
  f.read_f64("gelu.y", gy.data(), {50});
  for (int i = 0; i < 50; ++i) EXPECT_NEAR(gy[i], 0.5 * gx[i] * (1 + std::erf(gx[i] / std::sqrt(2.0))), 1e-14);

  // Every dtype torch writes, of the same values: exactly representable ones compare exactly.
  std::vector<double> ref(8);
  f.read_f64("interop.f64", ref.data(), {2, 4});
  for (const char* name : {"interop.f32", "interop.f16", "interop.bf16"}) {
    std::vector<float> v(8);
    f.read_f32(name, v.data(), {2, 4});
    for (int i = 0; i < 8; ++i) EXPECT_EQ(double(v[i]), ref[i]) << name << "[" << i << "]";
  }
  EXPECT_EQ(f.find("interop.f16")->dtype, "F16");
  EXPECT_EQ(f.find("interop.bf16")->dtype, "BF16");
  const StTensor* ti = f.find("interop.i64");
  ASSERT_NE(ti, nullptr);
  ASSERT_EQ(ti->shape, (std::vector<int64_t>{3}));
  int64_t iv[3];
  std::memcpy(iv, f.data(*ti), 24);
  EXPECT_EQ(iv[0], -3);
  EXPECT_EQ(iv[1], 0);
  EXPECT_EQ(iv[2], int64_t(1) << 40);
}

// The predictor golden files (also Python-written) open cleanly and are self-consistent: every parameter
// has a gradient of the same shape, and the inputs/outputs have the shapes their config implies.
TEST(Safetensors, PredictorGoldenFilesAreConsistent) {
  for (const char* v : {"adaln", "adaln_zero", "feature_sincos", "feature_rope", "sequence_rope"}) {
    const std::string p = std::string(JWM_SOURCE_DIR) + "/tests/golden/predictor_" + v + ".safetensors";
    SafetensorsFile f(p);
    ASSERT_EQ(f.metadata().at("variant"), v);
    const int64_t B = std::stoll(f.metadata().at("B")), T = std::stoll(f.metadata().at("T"));
    ASSERT_NE(f.metadata().at("config").find("\"variant\": \"" + std::string(v) + "\""), std::string::npos);
    const StTensor* z = f.find("input.z");
    ASSERT_NE(z, nullptr) << p;
    ASSERT_EQ(z->shape.size(), 4u);
    EXPECT_EQ(z->shape[0], B);
    EXPECT_EQ(z->shape[1], T);
    ASSERT_NE(f.find("output.vis"), nullptr) << p;
    EXPECT_EQ(f.find("output.vis")->shape, z->shape);
    EXPECT_EQ(f.find("grad_input.z")->shape, z->shape);
    EXPECT_EQ(f.find("output.loss")->shape, (std::vector<int64_t>{1}));
    int params = 0;
    for (const auto& t : f.tensors()) {
      if (t.name.find('.') == std::string::npos || t.name.rfind("input.", 0) == 0 ||
          t.name.rfind("output.", 0) == 0 || t.name.rfind("grad", 0) == 0)
        continue;
      ++params;
      const StTensor* g = f.find("grad." + t.name);
      ASSERT_NE(g, nullptr) << p << ": no grad." << t.name;
      EXPECT_EQ(g->shape, t.shape) << t.name;
    }
    EXPECT_GT(params, 20) << p;
  }
}
