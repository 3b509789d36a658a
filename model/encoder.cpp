// encoder.cpp — the frozen-encoder registry: name → FrameEncoder, and the identity line.
#include "model/encoder.h"

#include <fmt/format.h>
#include <fmt/ranges.h>

#include "model/check.h"
#include "model/encoder_pyramid.h"

namespace jwm {

std::string EncoderIdentity::describe() const {
  return fmt::format("{} (weights {}, {}x{} px, mean ({:g},{:g},{:g}), std ({:g},{:g},{:g}), tokens {}x{}, width {})", name,
                     weights_hash, resolution, resolution, mean[0], mean[1], mean[2], std[0], std[1], std[2], grid_h,
                     grid_w, width);
}

std::vector<std::string> encoder_names() { return {"pyramid"}; }

std::unique_ptr<FrameEncoder> encoder_make(const EncoderOptions& o) {
  if (o.name == "pyramid") {
    JWM_CHECK(o.weights.empty(), "encoder 'pyramid' is built in and takes no weight file, got '{}'", o.weights);
    PyramidConfig c;
    if (o.resolution > 0) c.resolution = o.resolution;
    return pyramid_encoder_make(c);
  }
  JWM_FAIL("unknown encoder '{}': expected one of {}", o.name, fmt::join(encoder_names(), ", "));
}

}  // namespace jwm
