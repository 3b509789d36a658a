// preprocess.h — frame preprocessing and position-embedding resampling, bit-for-bit in the conventions of
// torch.nn.functional.interpolate (torch 1.13 CPU kernels), so features match the PyTorch pipelines.
// defines: ResampleMode, ResampleTable, resample_table, resample_apply, preprocess_frame, PosInterp,
//          pos_interp_name, pos_embed_interpolate
//
// Every resize here is separable: one (out, taps) table per axis, applied rows then columns. Tables:
//   bilinear     align_corners=False, antialias=False: src = (d+0.5)·s − 0.5 clamped at 0, two taps.
//   bicubic      align_corners=False, antialias=False: Keys cubic with A = −0.75, four taps, indices clamped.
//   *_aa         antialias=True: the filter (triangle / Keys A = −0.5) widened by s when downsampling
//                (s > 1), centre s·(d+0.5), weights normalized to sum 1 (PIL-style, as torch's _aa kernels).
// s is in/out for the size form and 1/scale_factor for the scale_factor form (torch passes the given
// factor through when recompute_scale_factor is unset: the "+0.1 offset" of torch.hub DINOv2 lives there).
#pragma once
#include <cstdint>
#include <string>
#include <vector>

namespace jwm {

enum class ResampleMode { bilinear, bicubic, bilinear_aa, bicubic_aa };

struct ResampleTable {
  int64_t in = 0, out = 0, taps = 0;
  std::vector<int32_t> idx;  // (out, taps) source indices, always in [0, in)
  std::vector<float> w;      // (out, taps) weights (padding taps have weight 0)
};

// scale_factor > 0: torch's scale_factor form (out must be floor(in·scale_factor), checked);
// scale_factor == 0: the size form.
ResampleTable resample_table(ResampleMode mode, int64_t in, int64_t out, double scale_factor = 0);

// out (C, OH, OW) = ty ⊗ tx applied to inp (C, IH, IW); rows first, like the separable torch kernels.
void resample_apply(float* out, const float* inp, const ResampleTable& ty, const ResampleTable& tx, int64_t C);

// The official DINO/JEPA-WM transform of one frame: x/255 → bilinear resize to R×R (align_corners=False,
// no antialias) → (x − mean)/std per channel.  out (3, R, R) channel-major; rgb (H, W, 3) uint8.
void preprocess_frame(float* out, const uint8_t* rgb, int H, int W, int R, const float mean[3], const float std[3]);

// How a learned (M×M) patch position table is resampled to the token grid (gh, gw):
//   hub_offset      torch.hub DINOv2 without registers: bicubic, scale_factor ((gh+0.1)/M, (gw+0.1)/M), no AA
//   size            HF Dinov2Model: bicubic, size (gh, gw), no AA
//   size_antialias  torch.hub DINOv2 with registers and HF Dinov2WithRegisters: bicubic, size, antialias=True
// All three return the table unchanged when (gh, gw) == (M, M) (torch.hub and HF skip the resample then).
enum class PosInterp { hub_offset, size, size_antialias };
const char* pos_interp_name(PosInterp p);
PosInterp pos_interp_parse(const std::string& s);

// out (gh·gw, D) from pos (M·M, D) (patch rows only, CLS row excluded), row-major grids.
void pos_embed_interpolate(float* out, const float* pos, int64_t M, int64_t gh, int64_t gw, int64_t D, PosInterp mode);

}  // namespace jwm
