// wall_sim.cpp — DotWall dynamics, rendering and sampler (docs/environments/wall.md), in double precision
// (float32 where the reference computes in float32) and in the reference's operation order where that
// decides the last bit.
// The reference runs each torch op separately (no fused multiply-add); match its rounding.
#pragma GCC optimize("fp-contract=off")
#include "eval/envs/wall_sim.h"

#include <algorithm>
#include <cmath>
#include <numbers>
#include <optional>
#include <vector>

#include "eval/envs/mt19937_numpy.h"

namespace jwm {
namespace {

double sgn(double v) { return v > 0 ? 1.0 : (v < 0 ? -1.0 : 0.0); }

// Line through p1, p2 hits the vertical line x = w (crossing or touching: sgn·sgn ≤ 0.1).
// Exactly vertical motion (dx = 0) has no finite slope; the reference then yields NaN — we use the
// limit y = y1 (the touching point) instead. See docs/environments/wall.md.
std::optional<WallPos> hit_vertical(WallPos p1, WallPos p2, double w, bool has_hole) {
  if (!(sgn(p1.x - w) * sgn(p2.x - w) <= 0.1)) return std::nullopt;
  const double dx = p2.x - p1.x, dy = p2.y - p1.y;
  double y;
  if (dx == 0) {
    y = p1.y;
  } else {
    const double a = dy / dx, b = p1.y - a * p1.x;
    y = a * w + b;
  }
  if (!has_hole || y < kWallDoorLo || y > kWallDoorHi) return WallPos{w, y};
  return std::nullopt;  // passes through the door
}

// Line through p1, p2 hits the horizontal line y = w (no holes on horizontal lines). Degenerate slopes
// (dx = 0 → vertical line, dy = 0 → touching along the line) use x = x1, where the reference has NaN.
std::optional<WallPos> hit_horizontal(WallPos p1, WallPos p2, double w) {
  if (!(sgn(p1.y - w) * sgn(p2.y - w) <= 0.1)) return std::nullopt;
  const double dx = p2.x - p1.x, dy = p2.y - p1.y;
  double x;
  if (dx == 0 || dy == 0) {
    x = p1.x;
  } else {
    const double a = dy / dx, b = p1.y - a * p1.x;
    x = (w - b) / a;
  }
  return WallPos{x, w};
}

double dist(WallPos a, WallPos b) { return std::sqrt((a.x - b.x) * (a.x - b.x) + (a.y - b.y) * (a.y - b.y)); }

// The 0.3 inset off a wall bound. The reference's middle-wall faces (29, 35) are int64 tensors, and an int64
// tensor plus a Python float is evaluated in float32 (PyTorch's default dtype): it stores 28.700000762939453
// and 35.29999923706055. The borders (4, 60) are Python ints, so 4.3 and 59.7 stay double.
double wall_inset(double bound, double d, bool middle_wall) {
  return middle_wall ? static_cast<double>(static_cast<float>(bound) + static_cast<float>(d)) : bound + d;
}

}  // namespace

WallPos wall_step(WallPos p1, double ax, double ay) {
  const WallPos p2{p1.x + ax * 2, p1.y + ay * 2};
  // Door-frame edges first: crossing the door's lower edge y = 34 moving down-image, or its upper edge
  // y = 26 moving up-image, inside the wall's x-range → stop just inside the door, no clamping.
  if (p2.y - p1.y > 0 && p2.y > kWallDoorHi && p1.y < kWallDoorHi) {
    auto h = hit_horizontal(p1, p2, kWallDoorHi);
    if (h && kWallLeftFace <= h->x && h->x <= kWallRightFace) return WallPos{h->x + 0.5, h->y - 0.5};
  }
  if (p2.y - p1.y < 0 && p2.y < kWallDoorLo && p1.y > kWallDoorLo) {
    auto h = hit_horizontal(p1, p2, kWallDoorLo);
    if (h && kWallLeftFace <= h->x && h->x <= kWallRightFace) return WallPos{h->x + 0.5, h->y + 0.5};
  }
  // Only the walls of the room containing p1 are tested (a reproduced quirk).
  double left = kWallBorderLo, right = kWallBorderHi;
  bool left_hole = false, right_hole = false;
  if (kWallX > p1.x) {
    right = kWallLeftFace;
    right_hole = true;
  } else {
    left = kWallRightFace;
    left_hole = true;
  }
  const double top = kWallBorderLo, bottom = kWallBorderHi;
  auto v = hit_vertical(p1, p2, left, left_hole);
  if (!v) v = hit_vertical(p1, p2, right, right_hole);
  auto h = hit_horizontal(p1, p2, top);
  if (!h) h = hit_horizontal(p1, p2, bottom);
  if (!v && !h) return p2;

  WallPos q;
  if (v && (!h || dist(p1, *v) < dist(p1, *h))) {
    q = WallPos{v->x + 0.5 * sgn(p1.x - v->x), v->y + 0.5};
  } else {
    q = WallPos{h->x + 0.5, h->y + 0.5 * sgn(p1.y - h->y)};
  }
  q.x = std::clamp(q.x, left, right);
  q.y = std::clamp(q.y, top, bottom);
  if (q.x <= left) q.x = wall_inset(left, 0.3, left_hole);  // the room's bound is the middle wall iff it has the door
  if (q.x >= right) q.x = wall_inset(right, -0.3, right_hole);
  if (q.y <= top) q.y = top + 0.3;
  if (q.y >= bottom) q.y = bottom - 0.3;
  return q;
}

bool wall_in_solid(double x, double y) {
  if (x <= kWallBorderLo || x >= kWallBorderHi || y <= kWallBorderLo || y >= kWallBorderHi) return true;
  return x > kWallLeftFace && x < kWallRightFace && (y < kWallDoorLo || y > kWallDoorHi);
}

namespace {
// True if the segment p→q passes through the open interior of a solid block of the middle wall: where the segment
// lies strictly between the faces (29 < x < 35), y is linear along it, so its extremes on that open piece are at
// the piece's ends; touching a door corner or running along a face is clear.
bool wall_segment_blocked(WallPos p, WallPos q) {
  double t0 = 0, t1 = 1;
  const double dx = q.x - p.x;
  if (dx == 0) {
    if (!(p.x > kWallLeftFace && p.x < kWallRightFace)) return false;
  } else {
    const double ta = (kWallLeftFace - p.x) / dx, tb = (kWallRightFace - p.x) / dx;
    t0 = std::max(t0, std::min(ta, tb));
    t1 = std::min(t1, std::max(ta, tb));
    if (!(t0 < t1)) return false;  // the segment does not enter the wall's x-range (or only touches a face)
  }
  const double ya = p.y + t0 * (q.y - p.y), yb = p.y + t1 * (q.y - p.y);
  return std::min(ya, yb) < kWallDoorLo || std::max(ya, yb) > kWallDoorHi;
}
}  // namespace

double wall_geodesic(WallPos a, WallPos b) {
  // Shortest path in a polygonal domain: a path through the visibility graph of a, b and the obstacle corners
  // that the free space can bend around (the four door corners); 6 nodes, Floyd–Warshall.
  constexpr int K = 6;
  const WallPos node[K] = {a, b, {kWallLeftFace, kWallDoorLo}, {kWallRightFace, kWallDoorLo},
                           {kWallLeftFace, kWallDoorHi}, {kWallRightFace, kWallDoorHi}};
  double d[K][K];
  for (int i = 0; i < K; ++i)
    for (int j = 0; j < K; ++j)
      d[i][j] = i == j ? 0.0 : wall_segment_blocked(node[i], node[j]) ? INFINITY : dist(node[i], node[j]);
  for (int k = 0; k < K; ++k)
    for (int i = 0; i < K; ++i)
      for (int j = 0; j < K; ++j) d[i][j] = std::min(d[i][j], d[i][k] + d[k][j]);
  return d[0][1];
}

void wall_render_native(uint8_t* rgb, WallPos p) {
  constexpr int S = kWallImg;
  // Dot in the reference's op order: exp(-|c-p|^2 / (2σσ)) / (2πσσ), then divided by the grid max.
  const double sd = kWallDotStd;
  // When the dot lies on the grid the brightest pixel is within 0.71 px of it, so any pixel more than 7 px
  // away has D/max < exp(-(49 - 0.5)/(2σ²)) ≈ 2e-4 and truncates to 0 exactly: evaluate only the 15×15 box
  // around the dot (15× fewer exponentials, same bytes). Off-grid dots take the full grid.
  std::vector<double> dot(S * S, 0.0);  // (S, S) row = y, col = x
  int x0 = 0, x1 = S - 1, y0 = 0, y1 = S - 1;
  if (p.x >= -0.5 && p.x <= S - 0.5 && p.y >= -0.5 && p.y <= S - 0.5) {
    constexpr int kBox = 7;
    const int cx = static_cast<int>(std::lround(p.x)), cy = static_cast<int>(std::lround(p.y));
    x0 = std::max(0, cx - kBox);
    x1 = std::min(S - 1, cx + kBox);
    y0 = std::max(0, cy - kBox);
    y1 = std::min(S - 1, cy + kBox);
  }
  double mx = 0;
  for (int y = y0; y <= y1; ++y)
    for (int x = x0; x <= x1; ++x) {
      const double dx = x - p.x, dy = y - p.y;
      const double n = std::sqrt(dx * dx + dy * dy);
      const double g = std::exp(-(n * n) / (2 * sd * sd)) / (2 * std::numbers::pi * sd * sd);
      dot[y * S + x] = g;
      mx = std::max(mx, g);
    }
  for (int y = 0; y < S; ++y)
    for (int x = 0; x < S; ++x) {
      const bool border = x == kWallBorderLo || x == kWallBorderHi || y == kWallBorderLo || y == kWallBorderHi;
      const bool wall = x >= kWallLeftFace && x <= kWallRightFace && !(y >= kWallDoorLo && y <= kWallDoorHi);
      uint8_t* px = rgb + (y * S + x) * 3;
      if (border || wall) {
        px[0] = px[1] = px[2] = 0;
      } else {
        // mx == 0 only for a dot hundreds of pixels away (exp underflow): nothing to draw.
        const double d = mx > 0 ? dot[y * S + x] / mx : 0.0;
        const auto v = static_cast<uint8_t>(std::clamp(d * 255.0, 0.0, 255.0));  // truncation, as .to(uint8)
        px[0] = 255;
        px[1] = px[2] = static_cast<uint8_t>(255 - v);
      }
    }
}

void image_resize_bilinear(uint8_t* dst, const uint8_t* src, int sh, int sw, int dh, int dw, int c) {
  const double sy = static_cast<double>(sh) / dh, sx = static_cast<double>(sw) / dw;
  std::vector<int> x0(dw), x1(dw);
  std::vector<double> lx(dw);
  for (int j = 0; j < dw; ++j) {
    const double s = std::max((j + 0.5) * sx - 0.5, 0.0);
    x0[j] = std::min(static_cast<int>(s), sw - 1);
    x1[j] = std::min(x0[j] + 1, sw - 1);
    lx[j] = s - x0[j];
  }
  for (int i = 0; i < dh; ++i) {
    const double s = std::max((i + 0.5) * sy - 0.5, 0.0);
    const int y0 = std::min(static_cast<int>(s), sh - 1), y1 = std::min(y0 + 1, sh - 1);
    const double ly = s - y0;
    for (int j = 0; j < dw; ++j)
      for (int k = 0; k < c; ++k) {
        const double a = src[(y0 * sw + x0[j]) * c + k], b = src[(y0 * sw + x1[j]) * c + k];
        const double e = src[(y1 * sw + x0[j]) * c + k], f = src[(y1 * sw + x1[j]) * c + k];
        const double v = (1 - ly) * ((1 - lx[j]) * a + lx[j] * b) + ly * ((1 - lx[j]) * e + lx[j] * f);
        dst[(i * dw + j) * c + k] = static_cast<uint8_t>(std::clamp(std::nearbyint(v), 0.0, 255.0));
      }
  }
}

void wall_render(uint8_t* rgb, WallPos p, int h, int w) {
  if (h == kWallImg && w == kWallImg) {
    wall_render_native(rgb, p);
    return;
  }
  std::vector<uint8_t> native(kWallImg * kWallImg * 3);  // (65, 65, 3)
  wall_render_native(native.data(), p);
  image_resize_bilinear(rgb, native.data(), kWallImg, kWallImg, h, w, 3);
}

WallInitGoal wall_sample_init_goal(uint32_t seed) {
  NumpyRandomState rs(seed);
  // Bounds computed with the reference's expressions (padding = dot_std * 2, etc.) so they round alike.
  const double padding = kWallDotStd * 2;
  const double border_padding = (5 - 1) + padding;
  const double start_min_x = border_padding, start_max_x = kWallLeftFace - padding;
  const double target_min_x = kWallRightFace + padding, target_max_x = kWallImg - 1 - border_padding;
  const double min_y = border_padding, max_y = kWallImg - 1 - border_padding;
  double start_x = rs.uniform(start_min_x, start_max_x);
  double target_x = rs.uniform(target_min_x, target_max_x);
  const double start_y = rs.uniform(min_y, max_y);
  const double target_y = rs.uniform(min_y, max_y);
  if (rs.uniform(0, 1) < 0.5) std::swap(start_x, target_x);
  return {{start_x, start_y}, {target_x, target_y}};
}

}  // namespace jwm
