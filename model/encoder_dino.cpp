// encoder_dino.cpp — DINOv2/DINOv3 HF checkpoint loading and forward, and the built-in random ViT.
#include "model/encoder_dino.h"

#include "model/block.h"

#include <fmt/format.h>
#include <fmt/ranges.h>

#include <algorithm>
#include <array>
#include <cmath>
#include <cstdio>
#include <cstring>
#include <numbers>

#include "base/check.h"
#include "base/rng.h"
#include "model/layers.h"
#include "model/matmul.h"
#include "model/safetensors.h"
#include "model/vit.h"

namespace jwm {
namespace {

// ---------------------------------------------------------------------------------------------------------

struct LayerW {
  std::vector<float> n1w, n1b, qkvw, qkvb, projw, projb, ls1, n2w, n2b, fc1w, fc1b, fc2w, fc2b, ls2;
};

struct DinoWeights {
  std::vector<float> cls, reg, pos, patchw, patchb, normw, normb;  // pos (1 + M², E) for DINOv2 only
  std::vector<LayerW> layers;
  bool layerscale = true;
};

std::string layer_prefix(const DinoArch& a, int i) {
  return a.family == DinoFamily::dinov2 ? fmt::format("encoder.layer.{}.", i) : fmt::format("layer.{}.", i);
}

class DinoEncoder final : public FrameEncoder {
 public:
  DinoEncoder(const DinoArch& a, DinoWeights w, EncoderIdentity id) : a_(a), w_(std::move(w)), id_(std::move(id)) {
    JWM_CHECK(a_.width % a_.heads == 0, "encoder {}: width {} not divisible by heads {}", a_.name, a_.width, a_.heads);
    const int R = id_.resolution;
    JWM_CHECK(R >= a_.patch, "encoder {}: resolution {} is smaller than the patch size {}", a_.name, R, a_.patch);
    gh_ = gw_ = R / a_.patch;
    N_ = gh_ * gw_;
    L_ = 1 + a_.registers + N_;
    const int64_t D = a_.width;
    if (a_.family == DinoFamily::dinov2) {
      const int64_t M = a_.pos_grid;
      pos_patch_.resize(N_ * D);  // (N, E) resampled once: the resolution is fixed per encoder
      pos_embed_interpolate(pos_patch_.data(), w_.pos.data() + D, M, gh_, gw_, D, a_.pos_interp);
    } else {
      rope_tables();
    }
  }
  const EncoderIdentity& identity() const override { return id_; }

  void encode(float* out, const uint8_t* rgb, int64_t B, int H, int W) override {
    JWM_CHECK(H > 0 && W > 0, "encoder {}: frame size must be positive, got {}x{}", a_.name, H, W);
    // One frame per forward: every matmul then has the same shape (M = L token rows) whatever B is, so a frame's
    // features cannot depend on the frames that share its call (oneDNN's AVX2 kernels sum differently for
    // other M; the feature cache splits frames over ranks and must be identical for any split).
    const int64_t chunk = 1;
    for (int64_t b0 = 0; b0 < B; b0 += chunk) {
      const int64_t Bc = std::min(chunk, B - b0);
      forward(out + b0 * N_ * a_.width, rgb + b0 * static_cast<int64_t>(H) * W * 3, Bc, H, W);
    }
  }

 private:
  void rope_tables() {
    // HF DINOv3ViTRopePositionEmbedding: inv_freq_j = θ^(−4j/Dh), j < Dh/4; patch centre coords in [−1, 1]
    // (y, x); angle = 2π·coord·inv_freq laid out [y freqs | x freqs], tiled twice to Dh.
    const int64_t Dh = a_.width / a_.heads, Q = Dh / 4;
    JWM_CHECK(Dh % 4 == 0, "encoder {}: DINOv3 RoPE needs a head width divisible by 4, got {}", a_.name, Dh);
    rope_cos_.resize(N_ * Dh);
    rope_sin_.resize(N_ * Dh);
    for (int64_t r = 0; r < gh_; ++r)
      for (int64_t c = 0; c < gw_; ++c) {
        const float coord[2] = {2.0f * ((static_cast<float>(r) + 0.5f) / static_cast<float>(gh_)) - 1.0f,
                                2.0f * ((static_cast<float>(c) + 0.5f) / static_cast<float>(gw_)) - 1.0f};
        float* cs = rope_cos_.data() + (r * gw_ + c) * Dh;
        float* sn = rope_sin_.data() + (r * gw_ + c) * Dh;
        for (int ax = 0; ax < 2; ++ax)
          for (int64_t j = 0; j < Q; ++j) {
            const float inv = 1.0f / std::pow(static_cast<float>(a_.rope_theta), static_cast<float>(j) * 4.0f / Dh);
            const float ang = 2.0f * static_cast<float>(std::numbers::pi) * coord[ax] * inv;
            for (int rep = 0; rep < 2; ++rep) {
              cs[rep * 2 * Q + ax * Q + j] = std::cos(ang);
              sn[rep * 2 * Q + ax * Q + j] = std::sin(ang);
            }
          }
      }
  }

