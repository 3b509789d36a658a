// params.cpp — the predictor's parameter table, pointer carving and reference initialization.
#include "model/params.h"

#include <cmath>
#include <random>

#include "base/check.h"
#include "base/size_check.h"

namespace jwm {

const ParamEntry* ParamTable::find(const std::string& name) const {
  for (const auto& e : entries)
    if (e.name == name) return &e;
  return nullptr;
}
const ParamEntry& ParamTable::at(const std::string& name) const {
  const ParamEntry* e = find(name);
  JWM_CHECK(e, "parameter '{}' is not in the table of this model", name);
  return *e;
}

ParamTable predictor_param_table(const PredictorConfig& c) {
  ParamTable t;
  auto add = [&](const std::string& name, std::vector<int64_t> shape) {
    ParamEntry e;
    e.name = name;
    e.shape = std::move(shape);
    e.numel = 1;
    for (auto s : e.shape) e.numel = size_mul(e.numel, s, "predictor parameter " + name);
    e.offset = t.total;
    e.decay = e.shape.size() >= 2 && name.find("bias") == std::string::npos;
    t.total = size_add(t.total, e.numel, "predictor parameter count");
    t.entries.push_back(std::move(e));
  };
  const int64_t D = c.D, F = c.F;
  if (c.proprio != ProprioMode::none) {
    add("proprio_encoder.patch_embed.weight", {c.proprio_embed_dim, c.proprio_dim, 1});
    add("proprio_encoder.patch_embed.bias", {c.proprio_embed_dim});
  }
  add("predictor_embed.weight", {c.embed_dim, c.encoder_dim});
  add("predictor_embed.bias", {c.embed_dim});
  add("action_encoder.weight", {c.Aout, c.action_dim});
  add("action_encoder.bias", {c.Aout});
  for (int64_t i = 0; i < c.depth; ++i) {
    const std::string p = "predictor_blocks." + std::to_string(i) + ".";
    t.block_begin.push_back(t.total);
    add(p + "norm1.weight", {D});
    add(p + "norm1.bias", {D});
    add(p + "attn.qkv.weight", {3 * D, D});
    add(p + "attn.qkv.bias", {3 * D});
    add(p + "attn.proj.weight", {D, D});
    add(p + "attn.proj.bias", {D});
    add(p + "norm2.weight", {D});
    add(p + "norm2.bias", {D});
    add(p + "mlp.fc1.weight", {F, D});
    add(p + "mlp.fc1.bias", {F});
    add(p + "mlp.fc2.weight", {D, F});
    add(p + "mlp.fc2.bias", {D});
    if (c.cond == Cond::adaln) {
      add(p + "adaLN_modulation.1.weight", {6 * D, D});
      add(p + "adaLN_modulation.1.bias", {6 * D});
    }
    if (i == 0) {  // all blocks are alike: bound the whole arena before building depth − 1 more rows
      const std::string what = "predictor parameters (" + predictor_config_describe(c) + ")";
      const int64_t all = size_add(t.total, size_mul(c.depth - 1, t.total - t.block_begin[0], what), what);
      memory_check(4.0 * double(all), what);
    }
  }
  t.block_begin.push_back(t.total);
  add("predictor_norm.weight", {D});
  add("predictor_norm.bias", {D});
  add("predictor_proj.weight", {c.encoder_dim, c.embed_dim});
  add("predictor_proj.bias", {c.encoder_dim});
  return t;
}

template <class T>
PredictorParams<T> predictor_point_params(const PredictorConfig& c, const ParamTable& t, T* arena) {
  auto at = [&](const std::string& n) { return arena + t.at(n).offset; };
  PredictorParams<T> p{};
  if (c.proprio != ProprioMode::none) {
    p.prop_w = at("proprio_encoder.patch_embed.weight");
    p.prop_b = at("proprio_encoder.patch_embed.bias");
  }
  p.embed_w = at("predictor_embed.weight");
  p.embed_b = at("predictor_embed.bias");
  p.act_w = at("action_encoder.weight");
  p.act_b = at("action_encoder.bias");
  for (int64_t i = 0; i < c.depth; ++i) {
    const std::string s = "predictor_blocks." + std::to_string(i) + ".";
    BlockParams<T> b{};
    b.norm1_w = at(s + "norm1.weight");
    b.norm1_b = at(s + "norm1.bias");
    b.qkv_w = at(s + "attn.qkv.weight");
    b.qkv_b = at(s + "attn.qkv.bias");
    b.proj_w = at(s + "attn.proj.weight");
    b.proj_b = at(s + "attn.proj.bias");
    b.norm2_w = at(s + "norm2.weight");
    b.norm2_b = at(s + "norm2.bias");
    b.fc1_w = at(s + "mlp.fc1.weight");
    b.fc1_b = at(s + "mlp.fc1.bias");
    b.fc2_w = at(s + "mlp.fc2.weight");
    b.fc2_b = at(s + "mlp.fc2.bias");
    if (c.cond == Cond::adaln) {
      b.mod_w = at(s + "adaLN_modulation.1.weight");
      b.mod_b = at(s + "adaLN_modulation.1.bias");
    }
    p.blocks.push_back(b);
  }
  p.norm_w = at("predictor_norm.weight");
  p.norm_b = at("predictor_norm.bias");
  p.proj_w = at("predictor_proj.weight");
  p.proj_b = at("predictor_proj.bias");
  return p;
}
template PredictorParams<float> predictor_point_params(const PredictorConfig&, const ParamTable&, float*);
template PredictorParams<double> predictor_point_params(const PredictorConfig&, const ParamTable&, double*);

void predictor_init_params(const PredictorConfig& c, const ParamTable& t, float* arena, uint64_t seed) {
  std::mt19937_64 rng(seed);
  auto normal = [&](float* p, int64_t n, double std) {
    // torch trunc_normal_ with absolute bounds ±2: at std 0.02/0.2 a resample never happens in practice,
    // but keep the bound so the distribution is the same.
    std::normal_distribution<double> d(0.0, std);
    for (int64_t i = 0; i < n; ++i) {
      double v;
      do v = d(rng);
      while (v < -2.0 || v > 2.0);
      p[i] = float(v);
    }
  };
  for (const auto& e : t.entries) {
    float* p = arena + e.offset;
    const std::string& n = e.name;
    const bool is_norm = n.find("norm") != std::string::npos && n.find("patch_embed") == std::string::npos;
    if (n.rfind("proprio_encoder.", 0) == 0) {
      // torch Conv1d default: kaiming-uniform(a=√5) → U(±1/√fan_in) for weight and bias
      std::uniform_real_distribution<double> u(-1.0 / std::sqrt(double(c.proprio_dim)),
                                               1.0 / std::sqrt(double(c.proprio_dim)));
      for (int64_t i = 0; i < e.numel; ++i) p[i] = float(u(rng));
    } else if (is_norm) {
      const bool w = n.size() > 7 && n.compare(n.size() - 7, 7, ".weight") == 0;
      for (int64_t i = 0; i < e.numel; ++i) p[i] = w ? 1.0f : 0.0f;
    } else if (n.find(".bias") != std::string::npos) {
      for (int64_t i = 0; i < e.numel; ++i) p[i] = 0.0f;
    } else if (n.find("adaLN_modulation") != std::string::npos) {
      if (c.adaln_init_std > 0) normal(p, e.numel, c.adaln_init_std);
      else for (int64_t i = 0; i < e.numel; ++i) p[i] = 0.0f;
    } else {
      normal(p, e.numel, 0.02);
    }
  }
  // _rescale_blocks: block ℓ = 1..depth divides attn.proj and mlp.fc2 weights by √(2ℓ)
  for (int64_t i = 0; i < c.depth; ++i) {
    const double s = std::sqrt(2.0 * double(i + 1));
    for (const char* k : {"attn.proj.weight", "mlp.fc2.weight"}) {
      const ParamEntry& e = t.at("predictor_blocks." + std::to_string(i) + "." + k);
      for (int64_t j = 0; j < e.numel; ++j) arena[e.offset + j] = float(double(arena[e.offset + j]) / s);
    }
  }
}

}  // namespace jwm
