// test_convert_official.cpp — tools/convert_official.py end to end. The PyTorch reference writes checkpoints in the
// official JEPA-WMs layout with random weights plus its own outputs (tests/reference/official_checkpoint.py); the
// converter turns them into what the C++ side loads, and the C++ predictor must reproduce the reference (teacher
// forcing, and a window-2 autoregressive unroll feeding back predicted per-token proprio) to 1e-5 relative.
// Broken checkpoints and bad options give one error line naming the key/file and leave no output behind.
// Python with torch is a hard dependency: if it is missing the tests fail, they do not skip.
#include <gtest/gtest.h>
#include <stdlib.h>

#include <algorithm>
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <nlohmann/json.hpp>
#include <sstream>

#include "data/checkpoint.h"
#include "model/predictor.h"
#include "tests/model/golden_util.h"

using namespace jwm;
using namespace jwm::test;
namespace fs = std::filesystem;

namespace {

const char* kPython = "/usr/bin/python3";  // Debian's python3-torch (docs: tests/reference/README.md)

std::string source_dir() {
  const char* s = std::getenv("JWM_SOURCE_DIR");
  return s ? s : JWM_SOURCE_DIR;
}

struct Cmd {
  int status = -1;
  std::string out, err;
};

std::string slurp(const std::string& path) {
  std::ifstream f(path);
  std::stringstream ss;
  ss << f.rdbuf();
  return ss.str();
}

// Runs `args` (already shell-quoted where needed) in `cwd`, capturing stdout and stderr.
Cmd run(const std::string& cwd, const std::string& args) {
  const std::string o = cwd + "/.cmd.out", e = cwd + "/.cmd.err";
  const std::string line = "cd '" + cwd + "' && " + args + " > '" + o + "' 2> '" + e + "'";
  Cmd c;
  const int rc = std::system(line.c_str());
  c.status = WIFEXITED(rc) ? WEXITSTATUS(rc) : -1;
  c.out = slurp(o), c.err = slurp(e);
  return c;
}

std::string converter() { return std::string(kPython) + " '" + source_dir() + "/tools/convert_official.py'"; }

// One temp directory with the reference's checkpoints for the whole suite.
class ConvertOfficial : public ::testing::Test {
 protected:
  static void SetUpTestSuite() {
    char tmpl[] = "/tmp/jwm_convert_official.XXXXXX";
    ASSERT_NE(mkdtemp(tmpl), nullptr);
    dir_ = tmpl;
    const Cmd c = run(dir_, std::string(kPython) + " '" + source_dir() + "/tests/reference/official_checkpoint.py' --out .");
    ready_ = c.status == 0;
    setup_error_ = "tests/reference/official_checkpoint.py failed (status " + std::to_string(c.status) +
                   "; needs /usr/bin/python3 with torch: bash scripts/install-deps.sh): " + c.err;
  }
  static void TearDownTestSuite() { fs::remove_all(dir_); }
  void SetUp() override { ASSERT_TRUE(ready_) << setup_error_; }

  // Converts `ckpt` with `flags` into `out` (relative to the temp dir); expects success.
  static std::string convert_ok(const std::string& ckpt, const std::string& out, const std::string& flags) {
    const Cmd c = run(dir_, converter() + " --checkpoint " + ckpt + " --out " + out + " " + flags);
    EXPECT_EQ(c.status, 0) << c.err;
    EXPECT_EQ(c.err, "");
    return dir_ + "/" + out;
  }

  static inline std::string dir_, setup_error_;
  static inline bool ready_ = false;
};

std::vector<float> to_f32(const std::vector<double>& v) { return std::vector<float>(v.begin(), v.end()); }

// Every parameter equals the reference's `param.<name>` bit for bit (float32 in the official file, float32 out).
void expect_params_equal(const PredictorWeights<float>& w, const SafetensorsFile& ex) {
  for (const auto& e : w.table.entries) {
    const auto ref = golden_read(ex, "param." + e.name);
    ASSERT_EQ(int64_t(ref.size()), e.numel) << e.name;
    int64_t diff = 0;
    for (int64_t i = 0; i < e.numel; ++i) diff += w.params[std::size_t(e.offset + i)] != float(ref[std::size_t(i)]);
    EXPECT_EQ(diff, 0) << e.name << ": " << diff << " values differ from the reference's";
  }
}

}  // namespace

