// test_layers_grad.cpp — finite-difference checks (double) of every layer's backward.
#include <cstring>

#include "model/block.h"
#include "model/layers.h"
#include "model/matmul.h"
#include "tests/model/fd_util.h"

using namespace jwm;
using namespace jwm::test;

TEST(LayersGrad, Linear) {
  MatmulCtx mm;
  const int64_t M = 5, I = 7, O = 6;
  auto x = randn(M * I, 1, 1), w = randn(O * I, 0.5, 2), b = randn(O, 0.5, 3), r = randn(M * O, 1, 4);
  std::vector<double> y(M * O), dx(M * I, 0), dw(O * I, 0), db(O, 0);
  auto f = [&] {
    linear_forward(mm, y.data(), x.data(), w.data(), b.data(), M, I, O);
    return dot(y.data(), r.data(), y.size());
  };
  f();
  linear_backward(mm, dx.data(), dw.data(), db.data(), r.data(), x.data(), w.data(), M, I, O);
  fd_check("dx", x.data(), x.size(), dx.data(), f);
  fd_check("dw", w.data(), w.size(), dw.data(), f);
  fd_check("db", b.data(), b.size(), db.data(), f);
}

TEST(LayersGrad, BackwardAccumulates) {
  MatmulCtx mm;
  const int64_t M = 3, I = 4, O = 2;
  auto x = randn(M * I, 1, 1), w = randn(O * I, 0.5, 2), r = randn(M * O, 1, 4);
  std::vector<double> dx1(M * I, 0), dw1(O * I, 0), dx2(M * I, 0), dw2(O * I, 0);
  linear_backward(mm, dx1.data(), dw1.data(), (double*)nullptr, r.data(), x.data(), w.data(), M, I, O);
  linear_backward(mm, dx2.data(), dw2.data(), (double*)nullptr, r.data(), x.data(), w.data(), M, I, O);
  linear_backward(mm, dx2.data(), dw2.data(), (double*)nullptr, r.data(), x.data(), w.data(), M, I, O);
  for (std::size_t i = 0; i < dx1.size(); ++i) EXPECT_NEAR(dx2[i], 2 * dx1[i], 1e-12);
  for (std::size_t i = 0; i < dw1.size(); ++i) EXPECT_NEAR(dw2[i], 2 * dw1[i], 1e-12);
}

TEST(LayersGrad, LayerNorm) {
  const int64_t M = 4, C = 9;
  auto x = randn(M * C, 1, 5), w = randn(C, 0.5, 6), b = randn(C, 0.5, 7), r = randn(M * C, 1, 8);
  for (auto& v : w) v += 1;
  std::vector<double> y(M * C), mean(M), rstd(M), dx(M * C, 0), dw(C, 0), db(C, 0);
  auto f = [&] {
    layernorm_forward(y.data(), mean.data(), rstd.data(), x.data(), w.data(), b.data(), M, C, 1e-6);
    return dot(y.data(), r.data(), y.size());
  };
  f();
  layernorm_backward(dx.data(), dw.data(), db.data(), r.data(), x.data(), w.data(), mean.data(), rstd.data(), M, C);
  fd_check("dx", x.data(), x.size(), dx.data(), f);
  fd_check("dw", w.data(), w.size(), dw.data(), f);
  fd_check("db", b.data(), b.size(), db.data(), f);
}

