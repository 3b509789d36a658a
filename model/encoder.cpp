// encoder.cpp — the frozen-encoder registry: name → FrameEncoder, and the identity line.
#include "model/encoder.h"

#include <fmt/format.h>
#include <fmt/ranges.h>

#include "base/check.h"
#include "model/encoder_dino.h"
#include "model/encoder_pyramid.h"

namespace jwm {

std::string EncoderIdentity::describe() const {
  return fmt::format("{} (weights {}, {}x{} px, mean ({:g},{:g},{:g}), std ({:g},{:g},{:g}), tokens {}x{}, width {})", name,
                     weights_hash, resolution, resolution, mean[0], mean[1], mean[2], std[0], std[1], std[2], grid_h,
                     grid_w, width);
}

std::vector<std::string> encoder_names() {
  std::vector<std::string> n = {"pyramid", "random_vit"};
  for (const std::string& d : dino_arch_names()) n.push_back(d);
  return n;
}

std::unique_ptr<FrameEncoder> encoder_make(const EncoderOptions& o) {
  if (o.name == "pyramid" || o.name == "random_vit") {
    JWM_CHECK(o.weights.empty(), "encoder '{}' is built in and takes no weight file, got '{}'", o.name, o.weights);
    JWM_CHECK(o.grid == 0 || o.name == "pyramid", "encoder '{}' has a fixed token grid; --grid {} is for 'pyramid'",
              o.name, o.grid);
    if (o.name == "pyramid") {
      PyramidConfig c;
      if (o.resolution > 0) c.resolution = o.resolution;
      if (o.grid > 0) c.grid = o.grid;
      return pyramid_encoder_make(c);
    }
    RandomVitConfig c;
    if (o.resolution > 0) c.resolution = o.resolution;
    return random_vit_encoder_make(c);
  }
  JWM_CHECK(o.grid == 0, "encoder '{}' has a fixed token grid; --grid {} is for 'pyramid'", o.name, o.grid);
  if (o.name.rfind("dino", 0) == 0) return dino_encoder_make(dino_arch(o.name), o.weights, o.resolution);
  JWM_FAIL("unknown encoder '{}': expected one of {} (DINOv2 names may end in @hub_offset, @size or @size_antialias)",
           o.name, fmt::join(encoder_names(), ", "));
}

}  // namespace jwm
