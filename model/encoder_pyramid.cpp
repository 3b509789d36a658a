// encoder_pyramid.cpp — the weightless multi-scale Gaussian patch encoder (see encoder_pyramid.h).
#include "model/encoder_pyramid.h"

#include <fmt/format.h>

#include <algorithm>
#include <cmath>
#include <map>
#include <mutex>
#include <utility>

#include "base/check.h"
#include "model/preprocess.h"

namespace jwm {
namespace {

// (G, R) cell operator of one σ: row g is the mean, over the pixels of cell g = [g·R/G, (g+1)·R/G)
// (fractional coverage at the cell edges), of the normalized Gaussian centred on each pixel, with
// out-of-range pixels folded onto the edge (replicate border). Averaging over the cell rather than
// point-sampling its centre keeps a small object's feature energy independent of where it sits inside
// a cell, so distances do not ripple with the cell lattice.
std::vector<double> gauss_cell_matrix(int G, int R, double sigma) {
  std::vector<double> m(static_cast<size_t>(G) * R, 0.0);
  const int reach = static_cast<int>(std::ceil(4.0 * sigma));
  std::vector<double> g1(2 * reach + 1);
  double total = 0;
  for (int t = -reach; t <= reach; ++t) total += g1[t + reach] = std::exp(-t * t / (2.0 * sigma * sigma));
  const double cell = static_cast<double>(R) / G;
  for (int g = 0; g < G; ++g) {
    const double lo = g * cell, hi = (g + 1) * cell;
    for (int k = static_cast<int>(std::floor(lo)); k < static_cast<int>(std::ceil(hi)) && k < R; ++k) {
      const double cover = std::min<double>(k + 1, hi) - std::max<double>(k, lo);
      if (cover <= 0) continue;
      for (int t = -reach; t <= reach; ++t)
        m[static_cast<size_t>(g) * R + std::clamp(k + t, 0, R - 1)] += cover / cell * g1[t + reach] / total;
    }
  }
  return m;
}

// (G, in) = (G, R) · resize(R ← in): the whole axis operator for one σ.
std::vector<float> axis_operator(const PyramidConfig& c, double sigma, int in) {
  const int R = c.resolution, G = c.grid;
  const std::vector<double> gs = gauss_cell_matrix(G, R, sigma);
  std::vector<double> rz(static_cast<size_t>(R) * in, 0.0);  // (R, in)
  if (in == R) {
    for (int r = 0; r < R; ++r) rz[static_cast<size_t>(r) * in + r] = 1.0;
  } else {
    const ResampleTable t = resample_table(in > R ? ResampleMode::bilinear_aa : ResampleMode::bilinear, in, R);
    for (int r = 0; r < R; ++r)
      for (int64_t j = 0; j < t.taps; ++j) rz[static_cast<size_t>(r) * in + t.idx[r * t.taps + j]] += t.w[r * t.taps + j];
  }
  std::vector<float> op(static_cast<size_t>(G) * in, 0.0f);
  for (int g = 0; g < G; ++g)
    for (int x = 0; x < in; ++x) {
      double acc = 0;
      for (int r = 0; r < R; ++r) acc += gs[static_cast<size_t>(g) * R + r] * rz[static_cast<size_t>(r) * in + x];
      op[static_cast<size_t>(g) * in + x] = static_cast<float>(acc);
    }
  return op;
}

class PyramidEncoder final : public FrameEncoder {
 public:
  explicit PyramidEncoder(const PyramidConfig& c) : cfg_(c), id_(pyramid_identity(c)) {
    for (size_t s = 0; s < c.sigmas.size(); ++s)
      gains_.push_back(static_cast<float>(std::pow(c.sigmas[s] / c.sigmas[0], c.gain_power)));
  }
  const EncoderIdentity& identity() const override { return id_; }