// The fused LayerNorm + AdaLN modulation: 3 frames of 2 rows, modulation rows with stride 5·C (scale and shift
// interleaved with other columns, as in the block's (B·T, 6D) table); the inference form (ln = null) writes the
// same h as the training form.
TEST(LayersGrad, LayerNormModulate) {
  const int64_t F = 3, R = 2, M = F * R, C = 7, ms = 5 * C;
  auto x = randn(M * C, 1, 15), w = randn(C, 0.5, 16), b = randn(C, 0.5, 17), r = randn(M * C, 1, 18);
  auto mod = randn(F * ms, 0.4, 19);
  double* scale = mod.data() + 2 * C;
  double* shift = mod.data() + 4 * C;
  std::vector<double> ln(M * C), h(M * C), h2(M * C), mean(M), rstd(M), dx(M * C, 0), dw(C, 0), db(C, 0);
  std::vector<double> dmod(F * ms, 0);
  auto f = [&] {
    layernorm_modulate_forward(ln.data(), h.data(), mean.data(), rstd.data(), x.data(), w.data(), b.data(), scale,
                               shift, ms, R, M, C, 1e-6);
    return dot(h.data(), r.data(), h.size());
  };
  f();
  layernorm_modulate_forward((double*)nullptr, h2.data(), (double*)nullptr, (double*)nullptr, x.data(), w.data(),
                             b.data(), scale, shift, ms, R, M, C, 1e-6);
  EXPECT_EQ(h, h2);
  layernorm_modulate_backward(dx.data(), dw.data(), db.data(), dmod.data() + 2 * C, dmod.data() + 4 * C, r.data(),
                              x.data(), w.data(), mean.data(), rstd.data(), ln.data(), scale, ms, R, M, C);
  fd_check("dx", x.data(), x.size(), dx.data(), f);
  fd_check("dw", w.data(), w.size(), dw.data(), f);
  fd_check("db", b.data(), b.size(), db.data(), f);
  fd_check("dmod", mod.data(), mod.size(), dmod.data(), f);  // untouched columns: gradient 0 both ways
}

TEST(LayersGrad, GeluSilu) {
  const int64_t n = 50;
  auto x = randn(n, 1.5, 9), r = randn(n, 1, 10);
  std::vector<double> y(n), dx(n, 0);
  auto fg = [&] {
    gelu_forward(y.data(), x.data(), n);
    return dot(y.data(), r.data(), n);
  };
  fg();
  gelu_backward(dx.data(), r.data(), x.data(), n);
  fd_check("gelu dx", x.data(), n, dx.data(), fg);
  std::fill(dx.begin(), dx.end(), 0);
  auto fs = [&] {
    silu_forward(y.data(), x.data(), n);
    return dot(y.data(), r.data(), n);
  };
  fs();
  silu_backward(dx.data(), r.data(), x.data(), n);
  fd_check("silu dx", x.data(), n, dx.data(), fs);
}

static void attention_case(bool causal) {
  MatmulCtx mm;
  const int64_t B = 2, H = 2, T = 3, S = 4, Dh = 5, L = T * S;
  auto q = randn(B * H * L * Dh, 1, 11), k = randn(B * H * L * Dh, 1, 12), v = randn(B * H * L * Dh, 1, 13);
  auto r = randn(B * L * H * Dh, 1, 14);
  std::vector<double> out(B * L * H * Dh), prob(attention_prob_size(B, H, T, S, causal)),
      scratch(attention_scratch_size(H, causal ? T : 1, causal ? S : L));
  std::vector<double> dq(q.size(), 0), dk(k.size(), 0), dv(v.size(), 0);
  auto f = [&] {
    attention_forward(mm, out.data(), prob.data(), q.data(), k.data(), v.data(), B, H, T, S, Dh, causal, true);
    return dot(out.data(), r.data(), out.size());
  };
  f();
  attention_backward(mm, dq.data(), dk.data(), dv.data(), scratch.data(), r.data(), prob.data(), q.data(), k.data(),
                     v.data(), B, H, T, S, Dh, causal);
  fd_check("dq", q.data(), q.size(), dq.data(), f, 60);
  fd_check("dk", k.data(), k.size(), dk.data(), f, 60);
  fd_check("dv", v.data(), v.size(), dv.data(), f, 60);
}
TEST(LayersGrad, AttentionFrameCausal) { attention_case(true); }
TEST(LayersGrad, AttentionFull) { attention_case(false); }

