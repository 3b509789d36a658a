// predictor_model.cpp — EncPredWM.unroll over predictor_forward_qe, and its backward.
#include "eval/plan/predictor_model.h"

#include <fmt/format.h>

#include <algorithm>
#include <cstring>

#include "eval/plan/unroll.h"
#include "base/check.h"

namespace jwm {

namespace {

class PredictorModel final : public WorldModel {
 public:
  PredictorModel(PredictorWeights<float> w, std::unique_ptr<FrameEncoder> enc, const NormStats& st,
                 const PredictorModelOptions& o)
      : w_(std::move(w)), enc_(std::move(enc)), st_(st), o_(o), mm_(o.precision) {
    const PredictorConfig& c = w_.cfg;
    // W^p ≤ W: a training slice has W+1 frames and only outputs at positions < W were trained
    const int64_t tf = o.train_frames > 0 ? o.train_frames : c.frames, wmax = std::min(tf, c.frames) - 1;
    JWM_CHECK(o.window >= 1 && o.window <= wmax,
              "planning window W^p = {}: expected 1..{} (the checkpoint's training window W = train_frames - 1 = {})",
              o.window, wmax, tf - 1);
    const EncoderIdentity& id = enc_->identity();
    JWM_CHECK(int64_t(id.grid_h) * id.grid_w == c.N && id.width == c.encoder_dim,
              "encoder {} gives {}x{} tokens of width {}, the predictor expects {}x{} of width {}", id.describe(),
              id.grid_h, id.grid_w, id.width, c.grid_h, c.grid_w, c.encoder_dim);
    JWM_CHECK(o.frameskip >= 1 && c.action_dim % o.frameskip == 0,
              "predictor action dim {} is not a multiple of frameskip {}", c.action_dim, o.frameskip);
    JWM_CHECK(int64_t(st.action_mean.size()) * o.frameskip == c.action_dim,
              "normalization has {} action dims x frameskip {} != predictor action dim {}", st.action_mean.size(),
              o.frameskip, c.action_dim);
    if (c.proprio != ProprioMode::none)
      JWM_CHECK(int64_t(st.proprio_mean.size()) == c.proprio_dim,
                "normalization has {} proprio dims, the predictor expects {}", st.proprio_mean.size(), c.proprio_dim);
    JWM_CHECK(st.feature_mean.empty() || int64_t(st.feature_mean.size()) == c.N * c.encoder_dim,
              "feature statistics have {} entries, the predictor expects {} tokens x {} features", st.feature_mean.size(),
              c.N, c.encoder_dim);
    d_.N = c.N, d_.E = c.encoder_dim, d_.Pq = predictor_proprio_floats(c), d_.A = c.action_dim;
    d_.frameskip = o.frameskip, d_.window = o.window;
    // the planning working memory is sized here, once (Note [One chunk rule]); unroll never allocates
    pu_ = plan_unroll_make(c, std::max<int64_t>(o.max_candidates, 1), std::max<int64_t>(o.horizon, 1), o.window,
                           o.memory_mb);
    ctx_std_.resize(std::size_t(d_.N * d_.E));
    if (o.gradients) tr_ = std::make_unique<PredictorActs<float>>(predictor_acts_make<float>(c, 1, o.window, true));
  }
  WmDims dims() const override { return d_; }
  std::string describe() const override {
    return fmt::format("predictor({}; W^p {}; frameskip {}; {}; encoder {})", predictor_config_describe(w_.cfg), o_.window,
                       o_.frameskip, precision_name(o_.precision), enc_->identity().describe());
  }
  bool has_gradient() const override { return o_.gradients; }

  WmFrame encode(const uint8_t* rgb, int h, int w, std::span<const double> proprio) override {
    const PredictorConfig& c = w_.cfg;
    WmFrame f;
    f.vis.resize(std::size_t(d_.N * d_.E));
    enc_->encode(f.vis.data(), rgb, 1, h, w);
    f.prop.resize(std::size_t(d_.Pq));
    if (c.proprio != ProprioMode::none) {
      JWM_CHECK(int64_t(proprio.size()) == c.proprio_dim, "observation proprio has {} values, the predictor expects {}",
                proprio.size(), c.proprio_dim);
      std::vector<float> q(proprio.size());
      for (std::size_t i = 0; i < q.size(); ++i) q[i] = float((proprio[i] - st_.proprio_mean[i]) / st_.proprio_std[i]);
      predictor_encode_proprio(mm_, f.prop.data(), w_, q.data(), 1);
    }
    return f;
  }