  // In place on q or k (B, H, L, Dh): the patch rows (after the 1 + registers prefix) rotated by
  // x·cos + rotate_half(x)·sin, rotate_half(x) = [−x₂, x₁] over the two halves of the head.
  void rope_apply(float* x, int64_t B) const {
    const int64_t H = a_.heads, Dh = a_.width / H, half = Dh / 2, P = 1 + a_.registers;
#pragma omp parallel for collapse(2) schedule(static)
    for (int64_t bh = 0; bh < B * H; ++bh)
      for (int64_t n = 0; n < N_; ++n) {
        float* v = x + (bh * L_ + P + n) * Dh;
        const float* cs = rope_cos_.data() + n * Dh;
        const float* sn = rope_sin_.data() + n * Dh;
        float tmp[1024];
        for (int64_t j = 0; j < Dh; ++j) tmp[j] = v[j];
        for (int64_t j = 0; j < half; ++j) {
          v[j] = tmp[j] * cs[j] - tmp[j + half] * sn[j];
          v[j + half] = tmp[j + half] * cs[j + half] + tmp[j] * sn[j + half];
        }
      }
  }

  // DINOv3 runs the shared block (Note [One transformer block], model/block.h) with its own 2-D patch
  // RoPE applied to q and k through a QkRotate hook.
  static void rope_hook(const void* self, float* x, int64_t B) { static_cast<const DinoEncoder*>(self)->rope_apply(x, B); }

  void forward(float* out, const uint8_t* rgb, int64_t B, int H, int W) {
    const int64_t D = a_.width, p = a_.patch, R = id_.resolution, K = 3 * p * p, M = B * L_;
    pix_.resize(B * 3 * R * R);       // (B, 3, R, R)
    cols_.resize(B * N_ * K);         // (B·N, 3·p·p) patches in Conv2d weight order (c, ky, kx)
    emb_.resize(B * N_ * D);          // (B·N, E)
    x_.resize(M * D);                 // (B, L, E) tokens [cls, registers, patches]
#pragma omp parallel for schedule(static)
    for (int64_t b = 0; b < B; ++b)
      preprocess_frame(pix_.data() + b * 3 * R * R, rgb + b * static_cast<int64_t>(H) * W * 3, H, W, static_cast<int>(R),
                       id_.mean, id_.std);
#pragma omp parallel for collapse(2) schedule(static)
    for (int64_t b = 0; b < B; ++b)
      for (int64_t n = 0; n < N_; ++n) {
        const int64_t py = n / gw_, px = n % gw_;
        float* dst = cols_.data() + (b * N_ + n) * K;
        for (int64_t c = 0; c < 3; ++c)
          for (int64_t ky = 0; ky < p; ++ky) {
            const float* src = pix_.data() + ((b * 3 + c) * R + py * p + ky) * R + px * p;
            std::copy(src, src + p, dst + (c * p + ky) * p);
          }
      }
    linear_forward(mm_, emb_.data(), cols_.data(), w_.patchw.data(), w_.patchb.data(), B * N_, K, D);
    const bool v2 = a_.family == DinoFamily::dinov2;
    for (int64_t b = 0; b < B; ++b) {
      float* xb = x_.data() + b * L_ * D;
      for (int64_t j = 0; j < D; ++j) xb[j] = w_.cls[j] + (v2 ? w_.pos[j] : 0.0f);
      std::copy(w_.reg.begin(), w_.reg.end(), xb + D);  // registers carry no position
      float* xp = xb + (1 + a_.registers) * D;
      const float* e = emb_.data() + b * N_ * D;
      for (int64_t i = 0; i < N_ * D; ++i) xp[i] = e[i] + (v2 ? pos_patch_[i] : 0.0f);
    }
    const int64_t F = a_.mlp, Hh = a_.heads;
    s3_.resize(vit_block_scratch_floats(B, 1, L_, D, Hh, F, false));
    const QkRotate v3_rope{&DinoEncoder::rope_hook, this};
    for (const LayerW& l : w_.layers) {
      // DINOv3 always has LayerScale; DINOv2 checkpoints may not
      const bool ls = !v2 || w_.layerscale;
      VitBlockWeights bw{l.n1w.data(), l.n1b.data(), l.qkvw.data(), l.qkvb.data(), l.projw.data(), l.projb.data(),
                         ls ? l.ls1.data() : nullptr, l.n2w.data(), l.n2b.data(), l.fc1w.data(),
                         l.fc1b.data(), l.fc2w.data(), l.fc2b.data(), ls ? l.ls2.data() : nullptr};
      vit_block_infer(mm_, x_.data(), s3_.data(), bw, B, 1, L_, D, Hh, F, a_.eps, false, nullptr,
                      v2 ? nullptr : &v3_rope);
    }
    // Final norm on the patch rows only (LayerNorm is per token, so this equals norm-then-slice).
    std::vector<float> mean(N_), rstd(N_);
    for (int64_t b = 0; b < B; ++b)
      layernorm_forward(out + b * N_ * D, mean.data(), rstd.data(), x_.data() + (b * L_ + 1 + a_.registers) * D,
                        w_.normw.data(), w_.normb.data(), N_, D, a_.eps);
  }

