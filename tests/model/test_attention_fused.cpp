// test_attention_fused.cpp — the fused attention (model/attention_fused.h) against the reference attention of
// model/layers.h (the oracle), forward and backward, fp64 and fp32, odd sizes; the block with either attention
// for every conditioning layout of the predictor; frame causality, determinism and the training memory.
#include <omp.h>

#include <cmath>
#include <cstring>
#include <string>

#include "model/attention_fused.h"
#include "model/block.h"
#include "model/layers.h"
#include "model/matmul.h"
#include "model/predictor.h"
#include "tests/model/fd_util.h"

using namespace jwm;
using namespace jwm::test;

namespace {

struct Shape {
  int64_t B, H, T, S, Dh;
  bool causal;
};

std::string name_of(const Shape& s) {
  return "B" + std::to_string(s.B) + " H" + std::to_string(s.H) + " T" + std::to_string(s.T) + " S" +
         std::to_string(s.S) + " Dh" + std::to_string(s.Dh) + (s.causal ? " causal" : " full");
}

template <class T>
std::vector<T> cast(const std::vector<double>& v) {
  return std::vector<T>(v.begin(), v.end());
}

// max |a − b| / max |b| (b the oracle)
template <class T>
double rel_err(const std::vector<T>& a, const std::vector<T>& b) {
  double num = 0, den = 0;
  for (std::size_t i = 0; i < a.size(); ++i) {
    num = std::max(num, std::fabs(double(a[i]) - double(b[i])));
    den = std::max(den, std::fabs(double(b[i])));
  }
  return num / std::max(den, 1e-300);
}

struct AttnResult {
  double out, dq, dk, dv;
};

// Runs the oracle and the fused kernel on the same inputs; dq, dk, dv start non-zero (backward accumulates).
template <class T>
AttnResult compare(const Shape& s, double qscale = 1.0) {
  const int64_t L = s.T * s.S, D = s.H * s.Dh, n = s.B * s.H * L * s.Dh;
  const auto q = cast<T>(randn(std::size_t(n), qscale, 1)), k = cast<T>(randn(std::size_t(n), qscale, 2)),
             v = cast<T>(randn(std::size_t(n), 1, 3)), dout = cast<T>(randn(std::size_t(s.B * L * D), 1, 4));
  const auto g0 = cast<T>(randn(std::size_t(n), 1, 5));
  MatmulCtx mm;
  std::vector<T> o_ref(std::size_t(s.B * L * D)), prob(std::size_t(attention_prob_size(s.B, s.H, s.T, s.S, s.causal)));
  std::vector<T> scratch(std::size_t(attention_scratch_size(s.H, s.causal ? s.T : 1, s.causal ? s.S : L)));
  attention_forward(mm, o_ref.data(), prob.data(), q.data(), k.data(), v.data(), s.B, s.H, s.T, s.S, s.Dh, s.causal,
                    true);
  std::vector<T> dq_ref = g0, dk_ref = g0, dv_ref = g0;
  attention_backward(mm, dq_ref.data(), dk_ref.data(), dv_ref.data(), scratch.data(), dout.data(), prob.data(),
                     q.data(), k.data(), v.data(), s.B, s.H, s.T, s.S, s.Dh, s.causal);

  std::vector<T> o(o_ref.size(), T(7)), lse(std::size_t(attention_fused_stats_size(s.B, s.H, s.T, s.S)));
  attention_fused_forward(mm, o.data(), lse.data(), q.data(), k.data(), v.data(), s.B, s.H, s.T, s.S, s.Dh, s.causal);
  std::vector<T> dq = g0, dk = g0, dv = g0;
  attention_fused_backward(mm, dq.data(), dk.data(), dv.data(), dout.data(), o.data(), lse.data(), q.data(), k.data(),
                           v.data(), s.B, s.H, s.T, s.S, s.Dh, s.causal);
  // lse against its definition, computed here in double
  const int64_t Sf = s.causal ? s.S : L;
  double lse_err = 0;
  for (int64_t bh = 0; bh < s.B * s.H; ++bh)
    for (int64_t i = 0; i < L; ++i) {
      const int64_t nk = s.causal ? (i / Sf + 1) * Sf : L;
      double mx = -1e300;
      std::vector<double> sc(static_cast<std::size_t>(nk));
      for (int64_t j = 0; j < nk; ++j) {
        double a = 0;
        for (int64_t c = 0; c < s.Dh; ++c) a += double(q[(bh * L + i) * s.Dh + c]) * double(k[(bh * L + j) * s.Dh + c]);
        sc[std::size_t(j)] = a / std::sqrt(double(s.Dh));
        mx = std::max(mx, sc[std::size_t(j)]);
      }
      double sum = 0;
      for (double x : sc) sum += std::exp(x - mx);
      lse_err = std::max(lse_err, std::fabs(double(lse[bh * L + i]) - (mx + std::log(sum))));
    }
  const double lse_tol = std::is_same_v<T, double> ? 1e-12 : 1e-5;
  EXPECT_LT(lse_err, lse_tol) << name_of(s) << " lse";
  return {rel_err(o, o_ref), rel_err(dq, dq_ref), rel_err(dk, dk_ref), rel_err(dv, dv_ref)};
}

// Odd sizes: tokens per frame below, at and above the 32-row query tile and the 128-key block; Dh not a
// multiple of 16 (25 is the paper's), above 64 (chunked micro-kernels); one frame and many frames; full attention.
const Shape kShapes[] = {
    {2, 3, 1, 7, 5, true},     // one frame, tiny
    {1, 2, 5, 13, 25, true},   // many frames, S < tile
    {2, 2, 3, 33, 25, true},   // S just above the tile; keys not a multiple of 16
    {1, 2, 4, 64, 32, true},   // everything a multiple
    {1, 1, 2, 65, 40, true},   // one cond token + 8x8 patches; Dh 40 → 3 vectors
    {1, 2, 3, 130, 25, true},  // frames crossing the 128-key block
    {1, 1, 8, 9, 17, true},    // many frames
    {2, 2, 1, 19, 64, false},  // full attention (encoders), Dh 64
    {1, 1, 2, 37, 80, false},  // full, Dh 80 → 4 + 1 vectors
    {1, 1, 1, 1, 3, true},     // a single token
};

}  // namespace