  void unroll(const WmFrame& ctx, const float* actions, int64_t S, int64_t L, bool last_only, float* vis,
              float* prop) override {
    const int64_t V = d_.N * d_.E, Pq = d_.Pq, Lo = last_only ? 1 : L;
    JWM_CHECK(L >= 1 && L <= pu_.L_max, "predictor model: unroll of {} steps, sized for 1..{} (the eval horizon)", L,
              pu_.L_max);
    // the predictor works on standardized features; the objective and the caller see raw ones
    std::memcpy(ctx_std_.data(), ctx.vis.data(), sizeof(float) * std::size_t(V));
    feature_stats_apply(st_, ctx_std_.data(), 1);
    for (int64_t s0 = 0; s0 < S; s0 += pu_.S_max) {  // more candidates than sized for: in batches of S_max
      const int64_t n = std::min(pu_.S_max, S - s0);
      plan_unroll_run(mm_, pu_, w_, ctx_std_.data(), Pq ? ctx.prop.data() : nullptr, actions + s0 * L * d_.A, n, L,
                      last_only, vis + s0 * Lo * V, prop + s0 * Lo * Pq);
    }
    feature_stats_unapply(st_, vis, S * Lo);
  }
  const MatmulStats* matmul_stats() const override { return &mm_.stats; }

  double unroll_grad(const WmFrame& ctx, const float* a, int64_t L, const WmObjectiveGrad& obj, float* grad) override {
    JWM_CHECK(o_.gradients, "predictor model: built without gradients");
    const int64_t V = d_.N * d_.E, Pq = d_.Pq, W = std::min(o_.window, L), F = L + 1, Pw = std::max<int64_t>(Pq, 1);
    std::vector<float> sv(static_cast<std::size_t>(F * V)), sp(static_cast<std::size_t>(F * Pw)), dv(static_cast<std::size_t>(F * V), 0.f), dp(static_cast<std::size_t>(F * Pw), 0.f);
    std::memcpy(sv.data(), ctx.vis.data(), sizeof(float) * std::size_t(V));
    feature_stats_apply(st_, sv.data(), 1);
    if (Pq) std::memcpy(sp.data(), ctx.prop.data(), sizeof(float) * std::size_t(Pq));
    predictor_unroll_forward(mm_, *tr_, w_, sv.data(), sp.data(), a, 1, L, W, scratch_);
    double cost = 0;
    if (st_.feature_mean.empty()) {
      cost = obj(sv.data() + V, sp.data() + Pq, L, dv.data() + V, dp.data() + Pq);
    } else {  // objective on raw features: z_raw = z·σ + μ, so d/dz = σ · d/dz_raw
      raw_.assign(sv.begin() + V, sv.end());  // (L, V)
      feature_stats_unapply(st_, raw_.data(), L);
      cost = obj(raw_.data(), sp.data() + Pq, L, dv.data() + V, dp.data() + Pq);
      for (int64_t t = 0; t < L; ++t)
        for (int64_t d = 0; d < V; ++d) dv[std::size_t((t + 1) * V + d)] *= st_.feature_std[std::size_t(d)];
    }
    predictor_unroll_backward(mm_, *tr_, w_, sv.data(), sp.data(), a, L, W, dv.data(), dp.data(), grad, scratch_);
    return cost;
  }

 private:
  PredictorWeights<float> w_;
  std::unique_ptr<FrameEncoder> enc_;
  NormStats st_;
  PredictorModelOptions o_;
  MatmulCtx mm_;
  WmDims d_;
  PlanUnroll pu_;                 // the batched planning unroll (chunked candidates), sized at construction
  std::vector<float> ctx_std_;    // (N·E) the standardized context frame
  std::unique_ptr<PredictorActs<float>> tr_;
  std::vector<float> raw_;  // (L, N·E) un-standardized predictions for the objective (unroll_grad)
  UnrollScratch<float> scratch_;
};

}  // namespace

std::unique_ptr<WorldModel> predictor_model_make(PredictorWeights<float> weights, std::unique_ptr<FrameEncoder> encoder,
                                                 const NormStats& stats, const PredictorModelOptions& o) {
  JWM_CHECK(encoder, "predictor model: no encoder");
  return std::make_unique<PredictorModel>(std::move(weights), std::move(encoder), stats, o);
}

}  // namespace jwm