  DinoArch a_;
  DinoWeights w_;
  EncoderIdentity id_;
  MatmulCtx mm_;
  int64_t gh_ = 0, gw_ = 0, N_ = 0, L_ = 0;
  std::vector<float> pos_patch_, rope_cos_, rope_sin_;
  std::vector<float> pix_, cols_, emb_, x_, s3_;
};

EncoderIdentity dino_identity(const DinoArch& a, int resolution, std::string hash) {
  EncoderIdentity id;
  id.name = a.name;  // a position-convention override is part of the name ("dinov2_vits14@size")
  id.weights_hash = std::move(hash);
  id.resolution = resolution > 0 ? resolution : a.resolution;
  const float mean[3] = {0.485f, 0.456f, 0.406f}, std_[3] = {0.229f, 0.224f, 0.225f};
  for (int c = 0; c < 3; ++c) id.mean[c] = mean[c], id.std[c] = std_[c];
  id.grid_h = id.grid_w = id.resolution / a.patch;
  id.width = a.width;
  return id;
}

}  // namespace


std::vector<std::string> dino_arch_names() {
  return {"dinov2_vits14", "dinov2_vitb14", "dinov2_vitl14", "dinov2_vits14_reg", "dinov2_vitb14_reg", "dinov2_vitl14_reg",
          "dinov3_vitl16"};
}

DinoArch dino_arch(const std::string& full) {
  const size_t at = full.find('@');
  const std::string name = full.substr(0, at);
  DinoArch a;
  a.name = full;
  auto v2 = [&](int w, int d, int h, bool reg) {
    a.family = DinoFamily::dinov2;
    a.width = w, a.depth = d, a.heads = h, a.mlp = 4 * w, a.patch = 14, a.registers = reg ? 4 : 0;
    a.pos_grid = 37, a.eps = 1e-6, a.resolution = 224;
    // torch.hub: no-register models interpolate with the +0.1 offset, register models with size + antialias.
    a.pos_interp = reg ? PosInterp::size_antialias : PosInterp::hub_offset;
  };
  if (name == "dinov2_vits14") v2(384, 12, 6, false);
  else if (name == "dinov2_vitb14") v2(768, 12, 12, false);
  else if (name == "dinov2_vitl14") v2(1024, 24, 16, false);
  else if (name == "dinov2_vits14_reg") v2(384, 12, 6, true);
  else if (name == "dinov2_vitb14_reg") v2(768, 12, 12, true);
  else if (name == "dinov2_vitl14_reg") v2(1024, 24, 16, true);
  else if (name == "dinov3_vitl16") {
    a.family = DinoFamily::dinov3;
    a.width = 1024, a.depth = 24, a.heads = 16, a.mlp = 4096, a.patch = 16, a.registers = 4;
    a.pos_grid = 0, a.eps = 1e-5, a.rope_theta = 100, a.resolution = 256;
  } else {
    JWM_FAIL("unknown DINO encoder '{}': expected one of {}", full, fmt::join(dino_arch_names(), ", "));
  }
  if (at != std::string::npos) {
    JWM_CHECK(a.family == DinoFamily::dinov2, "encoder '{}': only DINOv2 has a position table to interpolate", full);
    a.pos_interp = pos_interp_parse(full.substr(at + 1));
  }
  return a;
}

std::vector<std::pair<std::string, std::vector<int64_t>>> dino_expected_tensors(const DinoArch& a) {
  const int64_t D = a.width, F = a.mlp, p = a.patch;
  std::vector<std::pair<std::string, std::vector<int64_t>>> t;
  if (a.family == DinoFamily::dinov2) {
    t.push_back({"embeddings.cls_token", {1, 1, D}});
    t.push_back({"embeddings.mask_token", {1, D}});
    if (a.registers) t.push_back({"embeddings.register_tokens", {1, a.registers, D}});
    t.push_back({"embeddings.position_embeddings", {1, 1 + static_cast<int64_t>(a.pos_grid) * a.pos_grid, D}});
    t.push_back({"embeddings.patch_embeddings.projection.weight", {D, 3, p, p}});
    t.push_back({"embeddings.patch_embeddings.projection.bias", {D}});
    for (int i = 0; i < a.depth; ++i) {
      const std::string l = layer_prefix(a, i);
      for (const char* n : {"norm1", "norm2"}) {
        t.push_back({l + n + ".weight", {D}});
        t.push_back({l + n + ".bias", {D}});
      }
      for (const char* n : {"query", "key", "value"}) {
        t.push_back({l + "attention.attention." + n + ".weight", {D, D}});
        t.push_back({l + "attention.attention." + n + ".bias", {D}});
      }
      t.push_back({l + "attention.output.dense.weight", {D, D}});
      t.push_back({l + "attention.output.dense.bias", {D}});
      t.push_back({l + "layer_scale1.lambda1", {D}});
      t.push_back({l + "layer_scale2.lambda1", {D}});
      t.push_back({l + "mlp.fc1.weight", {F, D}});
      t.push_back({l + "mlp.fc1.bias", {F}});
      t.push_back({l + "mlp.fc2.weight", {D, F}});
      t.push_back({l + "mlp.fc2.bias", {D}});
    }
    t.push_back({"layernorm.weight", {D}});
    t.push_back({"layernorm.bias", {D}});
  } else {
    t.push_back({"embeddings.cls_token", {1, 1, D}});
    t.push_back({"embeddings.mask_token", {1, 1, D}});
    t.push_back({"embeddings.register_tokens", {1, a.registers, D}});
    t.push_back({"embeddings.patch_embeddings.weight", {D, 3, p, p}});
    t.push_back({"embeddings.patch_embeddings.bias", {D}});
    for (int i = 0; i < a.depth; ++i) {
      const std::string l = layer_prefix(a, i);
      for (const char* n : {"norm1", "norm2"}) {
        t.push_back({l + n + ".weight", {D}});
        t.push_back({l + n + ".bias", {D}});
      }
      t.push_back({l + "attention.q_proj.weight", {D, D}});
      t.push_back({l + "attention.q_proj.bias", {D}});
      t.push_back({l + "attention.k_proj.weight", {D, D}});
      t.push_back({l + "attention.v_proj.weight", {D, D}});
      t.push_back({l + "attention.v_proj.bias", {D}});
      t.push_back({l + "attention.o_proj.weight", {D, D}});
      t.push_back({l + "attention.o_proj.bias", {D}});
      t.push_back({l + "layer_scale1.lambda1", {D}});
      t.push_back({l + "layer_scale2.lambda1", {D}});
      t.push_back({l + "mlp.up_proj.weight", {F, D}});
      t.push_back({l + "mlp.up_proj.bias", {F}});
      t.push_back({l + "mlp.down_proj.weight", {D, F}});
      t.push_back({l + "mlp.down_proj.bias", {D}});
    }
    t.push_back({"norm.weight", {D}});
    t.push_back({"norm.bias", {D}});
  }
  return t;
}

std::unique_ptr<FrameEncoder> dino_encoder_make(const DinoArch& a, const std::string& path, int resolution) {
  JWM_CHECK(!path.empty(), "encoder '{}' needs a Hugging Face model.safetensors weight file (--weights)", a.name);
  SafetensorsFile f(path);
  const auto expected = dino_expected_tensors(a);
  for (const auto& [name, shape] : expected) {
    const StTensor* t = f.find(name);
    JWM_CHECK(t, "{}: tensor '{}' missing: expected shape {} for encoder {}", path, name, st_shape_str(shape), a.name);
    JWM_CHECK(t->shape == shape, "{}: tensor '{}' has shape {}, expected {} for encoder {}", path, name,
              st_shape_str(t->shape), st_shape_str(shape), a.name);
  }
  for (const StTensor& t : f.tensors()) {
    bool known = false;
    for (const auto& e : expected) known = known || e.first == t.name;
    JWM_CHECK(known, "{}: unexpected tensor '{}' (shape {}) for encoder {}: is this another architecture?", path, t.name,
              st_shape_str(t.shape), a.name);
  }
  const int64_t D = a.width, F = a.mlp, p = a.patch;
  auto rd = [&](const std::string& name, std::vector<int64_t> shape) {
    int64_t n = 1;
    for (int64_t s : shape) n *= s;
    std::vector<float> v(n);
    f.read_f32(name, v.data(), shape);
    return v;
  };
  DinoWeights w;
  const bool v2 = a.family == DinoFamily::dinov2;
  w.cls = rd("embeddings.cls_token", {1, 1, D});
  if (a.registers) w.reg = rd("embeddings.register_tokens", {1, a.registers, D});
  if (v2) {
    w.pos = rd("embeddings.position_embeddings", {1, 1 + static_cast<int64_t>(a.pos_grid) * a.pos_grid, D});
    w.patchw = rd("embeddings.patch_embeddings.projection.weight", {D, 3, p, p});
    w.patchb = rd("embeddings.patch_embeddings.projection.bias", {D});
  } else {
    w.patchw = rd("embeddings.patch_embeddings.weight", {D, 3, p, p});
    w.patchb = rd("embeddings.patch_embeddings.bias", {D});
  }
  for (int i = 0; i < a.depth; ++i) {
    const std::string l = layer_prefix(a, i);
    LayerW lw;
    lw.n1w = rd(l + "norm1.weight", {D});
    lw.n1b = rd(l + "norm1.bias", {D});
    lw.n2w = rd(l + "norm2.weight", {D});
    lw.n2b = rd(l + "norm2.bias", {D});
    lw.qkvw.resize(3 * D * D);
    lw.qkvb.assign(3 * D, 0.0f);
    const char* qkv2[3] = {"attention.attention.query", "attention.attention.key", "attention.attention.value"};
    const char* qkv3[3] = {"attention.q_proj", "attention.k_proj", "attention.v_proj"};
    for (int j = 0; j < 3; ++j) {
      const std::string base = l + (v2 ? qkv2[j] : qkv3[j]);
      f.read_f32(base + ".weight", lw.qkvw.data() + j * D * D, {D, D});
      if (v2 || j != 1) f.read_f32(base + ".bias", lw.qkvb.data() + j * D, {D});  // DINOv3 key: no bias
    }
    const std::string o = l + (v2 ? "attention.output.dense" : "attention.o_proj");
    lw.projw = rd(o + ".weight", {D, D});
    lw.projb = rd(o + ".bias", {D});
    lw.ls1 = rd(l + "layer_scale1.lambda1", {D});
    lw.ls2 = rd(l + "layer_scale2.lambda1", {D});
    const std::string up = l + (v2 ? "mlp.fc1" : "mlp.up_proj"), down = l + (v2 ? "mlp.fc2" : "mlp.down_proj");
    lw.fc1w = rd(up + ".weight", {F, D});
    lw.fc1b = rd(up + ".bias", {F});
    lw.fc2w = rd(down + ".weight", {D, F});
    lw.fc2b = rd(down + ".bias", {D});
    w.layers.push_back(std::move(lw));
  }
  w.normw = rd(v2 ? "layernorm.weight" : "norm.weight", {D});
  w.normb = rd(v2 ? "layernorm.bias" : "norm.bias", {D});
  EncoderIdentity id = dino_identity(a, resolution, sha256_file_hex(path));
  return std::make_unique<DinoEncoder>(a, std::move(w), std::move(id));
}

std::unique_ptr<FrameEncoder> random_vit_encoder_make(const RandomVitConfig& c) {
  JWM_CHECK(c.resolution % c.patch == 0 && c.width % c.heads == 0 && c.width % 4 == 0,
            "random_vit: need resolution % patch == 0, width % heads == 0 and width % 4 == 0 (got {} {} {} {})",
            c.resolution, c.patch, c.width, c.heads);
  DinoArch a;
  a.name = "random_vit";
  a.family = DinoFamily::dinov2;
  a.width = c.width, a.depth = c.depth, a.heads = c.heads, a.mlp = c.mlp, a.patch = c.patch, a.registers = 0;
  a.pos_grid = c.resolution / c.patch, a.eps = 1e-6, a.resolution = c.resolution;
  const int64_t D = c.width, F = c.mlp, K = 3 * c.patch * c.patch, G = a.pos_grid;
  uint64_t rng = c.seed * 0x2545F4914F6CDD1DULL + 1;
  auto randn = [&](int64_t n, int64_t fan_in) {
    std::vector<float> v(n);
    const double s = 1.0 / std::sqrt(static_cast<double>(fan_in));
    for (auto& x : v) x = static_cast<float>(s * rng_normal(rng));
    return v;
  };
  DinoWeights w;
  w.layerscale = false;
  w.cls = randn(D, D);
  w.patchw = randn(D * K, K);
  w.patchb.assign(D, 0.0f);
  // Fixed 2-D sin-cos table (row half, column half), CLS row zero: position without learned weights.
  w.pos.assign((1 + G * G) * D, 0.0f);
  const int64_t q = D / 4;
  for (int64_t r = 0; r < G; ++r)
    for (int64_t col = 0; col < G; ++col) {
      float* e = w.pos.data() + (1 + r * G + col) * D;
      for (int64_t i = 0; i < q; ++i) {
        const double om = std::pow(10000.0, -static_cast<double>(i) / q);
        e[i] = static_cast<float>(std::sin(r * om));
        e[q + i] = static_cast<float>(std::cos(r * om));
        e[2 * q + i] = static_cast<float>(std::sin(col * om));
        e[3 * q + i] = static_cast<float>(std::cos(col * om));
      }
    }
  for (int i = 0; i < c.depth; ++i) {
    LayerW l;
    l.n1w.assign(D, 1.0f), l.n1b.assign(D, 0.0f), l.n2w.assign(D, 1.0f), l.n2b.assign(D, 0.0f);
    l.qkvw = randn(3 * D * D, D), l.qkvb.assign(3 * D, 0.0f);
    l.projw = randn(D * D, D), l.projb.assign(D, 0.0f);
    l.fc1w = randn(F * D, D), l.fc1b.assign(F, 0.0f);
    l.fc2w = randn(D * F, F), l.fc2b.assign(D, 0.0f);
    w.layers.push_back(std::move(l));
  }
  w.normw.assign(D, 1.0f), w.normb.assign(D, 0.0f);
  // v2: the weights are drawn by base/rng.h's rng_normal (v1 had its own Box–Muller stream, other numbers), so a
  // feature cache of v1 weights is not taken for this encoder's
  EncoderIdentity id = dino_identity(a, c.resolution, fmt::format("builtin:random_vit:v2:r{}:p{}:w{}:d{}:h{}:f{}:seed{}",
                                                                  c.resolution, c.patch, c.width, c.depth, c.heads,
                                                                  c.mlp, c.seed));
  return std::make_unique<DinoEncoder>(a, std::move(w), std::move(id));
}

}  // namespace jwm