TEST(AttentionFused, EqualsReferenceDouble) {
  for (const Shape& s : kShapes) {
    const AttnResult r = compare<double>(s);
    EXPECT_LT(r.out, 1e-10) << name_of(s);
    EXPECT_LT(r.dq, 1e-10) << name_of(s);
    EXPECT_LT(r.dk, 1e-10) << name_of(s);
    EXPECT_LT(r.dv, 1e-10) << name_of(s);
  }
}

TEST(AttentionFused, EqualsReferenceFloat) {
  for (const Shape& s : kShapes) {
    const AttnResult r = compare<float>(s);
    EXPECT_LT(r.out, 1e-5) << name_of(s);
    EXPECT_LT(r.dq, 1e-5) << name_of(s);
    EXPECT_LT(r.dk, 1e-5) << name_of(s);
    EXPECT_LT(r.dv, 1e-5) << name_of(s);
  }
}

TEST(AttentionFused, Bf16ModeWithinTheBf16Bound) {
  // bf16 mode rounds q, k, v, P (forward) and dO, dS (backward) to bf16 (relative error 2^-9 each) with fp32
  // accumulation; the bound is the one the bf16 predictor tests justify for bf16 inputs (2e-2, test_predictor_paths
  // Bf16CloseToFp32; the PyTorch golden allows 3e-2). It must also be far from fp32 accuracy: it really ran bf16.
  for (const Shape& s : {Shape{2, 4, 4, 64, 25, true}, Shape{1, 2, 3, 33, 17, true}, Shape{1, 2, 1, 70, 64, false}}) {
    const int64_t L = s.T * s.S, D = s.H * s.Dh, n = s.B * s.H * L * s.Dh;
    const auto q = cast<float>(randn(std::size_t(n), 1, 51)), k = cast<float>(randn(std::size_t(n), 1, 52)),
               v = cast<float>(randn(std::size_t(n), 1, 53)), dout = cast<float>(randn(std::size_t(s.B * L * D), 1, 54));
    auto run = [&](Precision p) {
      MatmulCtx mm(p);
      std::vector<float> o(std::size_t(s.B * L * D)), lse(std::size_t(s.B * s.H * L)), g(std::size_t(3 * n), 0.0f);
      attention_fused_forward(mm, o.data(), lse.data(), q.data(), k.data(), v.data(), s.B, s.H, s.T, s.S, s.Dh, s.causal);
      attention_fused_backward(mm, g.data(), g.data() + n, g.data() + 2 * n, dout.data(), o.data(), lse.data(),
                               q.data(), k.data(), v.data(), s.B, s.H, s.T, s.S, s.Dh, s.causal);
      return std::make_pair(o, g);
    };
    const auto f32 = run(Precision::fp32), b16 = run(Precision::bf16);
    const double eo = rel_err(b16.first, f32.first), eg = rel_err(b16.second, f32.second);
    EXPECT_LT(eo, 2e-2) << name_of(s) << " output";
    EXPECT_LT(eg, 2e-2) << name_of(s) << " gradients";
    EXPECT_GT(eo, 1e-4) << name_of(s) << " bf16 output has fp32 accuracy: did it run in bf16?";
    RecordProperty("bf16_rel_out_" + name_of(s), std::to_string(eo));
    RecordProperty("bf16_rel_grad_" + name_of(s), std::to_string(eg));
  }
}