TEST(LayersGrad, AttentionMaskIsFrameCausal) {
  // a frame's outputs must not change when a later frame's keys/values change, and must change for earlier ones
  MatmulCtx mm;
  const int64_t B = 1, H = 2, T = 3, S = 4, Dh = 5, L = T * S, D = H * Dh;
  auto q = randn(B * H * L * Dh, 1, 21), k = randn(B * H * L * Dh, 1, 22), v = randn(B * H * L * Dh, 1, 23);
  std::vector<double> o1(B * L * D), o2(B * L * D), prob(attention_prob_size(B, H, T, S, true));
  attention_forward(mm, o1.data(), prob.data(), q.data(), k.data(), v.data(), B, H, T, S, Dh, true, true);
  for (int64_t h = 0; h < H; ++h)
    for (int64_t l = 2 * S; l < L; ++l) v[(h * L + l) * Dh] += 1.0;  // perturb frame 2 only
  attention_forward(mm, o2.data(), prob.data(), q.data(), k.data(), v.data(), B, H, T, S, Dh, true, true);
  for (int64_t l = 0; l < 2 * S; ++l)
    for (int64_t c = 0; c < D; ++c) EXPECT_EQ(o1[l * D + c], o2[l * D + c]) << "frame " << l / S << " saw frame 2";
  double change = 0;
  for (int64_t l = 2 * S; l < L; ++l) change += std::fabs(o1[l * D] - o2[l * D]);
  EXPECT_GT(change, 1e-3);
}

TEST(LayersGrad, Rope) {
  const int64_t B = 2, H = 2, T = 2, C = 1, GH = 2, GW = 3, Dh = 14, L = T * (C + GH * GW);
  auto x0 = randn(B * H * L * Dh, 1, 15), r = randn(B * H * L * Dh, 1, 16);
  std::vector<double> x = x0, y(x.size()), dx(x.size());
  auto f = [&] {
    y = x;
    rope_forward(y.data(), B, H, T, C, GH, GW, Dh);
    return dot(y.data(), r.data(), y.size());
  };
  dx = r;
  rope_backward(dx.data(), B, H, T, C, GH, GW, Dh);
  fd_check("rope dx", x.data(), x.size(), dx.data(), f, 200);
  // channels >= 3·d (d = 4 for Dh = 14) are never rotated; frame 0 patch 0 (all positions 0) is identity
  f();
  for (int64_t i = 0; i < B * H * L; ++i)
    for (int64_t j = 12; j < 14; ++j) EXPECT_EQ(y[i * Dh + j], x[i * Dh + j]);
  for (int64_t j = 0; j < Dh; ++j) EXPECT_DOUBLE_EQ(y[1 * Dh + j], x[1 * Dh + j]);  // token l=1: t=0, r=0, c=0
}