TEST_F(ConvertOfficial, ConvertedCheckpointReproducesTheReference) {
  const std::string out =
      convert_ok("jepa-latest.pth.tar", "ck", "--env wall --official-config train.yaml --encoder-identity encoder.json");
  SafetensorsFile ex(dir_ + "/expected.safetensors");
  // the converter wrote checksums.json (verified, every model file listed): read with the default Unverified::refuse
  EXPECT_TRUE(checkpoint_checksums_verify(out));
  const ModelCheckpoint ck = model_checkpoint_read(out);  // all of data/checkpoint.h's cross-checks
  const PredictorWeights<float>& w = ck.w;
  const PredictorConfig& c = w.cfg;
  // Dimensions inferred from the shapes plus the official config's heads, grid and window.
  EXPECT_EQ(c.variant, "adaln");
  EXPECT_EQ(c.encoder_dim, 20);
  EXPECT_EQ(c.embed_dim, 24);
  EXPECT_EQ(c.D, 28);
  EXPECT_EQ(c.depth, 2);
  EXPECT_EQ(c.heads, 2);
  EXPECT_EQ(c.F, 112);
  EXPECT_EQ(c.grid_h, 3);
  EXPECT_EQ(c.grid_w, 3);
  EXPECT_EQ(c.frames, 3);
  EXPECT_EQ(c.action_dim, 10);
  EXPECT_EQ(c.proprio, ProprioMode::feature);
  EXPECT_EQ(c.proprio_dim, 2);
  EXPECT_EQ(c.proprio_embed_dim, 4);
  expect_params_equal(w, ex);
  // model.json: frameskip A / A_env = 10 / 2, window, the official epoch and AdamW step count, the encoder given.
  EXPECT_EQ(ck.meta.frameskip, 5);
  EXPECT_EQ(ck.meta.train_frames, 3);
  EXPECT_EQ(ck.meta.epoch, 7);
  EXPECT_EQ(ck.meta.step, 12);
  EXPECT_EQ(ck.meta.encoder.name, "test_tiny");
  EXPECT_EQ(ck.meta.run_config.at("converted_from").at("file"), "jepa-latest.pth.tar");
  // The official Wall statistics (environments.md §0).
  const NormStats& s = ck.meta.stats;
  EXPECT_EQ(s.action_mean, (std::vector<float>{-0.005565f, 0.013198f}));
  EXPECT_EQ(s.action_std, (std::vector<float>{0.752333f, 0.746690f}));
  EXPECT_EQ(s.proprio_mean, (std::vector<float>{31.89451f, 31.81402f}));
  EXPECT_EQ(s.proprio_std, (std::vector<float>{17.66352f, 17.27517f}));

  MatmulCtx mm(Precision::fp32);
  const int64_t N = c.N, E = c.encoder_dim, A = c.action_dim, Qe = c.proprio_embed_dim;
  {  // Teacher forcing: one forward over the whole window, raw proprio.
    const auto shape = golden_shape(ex, "tf.z");  // (B, T, N, E)
    const int64_t B = shape[0], T = shape[1];
    const auto z = to_f32(golden_read(ex, "tf.z")), a = to_f32(golden_read(ex, "tf.a")), q = to_f32(golden_read(ex, "tf.q"));
    auto acts = predictor_acts_make<float>(c, B, T, false);
    predictor_forward(mm, acts, w, z.data(), a.data(), q.data(), B, T);
    const double ev = golden_expect_close("teacher forcing vis", acts.vis, golden_read(ex, "tf.vis"), 1e-5);
    const double ep = golden_expect_close("teacher forcing prop", acts.prop, golden_read(ex, "tf.prop"), 1e-5);
    std::printf("teacher forcing (B=%ld, T=%ld): relative L2 error vis %.2e, prop %.2e\n", long(B), long(T), ev, ep);
  }
  {  // Autoregressive unroll, window WP = 2 (the reference's EncPredWM.unroll, predict_proprio): each step runs the
     // predictor on the last ≤ 2 frames and appends its last output frame, visual tokens and per-token proprio
     // embedding as predicted (so from step 1 on the proprio input is not one embedding tiled over tokens).
    const auto ushape = golden_shape(ex, "unroll.vis");  // (S, H, N, E)
    const int64_t S = ushape[0], H = ushape[1], WP = 2;
    const auto z0 = to_f32(golden_read(ex, "unroll.z0")), q0 = to_f32(golden_read(ex, "unroll.q0"));
    const auto ua = to_f32(golden_read(ex, "unroll.a"));  // (S, H, A)
    std::vector<float> zs(std::size_t(S * (H + 1) * N * E)), qs(std::size_t(S * (H + 1) * N * Qe));  // (S, H+1, N, ·)
    std::vector<float> qe0(std::size_t(S * N * Qe));
    predictor_encode_proprio(mm, qe0.data(), w, q0.data(), S);  // (S, 1, N, Qe): the context's proprio, tiled
    for (int64_t b = 0; b < S; ++b) {
      std::copy_n(z0.data() + b * N * E, N * E, zs.data() + b * (H + 1) * N * E);
      std::copy_n(qe0.data() + b * N * Qe, N * Qe, qs.data() + b * (H + 1) * N * Qe);
    }
    std::vector<float> uvis(std::size_t(S * H * N * E)), uprop(std::size_t(S * H * N * Qe));  // (S, H, N, ·)
    std::vector<float> zw(std::size_t(S * WP * N * E)), qw(std::size_t(S * WP * N * Qe)), aw(std::size_t(S * WP * A));
    auto acts = predictor_acts_make<float>(c, S, WP, false);
    for (int64_t h = 0; h < H; ++h) {
      const int64_t lo = std::max<int64_t>(0, h + 1 - WP), L = h + 1 - lo;  // window: frames lo..h
      for (int64_t b = 0; b < S; ++b) {
        std::copy_n(zs.data() + (b * (H + 1) + lo) * N * E, L * N * E, zw.data() + b * L * N * E);
        std::copy_n(qs.data() + (b * (H + 1) + lo) * N * Qe, L * N * Qe, qw.data() + b * L * N * Qe);
        std::copy_n(ua.data() + (b * H + lo) * A, L * A, aw.data() + b * L * A);
      }
      predictor_forward_qe(mm, acts, w, zw.data(), aw.data(), qw.data(), S, L);
      for (int64_t b = 0; b < S; ++b) {
        const float* v = acts.vis + (b * L + L - 1) * N * E;  // last output frame predicts frame h+1
        const float* p = acts.prop + (b * L + L - 1) * N * Qe;
        std::copy_n(v, N * E, zs.data() + (b * (H + 1) + h + 1) * N * E);
        std::copy_n(p, N * Qe, qs.data() + (b * (H + 1) + h + 1) * N * Qe);
        std::copy_n(v, N * E, uvis.data() + (b * H + h) * N * E);
        std::copy_n(p, N * Qe, uprop.data() + (b * H + h) * N * Qe);
      }
    }
    const double ev = golden_expect_close("unroll vis", uvis.data(), golden_read(ex, "unroll.vis"), 1e-5);
    const double ep = golden_expect_close("unroll prop", uprop.data(), golden_read(ex, "unroll.prop"), 1e-5);
    std::printf("unroll (S=%ld, H=%ld, window 2): relative L2 error vis %.2e, prop %.2e\n", long(S), long(H), ev, ep);
  }
}