TEST(AttentionFused, LargeScoresStayExact) {
  // scores of magnitude ~100: the online max must carry the softmax (no overflow, no lost rows)
  const Shape s{1, 2, 3, 40, 25, true};
  const AttnResult r = compare<double>(s, 3.0);
  EXPECT_LT(std::max({r.out, r.dq, r.dk, r.dv}), 1e-10);
  const AttnResult f = compare<float>(s, 3.0);
  EXPECT_LT(std::max({f.out, f.dq, f.dk, f.dv}), 1e-4);  // fp32 scores of ~100 carry ~1e-5 absolute error
}

TEST(AttentionFused, FrameCausalAndNeverReadsLaterFrames) {
  // earlier frames' outputs are bit-identical when later frames' keys and values change
  const int64_t B = 1, H = 2, T = 3, S = 21, Dh = 25, L = T * S, D = H * Dh, n = B * H * L * Dh;
  auto q = cast<float>(randn(std::size_t(n), 1, 21)), k = cast<float>(randn(std::size_t(n), 1, 22)),
       v = cast<float>(randn(std::size_t(n), 1, 23));
  MatmulCtx mm;
  std::vector<float> o1(std::size_t(B * L * D)), o2(o1.size());
  attention_fused_forward(mm, o1.data(), (float*)nullptr, q.data(), k.data(), v.data(), B, H, T, S, Dh, true);
  for (int64_t h = 0; h < H; ++h)
    for (int64_t l = 2 * S; l < L; ++l)
      for (int64_t c = 0; c < Dh; ++c) k[(h * L + l) * Dh + c] += 1.0f, v[(h * L + l) * Dh + c] -= 2.0f;
  attention_fused_forward(mm, o2.data(), (float*)nullptr, q.data(), k.data(), v.data(), B, H, T, S, Dh, true);
  for (int64_t l = 0; l < 2 * S; ++l)
    for (int64_t c = 0; c < D; ++c) ASSERT_EQ(o1[l * D + c], o2[l * D + c]) << "frame " << l / S << " saw frame 2";
  double change = 0;
  for (int64_t l = 2 * S; l < L; ++l) change += std::fabs(o1[l * D] - o2[l * D]);
  EXPECT_GT(change, 1e-3);
}

TEST(AttentionFused, SameBitsForAnyThreadCount) {
  const Shape s{3, 3, 3, 50, 25, true};
  const int64_t L = s.T * s.S, D = s.H * s.Dh, n = s.B * s.H * L * s.Dh;
  const auto q = cast<float>(randn(std::size_t(n), 1, 31)), k = cast<float>(randn(std::size_t(n), 1, 32)),
             v = cast<float>(randn(std::size_t(n), 1, 33)), dout = cast<float>(randn(std::size_t(s.B * L * D), 1, 34));
  auto run = [&](int threads) {
    const int saved = omp_get_max_threads();
    omp_set_num_threads(threads);
    MatmulCtx mm;
    std::vector<float> o(std::size_t(s.B * L * D)), lse(std::size_t(attention_fused_stats_size(s.B, s.H, s.T, s.S)));
    std::vector<float> g(std::size_t(3 * n), 0.0f);
    attention_fused_forward(mm, o.data(), lse.data(), q.data(), k.data(), v.data(), s.B, s.H, s.T, s.S, s.Dh, true);
    attention_fused_backward(mm, g.data(), g.data() + n, g.data() + 2 * n, dout.data(), o.data(), lse.data(), q.data(),
                             k.data(), v.data(), s.B, s.H, s.T, s.S, s.Dh, true);
    omp_set_num_threads(saved);
    o.insert(o.end(), g.begin(), g.end());
    return o;
  };
  const auto a = run(1), b = run(2), c = run(3);
  ASSERT_EQ(std::memcmp(a.data(), b.data(), a.size() * sizeof(float)), 0);
  ASSERT_EQ(std::memcmp(a.data(), c.data(), a.size() * sizeof(float)), 0);
}

