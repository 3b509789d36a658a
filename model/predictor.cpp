// predictor.cpp — predictor arenas, forward (training and inference), backward, and the TF loss.
#include "model/predictor.h"

#include <fmt/format.h>

#include <cmath>
#include <cstring>

#include "base/check.h"
#include "model/attention_fused.h"
#include "model/layers.h"

namespace jwm {

template <class T>
static void zero(T* p, int64_t n) {
  std::memset(p, 0, sizeof(T) * std::size_t(n));
}

template <class T>
PredictorWeights<T> predictor_weights_make(const PredictorConfig& c, bool with_grads, uint64_t seed) {
  PredictorWeights<T> w;
  w.cfg = c;
  w.table = predictor_param_table(c);
  std::vector<float> init(std::size_t(w.table.total));
  predictor_init_params(c, w.table, init.data(), seed);
  w.params.assign(init.begin(), init.end());
  w.p = predictor_point_params<T>(c, w.table, w.params.data());
  if (with_grads) {
    w.grads.assign(std::size_t(w.table.total), T(0));
    w.g = predictor_point_params<T>(c, w.table, w.grads.data());
  }
  return w;
}

// 3D sin-cos table (T·S, D) for patch tokens, docs/predictor.md step 3 (uniform power, [t, r, c] order).
template <class T>
static void sincos_fill(T* pos, const PredictorConfig& c, int64_t T_) {
  const int64_t D = c.D, ds = 2 * ((D + 5) / 6), h = ds / 2;
  std::vector<double> row(std::size_t(3 * ds));
  for (int64_t t = 0; t < T_; ++t)
    for (int64_t n = 0; n < c.N; ++n) {
      const double p3[3] = {double(t), double(n / c.grid_w), double(n % c.grid_w)};
      for (int s = 0; s < 3; ++s)
        for (int64_t i = 0; i < h; ++i) {
          const double om = 1.0 / std::pow(10000.0, double(i) / double(h));
          row[std::size_t(s * ds + i)] = std::sin(p3[s] * om);
          row[std::size_t(s * ds + h + i)] = std::cos(p3[s] * om);
        }
      T* dst = pos + (t * c.S + c.C + n) * D;
      for (int64_t k = 0; k < D; ++k) dst[k] = T(row[std::size_t(k)]);
    }
}

// Aggregates the size report by buffer kind (per-block caches add up under one name).
template <class Slot>
static void slot_add(std::vector<Slot>& slots, const char* name, int64_t n) {
  if (!n) return;
  for (auto& s : slots)
    if (s.name == name) {
      s.floats += n;
      return;
    }
  slots.push_back({name, n});
}

// predictor_acts_make's arena, as a list of requests in arena order: buffer *p gets n floats (none if 0); name is
// its kind in the size report.
template <class T>
struct ActsRequest {
  T** p;
  const char* name;
  int64_t n;
};

// The sizes the requests are made of.
struct ActsDims {
  int64_t D, F, L, M, BT, BTN;  // width, MLP width, tokens per sample T·S, rows B·L, B·T, B·T·N
  bool adaln;
  int64_t nblk;  // blocks with their own buffers: depth when training, 1 (reused by every block) for inference
  int64_t prob;  // per block: fused attention row statistics (Note [Fused attention]); none for inference
};

// Every size is at most rows B·T·S × a width ≤ wmax × (depth + 8) tensors × sizeof(T): bounded once in floating
// point, so no int64 product of the requests can overflow (model-info --batch 2^63−1 printed negative sizes).
static void acts_check_bound(const PredictorConfig& c, int64_t B, int64_t T_, std::size_t elem_bytes) {
  const int64_t wmax = std::max({6 * c.D, c.F, c.encoder_dim, c.embed_dim, c.proprio_embed_dim, c.action_dim,
                                 c.proprio_dim, c.Aout, int64_t(1)});
  const long double bound = (long double)B * (long double)T_ * (long double)std::max<int64_t>(c.S, 1) *
                            (long double)wmax * (long double)(c.depth + 8) * (long double)elem_bytes;
  JWM_CHECK(bound < 0x1p62L,
            "predictor activations: B={} T={} at width D={}, depth {}: about {:.3g} bytes, expected < 2^62 (batch or "
            "candidates too large)",
            B, T_, c.D, c.depth, double(bound));
}

// Inputs (training keeps its own copies), embeddings, the residual stream and the output heads.
template <class T>
static void acts_request_io(std::vector<ActsRequest<T>>& r, PredictorActs<T>& a, const PredictorConfig& c,
                            const ActsDims& d, bool train) {
  const auto take = [&](T** p, const char* name, int64_t n) { r.push_back({p, name, n}); };
  if (train) {
    take(&a.z, "inputs z", d.BTN * c.encoder_dim);
    take(&a.a, "inputs a", d.BT * c.action_dim);
    take(&a.q, "inputs q", d.BT * std::max<int64_t>(c.proprio_dim, 1));
  }
  take(&a.xe, "embed out", d.BTN * c.embed_dim);
  take(&a.ae, "action emb", d.BT * c.Aout);
  take(&a.sae, "silu(action emb)", d.adaln ? d.BT * d.D : 0);
  take(&a.qe, "proprio emb", c.proprio != ProprioMode::none ? d.BT * c.proprio_embed_dim : 0);
  take(&a.mods, "adaln modulation", d.adaln ? d.nblk * d.BT * 6 * d.D : 0);
  take(&a.pos, "sincos table", c.pos == Pos::sincos ? d.L * d.D : 0);
  take(&a.x, "residual", d.M * d.D);
  take(&a.xn, "final norm", d.M * d.D);
  take(&a.meanf, "final norm stats", d.M);
  take(&a.rstdf, "final norm stats", d.M);
  take(&a.xv, "visual slice", d.BTN * c.embed_dim);
  take(&a.vis, "visual out", d.BTN * c.encoder_dim);
  take(&a.prop, "proprio out", d.BT * predictor_proprio_floats(c));
}

// Buffers one block's pointers share (set in acts_place): inference qkv; training proj out / fc2 out without adaLN.
template <class T>
struct ActsShared {
  T* qkv = nullptr;
  T* po = nullptr;
  T* f2 = nullptr;
};

// Per block: training keeps every cache backward reads; inference has one scratch set that every block reuses.
// a.blocks must have its final size (the requests point into it).
template <class T>
static void acts_request_blocks(std::vector<ActsRequest<T>>& r, PredictorActs<T>& a, ActsShared<T>& sh,
                                const ActsDims& d, bool train) {
  const auto take = [&](T** p, const char* name, int64_t n) { r.push_back({p, name, n}); };
  const int64_t M = d.M, D = d.D, F = d.F;
  take(&sh.qkv, "block qkv (shared)", train ? 0 : M * 3 * D);
  if (train && !d.adaln) {
    take(&sh.po, "block proj out (shared)", M * D);
    take(&sh.f2, "block fc2 out (shared)", M * D);
  }
  for (auto& b : a.blocks) {
    if (train) {
      take(&b.x_in, "block caches", M * D);
      take(&b.mean1, "block caches", M);
      take(&b.rstd1, "block caches", M);
      take(&b.ln1, "block caches", M * D);
      take(&b.h1, "block caches", d.adaln ? M * D : 0);
      // the qkv rows, not split q, k, v: the fused attention reads (and rotates) them in place, both passes
      take(&b.qkv, "block caches", M * 3 * D);
      take(&b.prob, "attention row stats", d.prob);
      take(&b.ao, "block caches", M * D);
      take(&b.po, "block caches", d.adaln ? M * D : 0);
      take(&b.xa, "block caches", M * D);
      take(&b.mean2, "block caches", M);
      take(&b.rstd2, "block caches", M);
      take(&b.ln2, "block caches", M * D);
      take(&b.h2, "block caches", d.adaln ? M * D : 0);
      take(&b.f1, "block caches", M * F);
      take(&b.g1, "block caches", M * F);
      take(&b.f2, "block caches", d.adaln ? M * D : 0);
    } else {
      take(&b.ln1, "block scratch", M * D);
      take(&b.prob, "attention scores scratch", d.prob);
      take(&b.ao, "block scratch", M * D);
      take(&b.f1, "block scratch", M * F);
    }
  }
}

// Training only: the backward's scratch, shared by every block.
template <class T>
static void acts_request_backward(std::vector<ActsRequest<T>>& r, PredictorActs<T>& a, const PredictorConfig& c,
                                  const ActsDims& d) {
  const auto take = [&](T** p, const char* name, int64_t n) { r.push_back({p, name, n}); };
  const int64_t M = d.M, D = d.D, F = d.F;
  take(&a.dx, "backward scratch", M * D);
  take(&a.dxn, "backward scratch", M * D);
  take(&a.dxv, "backward scratch", d.BTN * c.embed_dim);
  take(&a.dxe, "backward scratch", d.BTN * c.embed_dim);
  take(&a.dmod, "backward scratch", d.adaln ? d.BT * 6 * D : 0);
  take(&a.dsae, "backward scratch", d.adaln ? d.BT * D : 0);
  take(&a.dae, "backward scratch", d.BT * c.Aout);
  take(&a.dqe, "backward scratch", c.proprio != ProprioMode::none ? d.BT * c.proprio_embed_dim : 0);
  take(&a.gs.dh, "backward scratch", M * D);
  take(&a.gs.dpo, "backward scratch", M * D);
  take(&a.gs.dq, "backward scratch", M * D);
  take(&a.gs.dk, "backward scratch", M * D);
  take(&a.gs.dv, "backward scratch", M * D);
  take(&a.gs.dqkv, "backward scratch", M * 3 * D);
  take(&a.gs.dg, "backward scratch", M * F);
  take(&a.gs.df, "backward scratch", M * F);
  take(&a.gs.attn, "backward scratch", 0);  // the fused attention backward needs no (L × L) scratch
}

// One zeroed arena; each request points at its slice in order, then the block pointers that alias another
// buffer are set.
template <class T>
static void acts_place(PredictorActs<T>& a, const std::vector<ActsRequest<T>>& reqs, const ActsShared<T>& sh,
                       const ActsDims& d, bool train) {
  a.arena.assign(std::size_t(a.floats), T(0));
  int64_t off = 0;
  for (auto& r : reqs) {
    *r.p = r.n ? a.arena.data() + off : nullptr;
    off += r.n;
    slot_add(a.slots, r.name, r.n);
  }
  for (auto& b : a.blocks) {
    if (train) {
      if (!d.adaln) {
        b.h1 = b.ln1, b.h2 = b.ln2, b.po = sh.po, b.f2 = sh.f2;
      }
    } else {
      b.qkv = sh.qkv;
      // inference: one (M, D) buffer serves every (M, D) stage in turn, one (M, F) buffer fc1 and GELU
      b.h1 = b.po = b.ln2 = b.h2 = b.f2 = b.ln1;
      b.g1 = b.f1;
      b.x_in = b.xa = nullptr;
    }
  }
}

template <class T>
PredictorActs<T> predictor_acts_make(const PredictorConfig& c, int64_t B, int64_t T_, bool train, bool allocate) {
  JWM_CHECK(B > 0 && T_ > 0 && T_ <= c.frames, "predictor activations: B={} T={}: expected B > 0 and 0 < T <= frames={}",
            B, T_, c.frames);
  acts_check_bound(c, B, T_, sizeof(T));
  PredictorActs<T> a;
  a.B = B, a.Tf = T_, a.train = train;
  const int64_t L = T_ * c.S;
  const ActsDims d{c.D, c.F, L, B * L, B * T_, B * T_ * c.N, c.cond == Cond::adaln, train ? c.depth : 1,
                   train ? attention_fused_stats_size(B, c.heads, T_, c.S) : 0};
  std::vector<ActsRequest<T>> reqs;
  ActsShared<T> sh;
  acts_request_io(reqs, a, c, d, train);
  a.blocks.resize(std::size_t(d.nblk));
  acts_request_blocks(reqs, a, sh, d, train);
  if (train) acts_request_backward(reqs, a, c, d);
  a.floats = 0;
  for (auto& r : reqs) a.floats += r.n;
  if (!allocate) {
    for (auto& r : reqs) slot_add(a.slots, r.name, r.n);
    return a;  // sizes only (jwm model-info): no pointer is valid
  }
  acts_place(a, reqs, sh, d, train);
  if (c.pos == Pos::sincos) sincos_fill(a.pos, c, T_);
  return a;
}

// One forward for both proprio inputs: raw proprio per frame q (B, T, Q), encoded here and tiled over the
// tokens, or embeddings per token qe_tok (the shape of acts.prop), used as given. Exactly one is read.
template <class T>
static void predictor_forward_any(MatmulCtx& mm, PredictorActs<T>& acts, const PredictorWeights<T>& w, const T* z,
                                  const T* a, const T* q, const T* qe_tok, int64_t B, int64_t T_) {
  const PredictorConfig& c = w.cfg;
  JWM_CHECK(B > 0 && B <= acts.B && T_ > 0 && T_ <= acts.Tf,
            "predictor forward: B={} T={} does not fit the activations sized at init for B={} T={} (sizes are fixed "
            "at init; build the predictor with the largest shape you need)",
            B, T_, acts.B, acts.Tf);
  const int64_t D = c.D, P = c.embed_dim, E = c.encoder_dim, N = c.N, S = c.S, L = T_ * S, M = B * L, BT = B * T_,
                BTN = BT * N;
  const bool adaln = c.cond == Cond::adaln, train = acts.train;
  const bool per_token = qe_tok != nullptr;
  JWM_CHECK(c.proprio != ProprioMode::none || !per_token,
            "predictor forward: proprio embeddings given but the predictor has proprio = none");
  acts.qe_per_token = per_token;
  const auto& p = w.p;
  if (train) {
    std::memcpy(acts.z, z, sizeof(T) * std::size_t(BTN * E));
    std::memcpy(acts.a, a, sizeof(T) * std::size_t(BT * c.action_dim));
    if (c.proprio != ProprioMode::none && !per_token)
      std::memcpy(acts.q, q, sizeof(T) * std::size_t(BT * c.proprio_dim));
    z = acts.z, a = acts.a, q = acts.q;
  }
  linear_forward(mm, acts.xe, z, p.embed_w, p.embed_b, BTN, E, P);
  linear_forward(mm, acts.ae, a, p.act_w, p.act_b, BT, c.action_dim, c.Aout);
  if (c.proprio != ProprioMode::none && !per_token)
    linear_forward(mm, acts.qe, q, p.prop_w, p.prop_b, BT, c.proprio_dim, c.proprio_embed_dim);

  // tokens of frame t: [cond…, patches…]; patch channels [xe | qe (feature) | ae (feature cond)]
  const int64_t qoff = P, aoff = P + (c.proprio == ProprioMode::feature ? c.proprio_embed_dim : 0);
  const int64_t ptok = c.cond == Cond::sequence ? 1 : 0;  // index of the proprio token within the frame
#pragma omp parallel for schedule(static)
  for (int64_t bt = 0; bt < BT; ++bt) {
    T* fr = acts.x + bt * S * D;
    if (c.cond == Cond::sequence) std::memcpy(fr, acts.ae + bt * D, sizeof(T) * std::size_t(D));
    if (c.proprio == ProprioMode::token)
      std::memcpy(fr + ptok * D, (per_token ? qe_tok : acts.qe) + bt * D, sizeof(T) * std::size_t(D));
    for (int64_t n = 0; n < N; ++n) {
      T* row = fr + (c.C + n) * D;
      std::memcpy(row, acts.xe + (bt * N + n) * P, sizeof(T) * std::size_t(P));
      if (c.proprio == ProprioMode::feature)
        std::memcpy(row + qoff,
                    per_token ? qe_tok + (bt * N + n) * c.proprio_embed_dim : acts.qe + bt * c.proprio_embed_dim,
                    sizeof(T) * std::size_t(c.proprio_embed_dim));
      if (c.cond == Cond::feature)
        std::memcpy(row + aoff, acts.ae + bt * c.action_embed_dim, sizeof(T) * std::size_t(c.action_embed_dim));
    }
  }
  if (c.pos == Pos::sincos) {
#pragma omp parallel for schedule(static)
    for (int64_t r = 0; r < M; ++r)
      for (int64_t k = 0; k < D; ++k) acts.x[r * D + k] += acts.pos[(r % L) * D + k];
  }
  if (adaln) silu_forward(acts.sae, acts.ae, BT * D);

  BlockDims d{B, T_, S, D, c.heads, c.F, c.ln_eps, true, c.pos == Pos::rope, c.C, c.grid_h, c.grid_w};
  for (int64_t l = 0; l < c.depth; ++l) {
    auto& cache = acts.blocks[train ? std::size_t(l) : 0];
    T* mod = nullptr;
    if (adaln) {
      mod = acts.mods + (train ? l : 0) * BT * 6 * D;
      linear_forward(mm, mod, acts.sae, p.blocks[std::size_t(l)].mod_w, p.blocks[std::size_t(l)].mod_b, BT, D, 6 * D);
    }
    block_forward(mm, cache, acts.x, p.blocks[std::size_t(l)], (const T*)mod, (const T*)nullptr, (const T*)nullptr, d,
                  train);
  }
  layernorm_forward(acts.xn, acts.meanf, acts.rstdf, acts.x, p.norm_w, p.norm_b, M, D, c.ln_eps);
#pragma omp parallel for schedule(static)
  for (int64_t bt = 0; bt < BT; ++bt)
    for (int64_t n = 0; n < N; ++n) {
      const T* row = acts.xn + (bt * S + c.C + n) * D;
      std::memcpy(acts.xv + (bt * N + n) * P, row, sizeof(T) * std::size_t(P));
      if (c.proprio == ProprioMode::feature)
        std::memcpy(acts.prop + (bt * N + n) * c.proprio_embed_dim, row + qoff,
                    sizeof(T) * std::size_t(c.proprio_embed_dim));
    }
  if (c.proprio == ProprioMode::token)
    for (int64_t bt = 0; bt < BT; ++bt)
      std::memcpy(acts.prop + bt * D, acts.xn + (bt * S + ptok) * D, sizeof(T) * std::size_t(D));
  linear_forward(mm, acts.vis, acts.xv, p.proj_w, p.proj_b, BTN, P, E);
}

template <class T>
void predictor_forward(MatmulCtx& mm, PredictorActs<T>& acts, const PredictorWeights<T>& w, const T* z, const T* a,
                       const T* q, int64_t B, int64_t T_) {
  predictor_forward_any(mm, acts, w, z, a, q, (const T*)nullptr, B, T_);
}

template <class T>
void predictor_forward_qe(MatmulCtx& mm, PredictorActs<T>& acts, const PredictorWeights<T>& w, const T* z, const T* a,
                          const T* qe_tok, int64_t B, int64_t T_) {
  JWM_CHECK(qe_tok, "predictor_forward_qe: proprio embeddings are null");
  predictor_forward_any(mm, acts, w, z, a, (const T*)nullptr, qe_tok, B, T_);
}

template <class T>
void predictor_encode_proprio(MatmulCtx& mm, T* qe_tok, const PredictorWeights<T>& w, const T* q, int64_t BT) {
  const PredictorConfig& c = w.cfg;
  JWM_CHECK(c.proprio != ProprioMode::none, "predictor_encode_proprio: the predictor has proprio = none");
  const int64_t Qe = c.proprio_embed_dim;
  linear_forward(mm, qe_tok, q, w.p.prop_w, w.p.prop_b, BT, c.proprio_dim, Qe);
  if (c.proprio == ProprioMode::token) return;  // one proprio token per frame: (BT, D) as computed
  // feature: tile frame bt's embedding over its N tokens, in place from the back (row bt is read before any
  // write reaches index bt, since bt·N ≥ bt)
  std::vector<T> row(static_cast<std::size_t>(Qe));
  for (int64_t bt = BT - 1; bt >= 0; --bt) {
    std::memcpy(row.data(), qe_tok + bt * Qe, sizeof(T) * std::size_t(Qe));
    for (int64_t n = c.N - 1; n >= 0; --n)
      std::memcpy(qe_tok + (bt * c.N + n) * Qe, row.data(), sizeof(T) * std::size_t(Qe));
  }
}

template <class T>
void predictor_backward(MatmulCtx& mm, PredictorActs<T>& acts, PredictorWeights<T>& w, const T* dvis, const T* dprop,
                        const T* dqe_extra, T* dz, T* da, T* dq, int64_t B, int64_t T_,
                        const GradReadyFn* on_ready, bool weight_grads) {
  const PredictorConfig& c = w.cfg;
  JWM_CHECK(acts.train, "predictor backward: these activations were made for inference (train=false)");
  JWM_CHECK(!weight_grads || !w.grads.empty(), "predictor backward: weights were made without gradients");
  JWM_CHECK(B > 0 && B <= acts.B && T_ > 0 && T_ <= acts.Tf, "predictor backward: B={} T={} exceeds B={} T={}", B, T_,
            acts.B, acts.Tf);
  const int64_t D = c.D, P = c.embed_dim, E = c.encoder_dim, N = c.N, S = c.S, L = T_ * S, M = B * L, BT = B * T_,
                BTN = BT * N, Qe = c.proprio_embed_dim;
  const bool adaln = c.cond == Cond::adaln, per_token = acts.qe_per_token;
  JWM_CHECK(!per_token || !dqe_extra,
            "predictor backward: after predictor_forward_qe the proprio embeddings are inputs; dqe_extra must be null");
  const auto& p = w.p;
  // without weight gradients every gradient pointer is null: linear_backward and layernorm_backward then skip
  // their weight and bias terms (the input-gradient products are the same calls, so the same bits)
  PredictorParams<T> none{};
  none.blocks.resize(std::size_t(c.depth), BlockParams<T>{});
  const PredictorParams<T>& g = weight_grads ? w.g : none;
  const int64_t qoff = P, aoff = P + (c.proprio == ProprioMode::feature ? Qe : 0);
  const int64_t ptok = c.cond == Cond::sequence ? 1 : 0;

  // head: vis = proj(xv); xv, prop are slices of xn
  zero(acts.dxv, BTN * P);
  if (dvis) linear_backward(mm, acts.dxv, g.proj_w, g.proj_b, dvis, acts.xv, p.proj_w, BTN, P, E);
  zero(acts.dxn, M * D);
#pragma omp parallel for schedule(static)
  for (int64_t bt = 0; bt < BT; ++bt)
    for (int64_t n = 0; n < N; ++n) {
      T* row = acts.dxn + (bt * S + c.C + n) * D;
      const T* src = acts.dxv + (bt * N + n) * P;
      for (int64_t k = 0; k < P; ++k) row[k] += src[k];
      if (dprop && c.proprio == ProprioMode::feature) {
        const T* dp = dprop + (bt * N + n) * Qe;
        for (int64_t k = 0; k < Qe; ++k) row[qoff + k] += dp[k];
      }
    }
  if (dprop && c.proprio == ProprioMode::token)
    for (int64_t bt = 0; bt < BT; ++bt)
      for (int64_t k = 0; k < D; ++k) acts.dxn[(bt * S + ptok) * D + k] += dprop[bt * D + k];
  zero(acts.dx, M * D);
  layernorm_backward(acts.dx, g.norm_w, g.norm_b, acts.dxn, acts.x, p.norm_w, acts.meanf, acts.rstdf, M, D);
  const auto& bb = w.table.block_begin;
  if (on_ready) (*on_ready)(bb[std::size_t(c.depth)], w.table.total);

  BlockDims d{B, T_, S, D, c.heads, c.F, c.ln_eps, true, c.pos == Pos::rope, c.C, c.grid_h, c.grid_w};
  if (adaln) zero(acts.dsae, BT * D);
  for (int64_t l = c.depth - 1; l >= 0; --l) {
    const T* mod = adaln ? acts.mods + l * BT * 6 * D : nullptr;
    if (adaln) zero(acts.dmod, BT * 6 * D);
    block_backward(mm, acts.dx, acts.dmod, g.blocks[std::size_t(l)], acts.gs, acts.blocks[std::size_t(l)],
                   p.blocks[std::size_t(l)], mod, d);
    if (adaln)
      linear_backward(mm, acts.dsae, g.blocks[std::size_t(l)].mod_w, g.blocks[std::size_t(l)].mod_b, acts.dmod,
                      acts.sae, p.blocks[std::size_t(l)].mod_w, BT, D, 6 * D);
    if (on_ready) (*on_ready)(bb[std::size_t(l)], bb[std::size_t(l + 1)]);
  }

  // token assembly, reversed
  zero(acts.dae, BT * c.Aout);
  if (c.proprio != ProprioMode::none && !per_token) {
    zero(acts.dqe, BT * Qe);
    if (dqe_extra)
      for (int64_t i = 0; i < BT * Qe; ++i) acts.dqe[i] += dqe_extra[i];
  }
  if (adaln) silu_backward(acts.dae, acts.dsae, acts.ae, BT * D);
#pragma omp parallel for schedule(static)
  for (int64_t bt = 0; bt < BT; ++bt) {
    const T* fr = acts.dx + bt * S * D;
    if (c.cond == Cond::sequence)
      for (int64_t k = 0; k < D; ++k) acts.dae[bt * D + k] += fr[k];
    if (c.proprio == ProprioMode::token) {
      if (!per_token)
        for (int64_t k = 0; k < D; ++k) acts.dqe[bt * D + k] += fr[ptok * D + k];
      else if (dq)
        for (int64_t k = 0; k < D; ++k) dq[bt * D + k] += fr[ptok * D + k];
    }
    for (int64_t n = 0; n < N; ++n) {
      const T* row = fr + (c.C + n) * D;
      std::memcpy(acts.dxe + (bt * N + n) * P, row, sizeof(T) * std::size_t(P));
      if (c.proprio == ProprioMode::feature) {
        if (!per_token)
          for (int64_t k = 0; k < Qe; ++k) acts.dqe[bt * Qe + k] += row[qoff + k];
        else if (dq)
          for (int64_t k = 0; k < Qe; ++k) dq[(bt * N + n) * Qe + k] += row[qoff + k];
      }
      if (c.cond == Cond::feature)
        for (int64_t k = 0; k < c.action_embed_dim; ++k) acts.dae[bt * c.action_embed_dim + k] += row[aoff + k];
    }
  }
  linear_backward(mm, dz, g.embed_w, g.embed_b, acts.dxe, acts.z, p.embed_w, BTN, E, P);
  linear_backward(mm, da, g.act_w, g.act_b, acts.dae, acts.a, p.act_w, BT, c.action_dim, c.Aout);
  if (c.proprio != ProprioMode::none && !per_token)
    linear_backward(mm, dq, g.prop_w, g.prop_b, acts.dqe, acts.q, p.prop_w, BT, c.proprio_dim, Qe);
  if (on_ready) (*on_ready)(0, bb[0]);
}

template <class T>
double loss_mse_rows(const T* pred, int64_t ps, const T* tgt, int64_t ts, T* dpred, int64_t B, int64_t n, double weight) {
  const double cnt = double(B * n);
  double s = 0;
  for (int64_t b = 0; b < B; ++b) {
    const T* p = pred + b * ps;
    const T* t = tgt + b * ts;
    T* d = dpred ? dpred + b * ps : nullptr;
    double sb = 0;
#pragma omp parallel for reduction(+ : sb) schedule(static)
    for (int64_t i = 0; i < n; ++i) {
      const double e = double(p[i]) - double(t[i]);
      sb += e * e;
      if (d) d[i] = T(2.0 * weight * e / cnt);
    }
    s += sb;
  }
  return s / cnt;
}

template <class T>
LossParts predictor_loss_tf(const PredictorConfig& c, const T* vis, const T* z, const T* prop, const T* qe, T* dvis,
                            T* dprop, T* dqe, int64_t B, int64_t T_, double weight) {
  JWM_CHECK(T_ >= 2, "teacher-forcing loss needs at least 2 frames, got {}", T_);
  const int64_t N = c.N, E = c.encoder_dim, fr = N * E;
  LossParts out;
  // per sample, frames 0..T−2 of vis against frames 1..T−1 of z: one contiguous row of (T−1)·N·E values
  out.visual = loss_mse_rows(vis, T_ * fr, z + fr, T_ * fr, dvis, B, (T_ - 1) * fr, weight);
  if (dvis)
    for (int64_t b = 0; b < B; ++b) zero(dvis + (b * T_ + T_ - 1) * fr, fr);  // the last frame predicts nothing
  // proprio: the target is the per-frame embedding broadcast over a frame's N rows (feature), and it is not
  // detached (dqe), so it is not a loss_mse_rows
  if (c.proprio != ProprioMode::none) {
    const int64_t Qe = c.proprio_embed_dim;
    const int64_t per = c.proprio == ProprioMode::feature ? N : 1;  // prediction rows per frame
    const double np_ = double(B * (T_ - 1) * per * Qe);
    if (dqe) zero(dqe, B * T_ * Qe);
    double sp = 0;
    for (int64_t b = 0; b < B; ++b)
      for (int64_t t = 0; t < T_; ++t) {
        for (int64_t n = 0; n < per; ++n) {
          const int64_t r = (b * T_ + t) * per + n;
          if (t == T_ - 1) {
            if (dprop) zero(dprop + r * Qe, Qe);
            continue;
          }
          const T* tq = qe + (b * T_ + t + 1) * Qe;
          for (int64_t k = 0; k < Qe; ++k) {
            const double e = double(prop[r * Qe + k]) - double(tq[k]);
            sp += e * e;
            if (dprop) dprop[r * Qe + k] = T(2.0 * weight * e / np_);
            if (dqe) dqe[(b * T_ + t + 1) * Qe + k] -= T(2.0 * weight * e / np_);
          }
        }
      }
    out.proprio = sp / np_;
  }
  out.total = weight * (out.visual + out.proprio);
  return out;
}

std::string predictor_arena_summary(const PredictorConfig& c, int64_t param_floats, bool with_grads, bool with_adam,
                                    int64_t act_floats, const char* act_name) {
  const double mib = 4.0 / (1024.0 * 1024.0);
  double total = double(param_floats) * mib * (1 + (with_grads ? 1 : 0) + (with_adam ? 2 : 0)) + double(act_floats) * mib;
  return fmt::format("params {:.1f} MiB ({} floats){}{}; {} activations {:.1f} MiB; total {:.1f} MiB",
                     double(param_floats) * mib, param_floats,
                     with_grads ? fmt::format(", grads {:.1f} MiB", double(param_floats) * mib) : "",
                     with_adam ? fmt::format(", AdamW m+v {:.1f} MiB", 2 * double(param_floats) * mib) : "", act_name,
                     double(act_floats) * mib, total);
}

#define JWM_PRED_INSTANTIATE(T)                                                                                    \
  template PredictorWeights<T> predictor_weights_make<T>(const PredictorConfig&, bool, uint64_t);                  \
  template PredictorActs<T> predictor_acts_make<T>(const PredictorConfig&, int64_t, int64_t, bool, bool);                \
  template void predictor_forward<T>(MatmulCtx&, PredictorActs<T>&, const PredictorWeights<T>&, const T*, const T*, \
                                     const T*, int64_t, int64_t);                                                  \
  template void predictor_forward_qe<T>(MatmulCtx&, PredictorActs<T>&, const PredictorWeights<T>&, const T*,        \
                                        const T*, const T*, int64_t, int64_t);                                     \
  template void predictor_encode_proprio<T>(MatmulCtx&, T*, const PredictorWeights<T>&, const T*, int64_t);        \
  template void predictor_backward<T>(MatmulCtx&, PredictorActs<T>&, PredictorWeights<T>&, const T*, const T*,      \
                                      const T*, T*, T*, T*, int64_t, int64_t, const GradReadyFn*, bool);           \
  template double loss_mse_rows<T>(const T*, int64_t, const T*, int64_t, T*, int64_t, int64_t, double);           \
  template LossParts predictor_loss_tf<T>(const PredictorConfig&, const T*, const T*, const T*, const T*, T*, T*, T*, \
                                          int64_t, int64_t, double);
JWM_PRED_INSTANTIATE(float)
JWM_PRED_INSTANTIATE(double)

}  // namespace jwm
