// oracle_model.cpp — true dynamics + render + encode as a WorldModel.
#include "eval/plan/oracle_model.h"

#include <fmt/format.h>

#include "eval/plan/episode.h"
#include "base/check.h"

namespace jwm {
namespace {

class OracleModel final : public WorldModel {
 public:
  OracleModel(const std::string& env_name, std::unique_ptr<FrameEncoder> enc, const NormStats& stats, int f, int rs)
      : name_(env_name), env_(eval_env_make(env_name)), enc_(std::move(enc)), stats_(stats), f_(f) {
    const EnvSpec& sp = env_->spec();
    JWM_CHECK(f >= 1, "oracle model: frameskip {}: expected >= 1", f);
    JWM_CHECK(int(stats.action_mean.size()) == sp.action_dim && int(stats.proprio_mean.size()) == sp.proprio_dim,
              "oracle model: normalization stats have action dim {} / proprio dim {}, env {} has {} / {}",
              stats.action_mean.size(), stats.proprio_mean.size(), env_name, sp.action_dim, sp.proprio_dim);
    rs_ = rs > 0 ? rs : sp.render_size;
    const EncoderIdentity& id = enc_->identity();
    d_.N = int64_t(id.grid_h) * id.grid_w, d_.E = id.width, d_.Pq = sp.proprio_dim;
    d_.A = int64_t(sp.action_dim) * f, d_.frameskip = f, d_.window = 1;
    s0_ = env_->state();
  }
  WmDims dims() const override { return d_; }
  std::string describe() const override {
    return fmt::format("oracle({}, frameskip {}, {}x{} renders, encoder {})", name_, f_, rs_, rs_, enc_->identity().describe());
  }
  WmFrame encode(const uint8_t* rgb, int h, int w, std::span<const double> proprio) override {
    WmFrame fr;
    fr.vis.resize(std::size_t(d_.N * d_.E));
    enc_->encode(fr.vis.data(), rgb, 1, h, w);
    fr.prop = normalized_proprio(proprio);
    return fr;
  }
  void observe_state(std::span<const double> s) override { s0_.assign(s.begin(), s.end()); }
  void unroll(const WmFrame&, const float* actions, int64_t S, int64_t L, bool last_only, float* vis,
              float* prop) override {
    const int Ae = env_->spec().action_dim;
    const int64_t Lo = last_only ? 1 : L, px = int64_t(rs_) * rs_ * 3;
    frames_.resize(std::size_t(S * Lo * px));
    std::vector<double> a(static_cast<std::size_t>(Ae));
    for (int64_t s = 0; s < S; ++s) {
      env_->set_state(s0_);
      for (int64_t t = 0; t < L; ++t) {
        for (int k = 0; k < f_; ++k) {
          const float* src = actions + (s * L + t) * d_.A + int64_t(k) * Ae;  // "(f d)": time-major then dim
          for (int j = 0; j < Ae; ++j) a[std::size_t(j)] = double(src[j]) * stats_.action_std[j] + stats_.action_mean[j];
          env_->step(a);
        }
        if (last_only && t != L - 1) continue;
        const int64_t o = s * Lo + (last_only ? 0 : t);
        env_->render(frames_.data() + o * px, rs_, rs_);
        const std::vector<float> q = normalized_proprio(env_->proprio());
        std::copy(q.begin(), q.end(), prop + o * d_.Pq);
      }
    }
    enc_->encode(vis, frames_.data(), S * Lo, rs_, rs_);
  }

 private:
  std::vector<float> normalized_proprio(std::span<const double> q) const {
    std::vector<float> out(q.size());
    for (std::size_t i = 0; i < q.size(); ++i) out[i] = float((q[i] - stats_.proprio_mean[i]) / stats_.proprio_std[i]);
    return out;
  }
  std::string name_;
  std::unique_ptr<Env> env_;
  std::unique_ptr<FrameEncoder> enc_;
  NormStats stats_;
  int f_, rs_ = 0;
  WmDims d_;
  std::vector<double> s0_;
  std::vector<uint8_t> frames_;
};

}  // namespace

std::unique_ptr<WorldModel> oracle_model_make(const std::string& env_name, std::unique_ptr<FrameEncoder> encoder,
                                              const NormStats& stats, int frameskip, int render_size) {
  JWM_CHECK(encoder, "oracle model: no encoder");
  return std::make_unique<OracleModel>(env_name, std::move(encoder), stats, frameskip, render_size);
}

}  // namespace jwm