TEST(AttentionFused, CountsTheOraclesFlops) {
  const Shape s{2, 3, 4, 20, 25, true};
  const int64_t L = s.T * s.S, D = s.H * s.Dh, n = s.B * s.H * L * s.Dh;
  std::vector<float> q(std::size_t(n), 0.1f), o(std::size_t(s.B * L * D)), lse(std::size_t(s.B * s.H * L)),
      prob(std::size_t(attention_prob_size(s.B, s.H, s.T, s.S, true))), g(std::size_t(n), 0.0f),
      scratch(std::size_t(attention_scratch_size(s.H, s.T, s.S)));
  MatmulCtx ref, fused;
  attention_forward(ref, o.data(), prob.data(), q.data(), q.data(), q.data(), s.B, s.H, s.T, s.S, s.Dh, true, true);
  attention_fused_forward(fused, o.data(), lse.data(), q.data(), q.data(), q.data(), s.B, s.H, s.T, s.S, s.Dh, true);
  EXPECT_DOUBLE_EQ(fused.stats.flops, ref.stats.flops);
  attention_backward(ref, g.data(), g.data(), g.data(), scratch.data(), o.data(), prob.data(), q.data(), q.data(),
                     q.data(), s.B, s.H, s.T, s.S, s.Dh, true);
  attention_fused_backward(fused, g.data(), g.data(), g.data(), o.data(), o.data(), lse.data(), q.data(), q.data(),
                           q.data(), s.B, s.H, s.T, s.S, s.Dh, true);
  EXPECT_DOUBLE_EQ(fused.stats.flops, ref.stats.flops);
}

// ---- the block with the fused attention (default) equals the block with the reference attention, for the
// token layouts of every predictor variant (C conditioning tokens, RoPE or not, AdaLN or plain), train and infer.

