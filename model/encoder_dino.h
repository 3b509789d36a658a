// encoder_dino.h — frozen DINOv2 / DINOv3 ViT encoders from Hugging Face model.safetensors, and the
// built-in random-init ViT ("random_vit"), all on the one shared block (model/vit.h).
// defines: DinoFamily, DinoArch, dino_arch, dino_arch_names, dino_encoder_make, RandomVitConfig,
//          random_vit_encoder_make, dino_expected_tensors, sha256_file_hex
//
// Output = final-LayerNorm patch tokens (B, N, E), CLS and register tokens dropped (torch.hub
// forward_features()["x_norm_patchtokens"], HF last_hidden_state[:, 1 + registers:]).
// Frames: x/255 → bilinear resize to resolution (align_corners=False, no antialias) → ImageNet mean/std.
//
// Parameter names (HF):
//   DINOv2 (Dinov2Model / Dinov2WithRegistersModel): embeddings.{cls_token, mask_token, register_tokens?,
//     position_embeddings, patch_embeddings.projection.{weight,bias}}, encoder.layer.N.{norm1, attention.
//     attention.{query,key,value}, attention.output.dense, layer_scale1.lambda1, norm2, mlp.fc1, mlp.fc2,
//     layer_scale2.lambda1}, layernorm.   Learned (1, 1 + M², E) position table, resampled to the grid.
//   DINOv3 (DINOv3ViTModel): embeddings.{cls_token, mask_token, register_tokens, patch_embeddings.
//     {weight,bias}}, layer.N.{norm1, attention.{q_proj, k_proj (no bias), v_proj, o_proj},
//     layer_scale1.lambda1, norm2, mlp.{up_proj, down_proj}, layer_scale2.lambda1}, norm.
//     No position table: 2-D RoPE on the patch tokens' q and k (periods from rope_theta, patch centres in
//     [-1, 1], rotate-half pairing), prefix tokens unrotated.
// q/k/v are fused at load into (3E, E) rows [q; k; v] for the shared block; a missing k bias is zero.
// Every expected tensor must be present with its exact shape and no other tensor may be present: the
// error names the file, the first offending tensor and both shapes.
#pragma once
#include <cstdint>
#include <memory>
#include <string>
#include <vector>

#include "base/sha256.h"  // sha256_file_hex
#include "model/encoder.h"
#include "model/preprocess.h"

namespace jwm {

enum class DinoFamily { dinov2, dinov3 };

struct DinoArch {
  std::string name;  // identity name, e.g. "dinov2_vits14_reg"
  DinoFamily family = DinoFamily::dinov2;
  int width = 0, depth = 0, heads = 0, mlp = 0, patch = 0, registers = 0;
  int pos_grid = 0;         // DINOv2: side M of the learned position table (37 for the 518-px checkpoints)
  double eps = 1e-6;        // LayerNorm eps (DINOv2 1e-6, DINOv3 1e-5)
  double rope_theta = 100;  // DINOv3
  int resolution = 224;     // default encoder input resolution
  PosInterp pos_interp = PosInterp::hub_offset;  // DINOv2 table resampling (see model/preprocess.h)
};

// Known checkpoints: dinov2_vit{s,b,l}14 (hub_offset), dinov2_vit{s,b,l}14_reg (size_antialias),
// dinov3_vitl16. A name may end in "@hub_offset", "@size" or "@size_antialias" to override the
// position-embedding convention (e.g. "dinov2_vits14@size" reproduces HF Dinov2Model exactly).
DinoArch dino_arch(const std::string& name);
std::vector<std::string> dino_arch_names();

// (name, shape) of every tensor the HF file of this architecture holds, in load order.
std::vector<std::pair<std::string, std::vector<int64_t>>> dino_expected_tensors(const DinoArch& a);

// resolution 0: a.resolution. Hashes the file (SHA-256) into identity().weights_hash.
std::unique_ptr<FrameEncoder> dino_encoder_make(const DinoArch& a, const std::string& weights_path, int resolution = 0);

// Built-in random-init ViT with a fixed seed: DINOv2 structure (CLS, learned-style table filled with 2-D
// sin-cos, LayerScale off), weights N(0, 1/fan_in), biases 0, LayerNorms 1/0.
struct RandomVitConfig {
  int resolution = 64, patch = 8, width = 64, depth = 4, heads = 4, mlp = 256;
  uint64_t seed = 0;
};
std::unique_ptr<FrameEncoder> random_vit_encoder_make(const RandomVitConfig& c);


}  // namespace jwm