TEST_F(ConvertOfficial, OtherOfficialSpellingsGiveTheSameWeights) {
  // Action encoder outside the predictor (Conv1d k=1), legacy `state_encoder`, keys without `module.`, dims by flag.
  const std::string out = convert_ok("jepa-ext.pth.tar", "ck_ext",
                                     "--env wall --heads 2 --grid-size 3 --frames 3 --encoder-identity encoder.json");
  SafetensorsFile ex(dir_ + "/expected.safetensors");
  const ModelCheckpoint ck = model_checkpoint_read(out);
  expect_params_equal(ck.w, ex);
  EXPECT_EQ(ck.meta.step, 0) << "this layout has no optimizer state";
}

TEST_F(ConvertOfficial, BadInputIsOneLineNamingTheKeyAndLeavesNothing) {
  struct Case {
    std::string ckpt, flags, expect1, expect2;
  };
  const std::string good = "--env wall --official-config train.yaml --encoder-identity encoder.json";
  const std::vector<Case> cases = {
      {"bad_missing.pth.tar", good, "bad_missing.pth.tar", "predictor_blocks.1.mlp.fc2.weight"},
      {"bad_shape.pth.tar", good, "module.predictor_blocks.0.attn.qkv.weight", "expected [84, 28]"},
      {"bad_extra.pth.tar", good, "module.pos_embed", "not part of"},
      {"bad_nan.pth.tar", good, "module.predictor_norm.bias", "non-finite"},
      {"bad_nopredictor.pth.tar", good, "bad_nopredictor.pth.tar", "no key 'predictor'"},
      {"bad_proprio_mlp.pth.tar", good, "module.mlp.0.weight", "not supported"},
      {"bad_text.pth.tar", good, "bad_text.pth.tar", "not a zip-format"},
      {"bad_code.pth.tar", good, "bad_code.pth.tar", "'posix.system' is not allowed"},
      {"no_such.pth.tar", good, "no_such.pth.tar", "not found"},
      {"jepa-latest.pth.tar", "--env wall --encoder-identity encoder.json", "--heads --grid-size --frames", "not given"},
      {"jepa-latest.pth.tar", good + " --heads 4", "--heads 4", "train.yaml"},
      {"jepa-latest.pth.tar", "--env pointmaze --official-config train.yaml --encoder-identity encoder.json", "Q = 2",
       "4 proprio dims"},
      {"jepa-latest.pth.tar", "--env droid --official-config train.yaml --encoder-identity encoder.json", "A = 10",
       "not a multiple of the 7 action dims"},
      {"jepa-latest.pth.tar", "--official-config train.yaml --encoder-identity encoder.json", "--env", "--norm-stats"},
      {"jepa-latest.pth.tar", "--env wall --official-config nope.yaml --encoder-identity encoder.json", "nope.yaml",
       "not found"},
      {"jepa-latest.pth.tar", "--env wall --official-config train.yaml", "--encoder-weights", "not given"},
      {"jepa-latest.pth.tar", "--env wall --official-config train.yaml --encoder-weights train.yaml",
       "--encoder dinov2_vits14", "16x16 tokens x 384 but the checkpoint's predictor takes 3x3 x 20"},
      // Issue 21 class 8: the converter reads only what is there and copies only what it validated.
      // A storage record half as long as its pickle declares (torch's reader copied heap memory past its end).
      {"bad_short.pth.tar", good, "storage record 'data/3' holds 56 bytes", "declares 28 elements (112 bytes)"},
      // 393 kB inflating to 256 MiB: refused from the zip's directory, before anything is inflated.
      {"bad_bomb.pth.tar", good, "inflate to 268562461 bytes", "zip bomb"},
      {"bad_epoch_huge.pth.tar", good, "key 'epoch' = 1e+30", "expected an integer 0..10^6"},
      {"bad_epoch_2p63.pth.tar", good, "key 'epoch' = 9223372036854775808", "expected an integer 0..10^6"},
      {"bad_epoch_true.pth.tar", good, "key 'epoch' = True", "expected an integer 0..10^6"},
      {"jepa-latest.pth.tar", "--norm-stats ns_nan.json --official-config train.yaml --encoder-identity encoder.json",
       "ns_nan.json", "holds NaN"},
      {"jepa-latest.pth.tar", "--norm-stats ns_string.json --official-config train.yaml --encoder-identity encoder.json",
       "ns_string.json: key 'action_mean'", "expected a list of finite numbers"},
      {"jepa-latest.pth.tar", "--env wall --official-config train.yaml --encoder-identity enc_nan.json", "enc_nan.json",
       "holds NaN"},
      // 10 levels of 10 aliases: 10^10 values once json.dumps expands them into model.json (was a MemoryError)
      {"jepa-latest.pth.tar", "--env wall --official-config bomb.yaml --encoder-identity encoder.json", "bomb.yaml",
       "expands to more than 100000 values"},
  };
  int i = 0;
  for (const auto& k : cases) {
    const std::string out = "bad_out_" + std::to_string(i++);
    const Cmd c = run(dir_, converter() + " --checkpoint " + k.ckpt + " --out " + out + " " + k.flags);
    EXPECT_EQ(c.status, 1) << k.ckpt << " " << k.flags;
    EXPECT_EQ(std::count(c.err.begin(), c.err.end(), '\n'), 1) << "expected one error line: " << c.err;
    EXPECT_EQ(c.err.rfind("convert_official: error: ", 0), 0u) << c.err;
    EXPECT_NE(c.err.find(k.expect1), std::string::npos) << "error lacks '" << k.expect1 << "': " << c.err;
    EXPECT_NE(c.err.find(k.expect2), std::string::npos) << "error lacks '" << k.expect2 << "': " << c.err;
    for (const auto& e : fs::directory_iterator(dir_))
      EXPECT_NE(e.path().filename().string().rfind(out, 0), 0u) << k.ckpt << " left " << e.path();
  }
  EXPECT_FALSE(fs::exists(dir_ + "/code_ran")) << "loading bad_code.pth.tar executed pickled code";

  // Outputs that cannot be written: a dangling symlink (rename() refused to replace it: a traceback) and a
  // directory nobody can create entries in, not even root (/proc): one line each, nothing left behind.
  fs::create_symlink("/nonexistent/jwm_convert_target", dir_ + "/dangling");
  for (const auto& [out, expect] : std::vector<std::pair<std::string, std::string>>{
           {"dangling", "dangling: already exists (a dangling symlink)"},
           {"/proc/jwm_convert_test", "/proc/jwm_convert_test: "}}) {
    const Cmd c = run(dir_, converter() + " --checkpoint jepa-latest.pth.tar --out " + out + " " + good);
    EXPECT_EQ(c.status, 1) << out;
    EXPECT_EQ(std::count(c.err.begin(), c.err.end(), '\n'), 1) << "expected one error line: " << c.err;
    EXPECT_EQ(c.err.rfind("convert_official: error: " + expect, 0), 0u) << c.err;
  }
  EXPECT_TRUE(fs::is_symlink(dir_ + "/dangling"));
  for (const auto& e : fs::directory_iterator(dir_))
    EXPECT_EQ(e.path().filename().string().find(".partial"), std::string::npos) << "left " << e.path();

  // An existing output is never overwritten.
  fs::create_directory(dir_ + "/taken");
  std::ofstream(dir_ + "/taken/keep") << "x";
  const Cmd c = run(dir_, converter() + " --checkpoint jepa-latest.pth.tar --out taken " + good);
  EXPECT_EQ(c.status, 1);
  EXPECT_NE(c.err.find("already exists"), std::string::npos) << c.err;
  EXPECT_EQ(slurp(dir_ + "/taken/keep"), "x");
  EXPECT_FALSE(fs::exists(dir_ + "/taken/model.safetensors"));
}