namespace {

struct BlockCase {
  const char* what;
  bool adaln, rope;
  int64_t C;
};

template <class T>
struct BlockRun {
  std::vector<T> x, dx, dmod, grads;
};

template <class T>
BlockRun<T> run_block(const BlockCase& bc, bool reference) {
  BlockDims d{2, 3, bc.C + 6, 50, 2, 24, 1e-6, true, bc.rope, bc.C, 2, 3};  // Dh = 25, S = C + 2·3
  const int64_t L = d.T * d.S, M = d.B * L, D = d.D, F = d.F, BT = d.B * d.T;
  const int64_t sizes[12] = {D, D, 3 * D * D, 3 * D, D * D, D, D, D, F * D, F, D * F, D};
  std::vector<std::vector<T>> ps, gs;
  for (int i = 0; i < 12; ++i) {
    auto v = cast<T>(randn(std::size_t(sizes[i]), i == 0 || i == 6 ? 0.1 : 0.2, uint64_t(100 + i)));
    if (i == 0 || i == 6)
      for (auto& x : v) x += T(1);
    ps.push_back(v);
    gs.emplace_back(v.size(), T(0));
  }
  auto point = [](std::vector<std::vector<T>>& s) {
    BlockParams<T> p{};
    T** f[12] = {&p.norm1_w, &p.norm1_b, &p.qkv_w, &p.qkv_b, &p.proj_w, &p.proj_b,
                 &p.norm2_w, &p.norm2_b, &p.fc1_w, &p.fc1_b, &p.fc2_w, &p.fc2_b};
    for (int i = 0; i < 12; ++i) *f[i] = s[std::size_t(i)].data();
    return p;
  };
  const auto p = point(ps), g = point(gs);
  const auto mod = cast<T>(randn(std::size_t(BT * 6 * D), 0.3, 40));
  std::vector<std::vector<T>> keep;
  keep.reserve(64);
  auto buf = [&](int64_t n) {
    keep.emplace_back(std::size_t(n), T(0));
    return keep.back().data();
  };
  BlockCache<T> c{};
  c.x_in = buf(M * D), c.mean1 = buf(M), c.rstd1 = buf(M), c.ln1 = buf(M * D), c.h1 = bc.adaln ? buf(M * D) : c.ln1;
  c.qkv = buf(M * 3 * D), c.q = buf(M * D), c.k = buf(M * D), c.v = buf(M * D);
  c.prob = buf(attention_prob_size(d.B, d.H, d.T, d.S, true)), c.ao = buf(M * D), c.po = buf(M * D), c.xa = buf(M * D);
  c.mean2 = buf(M), c.rstd2 = buf(M), c.ln2 = buf(M * D), c.h2 = bc.adaln ? buf(M * D) : c.ln2, c.f1 = buf(M * F);
  c.g1 = buf(M * F), c.f2 = buf(M * D);
  BlockGradScratch<T> s{};
  s.dh = buf(M * D), s.dpo = buf(M * D), s.dq = buf(M * D), s.dk = buf(M * D), s.dv = buf(M * D), s.dqkv = buf(M * 3 * D);
  s.dg = buf(M * F), s.df = buf(M * F), s.attn = buf(attention_scratch_size(d.H, d.T, d.S));
  MatmulCtx mm;
  mm.attention_reference = reference;
  const T* m = bc.adaln ? mod.data() : nullptr;
  BlockRun<T> r;
  // inference forward first (no caches), then the training forward on the same input
  auto x_inf = cast<T>(randn(std::size_t(M * D), 1, 41));
  block_forward(mm, c, x_inf.data(), p, m, (const T*)nullptr, (const T*)nullptr, d, false);
  r.x = cast<T>(randn(std::size_t(M * D), 1, 41));
  block_forward(mm, c, r.x.data(), p, m, (const T*)nullptr, (const T*)nullptr, d, true);
  for (std::size_t i = 0; i < x_inf.size(); ++i) EXPECT_EQ(x_inf[i], r.x[i]) << "inference != training forward";
  r.dx = cast<T>(randn(std::size_t(M * D), 1, 42));
  r.dmod.assign(mod.size(), T(0));
  block_backward(mm, r.dx.data(), r.dmod.data(), g, s, c, p, m, d);
  for (auto& v : gs) r.grads.insert(r.grads.end(), v.begin(), v.end());
  return r;
}

const BlockCase kBlockCases[] = {
    {"adaln / adaln_zero (rope, proprio feature: C = 0)", true, true, 0},
    {"adaln_zero with proprio token (C = 1)", true, true, 1},
    {"feature_sincos (no rope, C = 0)", false, false, 0},
    {"feature_rope (C = 0)", false, true, 0},
    {"sequence_rope with proprio token (C = 2)", false, true, 2},
};

template <class T>
void block_matches(double tol) {
  for (const BlockCase& bc : kBlockCases) {
    const auto ref = run_block<T>(bc, true), fused = run_block<T>(bc, false);
    EXPECT_LT(rel_err(fused.x, ref.x), tol) << bc.what << " output";
    EXPECT_LT(rel_err(fused.dx, ref.dx), tol) << bc.what << " dx";
    EXPECT_LT(rel_err(fused.grads, ref.grads), tol) << bc.what << " parameter grads";
    if (bc.adaln) {
      EXPECT_LT(rel_err(fused.dmod, ref.dmod), tol) << bc.what << " dmod";
    }
  }
}

}  // namespace

TEST(AttentionFused, BlockEqualsReferenceEveryConditioningDouble) { block_matches<double>(1e-10); }
TEST(AttentionFused, BlockEqualsReferenceEveryConditioningFloat) { block_matches<float>(1e-5); }

TEST(AttentionFused, TrainingActivationsHoldNoProbabilities) {
  PredictorConfig c;  // the paper's Wall shapes
  predictor_config_finalize(c, "test");
  const int64_t B = 8, T = 4, L = T * c.S;
  const auto acts = predictor_acts_make<float>(c, B, T, true, /*allocate=*/false);
  int64_t stats = -1;
  for (const auto& s : acts.slots) {
    EXPECT_EQ(s.name.find("probabilit"), std::string::npos) << s.name;
    if (s.name == "attention row stats") stats = s.floats;
  }
  EXPECT_EQ(stats, c.depth * B * c.heads * L);  // one log-sum-exp per (block, sample, head, token)
  // the whole arena is below what the probabilities alone took (depth · B · H · S² · T(T+1)/2 floats)
  EXPECT_LT(acts.floats, c.depth * attention_prob_size(B, c.heads, T, c.S, true));
}