static void block_case(bool adaln, bool rope) {
  MatmulCtx mm;
  BlockDims d{2, 2, 5, 8, 2, 12, 1e-6, true, rope, 1, 2, 2};
  const int64_t L = d.T * d.S, M = d.B * L, D = d.D, F = d.F, BT = d.B * d.T;
  // parameter storage: one vector per tensor
  std::vector<std::vector<double>> store;
  auto mk = [&](int64_t n, double s, double base, uint64_t seed) {
    auto v = randn(std::size_t(n), s, seed);
    for (auto& x : v) x += base;
    store.push_back(v);
    return store.size() - 1;
  };
  std::size_t i_n1w = mk(D, .1, 1, 1), i_n1b = mk(D, .1, 0, 2), i_qw = mk(3 * D * D, .3, 0, 3), i_qb = mk(3 * D, .1, 0, 4),
              i_pw = mk(D * D, .3, 0, 5), i_pb = mk(D, .1, 0, 6), i_n2w = mk(D, .1, 1, 7), i_n2b = mk(D, .1, 0, 8),
              i_f1w = mk(F * D, .3, 0, 9), i_f1b = mk(F, .1, 0, 10), i_f2w = mk(D * F, .3, 0, 11), i_f2b = mk(D, .1, 0, 12);
  std::vector<std::vector<double>> gstore;
  for (auto& s : store) gstore.emplace_back(s.size(), 0.0);
  auto point = [&](std::vector<std::vector<double>>& s) {
    BlockParams<double> p{};
    p.norm1_w = s[i_n1w].data(), p.norm1_b = s[i_n1b].data(), p.qkv_w = s[i_qw].data(), p.qkv_b = s[i_qb].data();
    p.proj_w = s[i_pw].data(), p.proj_b = s[i_pb].data(), p.norm2_w = s[i_n2w].data(), p.norm2_b = s[i_n2b].data();
    p.fc1_w = s[i_f1w].data(), p.fc1_b = s[i_f1b].data(), p.fc2_w = s[i_f2w].data(), p.fc2_b = s[i_f2b].data();
    return p;
  };
  auto p = point(store);
  auto g = point(gstore);
  auto mod = randn(BT * 6 * D, 0.3, 30);
  std::vector<double> dmod(mod.size(), 0);
  auto x0 = randn(M * D, 1, 31), r = randn(M * D, 1, 32);
  // caches
  std::vector<std::vector<double>> cbuf;
  auto buf = [&](int64_t n) {
    cbuf.emplace_back(std::size_t(n), 0.0);
    return cbuf.back().data();
  };
  cbuf.reserve(64);
  BlockCache<double> c{};
  c.x_in = buf(M * D), c.mean1 = buf(M), c.rstd1 = buf(M), c.ln1 = buf(M * D), c.h1 = adaln ? buf(M * D) : c.ln1;
  c.qkv = buf(M * 3 * D), c.q = buf(M * D), c.k = buf(M * D), c.v = buf(M * D);
  c.prob = buf(attention_prob_size(d.B, d.H, d.T, d.S, true)), c.ao = buf(M * D), c.po = buf(M * D), c.xa = buf(M * D);
  c.mean2 = buf(M), c.rstd2 = buf(M), c.ln2 = buf(M * D), c.h2 = adaln ? buf(M * D) : c.ln2, c.f1 = buf(M * F);
  c.g1 = buf(M * F), c.f2 = buf(M * D);
  BlockGradScratch<double> s{};
  s.dh = buf(M * D), s.dpo = buf(M * D), s.dq = buf(M * D), s.dk = buf(M * D), s.dv = buf(M * D), s.dqkv = buf(M * 3 * D);
  s.dg = buf(M * F), s.df = buf(M * F), s.attn = buf(attention_scratch_size(d.H, d.T, d.S));
  std::vector<double> x(M * D);
  auto f = [&] {
    x = x0;
    block_forward(mm, c, x.data(), p, adaln ? mod.data() : (const double*)nullptr, (const double*)nullptr,
                  (const double*)nullptr, d, true);
    return dot(x.data(), r.data(), x.size());
  };
  f();
  std::vector<double> dx = r;
  block_backward(mm, dx.data(), dmod.data(), g, s, c, p, adaln ? mod.data() : (const double*)nullptr, d);
  fd_check("block dx", x0.data(), x0.size(), dx.data(), f, 80);
  if (adaln) fd_check("block dmod", mod.data(), mod.size(), dmod.data(), f, 80);
  const char* names[] = {"norm1.w", "norm1.b", "qkv.w", "qkv.b", "proj.w", "proj.b",
                         "norm2.w", "norm2.b", "fc1.w", "fc1.b", "fc2.w", "fc2.b"};
  for (std::size_t t = 0; t < store.size(); ++t)
    fd_check(names[t], store[t].data(), store[t].size(), gstore[t].data(), f, 30);
}
TEST(LayersGrad, BlockAdaLNRope) { block_case(true, true); }
TEST(LayersGrad, BlockPlainRope) { block_case(false, true); }
TEST(LayersGrad, BlockPlainNoRope) { block_case(false, false); }
