// encoder_pyramid.h — the built-in weightless frozen encoder "pyramid": multi-scale Gaussian patch features.
// defines: PyramidConfig, pyramid_identity, pyramid_encoder_make
//
// A frame is taken to [0,1], resized to resolution × resolution (torch bilinear, antialiased when
// shrinking), blurred with an isotropic Gaussian of each σ (pixels of that resolution, replicate border)
// and averaged over each cell of a grid × grid lattice. Token (gy, gx) holds E = |σ|·3 channels,
// channel e = s·3 + c (scale-major), multiplied by gain_s = (σ_s/σ_0)^gain_power (default 2) so the coarse scales,
// whose amplitude falls like 1/σ² for a small object, still move the distance when the object is far
// from the goal (docs/encoders.md has the measurement behind the defaults).
//
// Linear in the pixels, so each (scale, axis) is one precomputed (grid, H) matrix per input size:
// per frame 3·|σ|·grid·H·W multiply-adds, no weights, deterministic for any thread count.
#pragma once
#include <memory>
#include <vector>

#include "model/encoder.h"

namespace jwm {

struct PyramidConfig {
  int resolution = 64;                     // working resolution (Wall renders at 65)
  int grid = 8;                            // token grid is grid × grid
  std::vector<float> sigmas = {2, 4, 8, 16};  // px at `resolution`
  float gain_power = 2.0f;                 // gain_s = (σ_s/σ_0)^gain_power; 0 = plain blur (2: measured)
};

EncoderIdentity pyramid_identity(const PyramidConfig& c);
std::unique_ptr<FrameEncoder> pyramid_encoder_make(const PyramidConfig& c);

}  // namespace jwm