  void encode(float* out, const uint8_t* rgb, int64_t B, int H, int W) override {
    JWM_CHECK(H > 0 && W > 0, "pyramid encoder: frame size must be positive, got {}x{}", H, W);
    const Ops& ops = ops_for(H, W);
    const int G = cfg_.grid, S = static_cast<int>(cfg_.sigmas.size()), E = 3 * S;
#pragma omp parallel for schedule(static)
    for (int64_t b = 0; b < B; ++b) {
      const uint8_t* img = rgb + b * static_cast<int64_t>(H) * W * 3;  // (H, W, 3)
      float* o = out + b * static_cast<int64_t>(G) * G * E;            // (G, G, E)
      std::vector<float> rows(static_cast<size_t>(G) * W * 3);        // (G, W, 3) for one σ
      for (int s = 0; s < S; ++s) {
        const float* wy = ops.y[s].data();  // (G, H)
        const float* wx = ops.x[s].data();  // (G, W)
        std::fill(rows.begin(), rows.end(), 0.0f);
        for (int gy = 0; gy < G; ++gy) {
          float* r = rows.data() + static_cast<size_t>(gy) * W * 3;
          for (int y = 0; y < H; ++y) {
            const float w = wy[gy * H + y] * (1.0f / 255.0f);
            if (w == 0.0f) continue;
            const uint8_t* src = img + static_cast<int64_t>(y) * W * 3;
            for (int i = 0; i < W * 3; ++i) r[i] += w * static_cast<float>(src[i]);
          }
        }
        for (int gy = 0; gy < G; ++gy)
          for (int gx = 0; gx < G; ++gx) {
            float acc[3] = {0, 0, 0};
            const float* r = rows.data() + static_cast<size_t>(gy) * W * 3;
            for (int x = 0; x < W; ++x) {
              const float w = wx[gx * W + x];
              acc[0] += w * r[x * 3];
              acc[1] += w * r[x * 3 + 1];
              acc[2] += w * r[x * 3 + 2];
            }
            float* t = o + (static_cast<int64_t>(gy) * G + gx) * E + s * 3;
            for (int c = 0; c < 3; ++c) t[c] = gains_[s] * (acc[c] - id_.mean[c]) / id_.std[c];
          }
      }
    }
  }

 private:
  struct Ops {
    std::vector<std::vector<float>> y, x;  // per σ: (G, H), (G, W)
  };
  const Ops& ops_for(int H, int W) {
    std::lock_guard<std::mutex> lock(mu_);
    auto it = ops_.find({H, W});
    if (it != ops_.end()) return it->second;
    Ops ops;
    for (float s : cfg_.sigmas) {
      ops.y.push_back(axis_operator(cfg_, s, H));
      ops.x.push_back(axis_operator(cfg_, s, W));
    }
    return ops_.emplace(std::make_pair(H, W), std::move(ops)).first->second;
  }

  PyramidConfig cfg_;
  EncoderIdentity id_;
  std::vector<float> gains_;
  std::mutex mu_;
  std::map<std::pair<int, int>, Ops> ops_;
};

}  // namespace

EncoderIdentity pyramid_identity(const PyramidConfig& c) {
  JWM_CHECK(c.resolution >= 4 && c.grid >= 1 && c.grid <= c.resolution,
            "pyramid encoder: need resolution >= 4 and 1 <= grid <= resolution, got resolution={} grid={}", c.resolution,
            c.grid);
  JWM_CHECK(!c.sigmas.empty(), "pyramid encoder: sigmas must not be empty");
  std::string sig;
  for (size_t i = 0; i < c.sigmas.size(); ++i) {
    JWM_CHECK(c.sigmas[i] > 0, "pyramid encoder: sigma {} must be positive", c.sigmas[i]);
    sig += fmt::format("{}{:g}", i ? "," : "", c.sigmas[i]);
  }
  EncoderIdentity id;
  id.name = "pyramid";
  id.weights_hash = fmt::format("builtin:pyramid:r{}:g{}:s{}:p{:g}", c.resolution, c.grid, sig, c.gain_power);
  id.resolution = c.resolution;
  id.grid_h = id.grid_w = c.grid;
  id.width = 3 * static_cast<int>(c.sigmas.size());
  return id;  // mean 0, std 1: features are in [0,1] pixel units times the scale gains
}

std::unique_ptr<FrameEncoder> pyramid_encoder_make(const PyramidConfig& c) { return std::make_unique<PyramidEncoder>(c); }

}  // namespace jwm
