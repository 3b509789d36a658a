// encoder.h — frozen frame encoders: RGB frames → patch-token features (B, N, E).
// defines: EncoderIdentity, FrameEncoder, encoder_make, encoder_names
//
// The trainer never runs an encoder: `jwm cache` encodes every frame once into a feature cache, which
// records identity() so training can refuse a cache built by another encoder (data/feature_cache.h).
#pragma once
#include <cstdint>
#include <memory>
#include <string>
#include <vector>

namespace jwm {

struct EncoderIdentity {
  std::string name;           // "pyramid", "dinov2_vits14", "dinov2_vits14_reg", "dinov3_vitl16", ...
  std::string weights_hash;   // hex SHA-256 of the weight file, or "builtin:<params>" for weightless encoders
  int resolution = 0;         // frames are resized to resolution × resolution before encoding
  float mean[3] = {0, 0, 0};  // per-channel normalization applied to [0,1] pixels
  float std[3] = {1, 1, 1};
  int grid_h = 0, grid_w = 0; // token grid, N = grid_h · grid_w
  int width = 0;              // E
  std::string describe() const;  // one line, for logs and mismatch messages
};

struct EncoderOptions {
  std::string name = "pyramid";  // encoder_names()
  std::string weights;           // path to a Hugging Face model.safetensors (DINO encoders)
  int resolution = 0;            // 0: the encoder's default
  int grid = 0;                  // pyramid only: token grid (grid × grid); 0: the default 8
};

class FrameEncoder {
 public:
  virtual ~FrameEncoder() = default;
  virtual const EncoderIdentity& identity() const = 0;
  // out (B, N, E) float32; rgb (B, H, W, 3) uint8, any H, W (resized as the reference preprocessing does).
  virtual void encode(float* out, const uint8_t* rgb, int64_t B, int H, int W) = 0;
};

// Throws jwm::Error naming the encoder/file and what was expected.
std::unique_ptr<FrameEncoder> encoder_make(const EncoderOptions& o);
std::vector<std::string> encoder_names();

}  // namespace jwm
