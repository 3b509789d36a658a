// wall_sim.h — the DINO-WM / JEPA-WMs "DotWall" world as pure functions (environments.md §1):
// the deterministic step rule, the 65×65 renderer, the bilinear resize to other sizes, and the
// numpy-RandomState init/goal sampler. eval/envs/wall.cpp wraps these in the Env interface.
// defines: kWall* constants, WallPos, wall_step, wall_render_native, wall_render, image_resize_bilinear,
//          wall_sample_init_goal, wall_success, wall_in_solid, wall_geodesic
#pragma once
#include <cmath>
#include <cstdint>

namespace jwm {

// Layout of the single fixed wall (DEFAULT_CFG: wall_x 32, width 6, door centre 30, door_space 4,
// border_wall_loc 5, img_size 65). x = image column, y = image row (y grows downward).
inline constexpr int kWallImg = 65;
inline constexpr double kWallDotStd = 1.7;
inline constexpr double kWallX = 32;           // wall centre: decides the "current room" of a step
inline constexpr double kWallLeftFace = 29;    // wall_x - 6//2
inline constexpr double kWallRightFace = 35;   // wall_x + 6//2
inline constexpr double kWallDoorLo = 26;      // hole_y - door_space
inline constexpr double kWallDoorHi = 34;      // hole_y + door_space
inline constexpr double kWallBorderLo = 4;     // border_wall_loc - 1
inline constexpr double kWallBorderHi = 60;    // img_size - border_wall_loc
inline constexpr double kWallSuccessDist = 4.5;

struct WallPos {
  double x = 0, y = 0;
};

// One environment step: p + 2a, then the wall-hit rule of check_wall_intersect. No clipping, no noise.
WallPos wall_step(WallPos p, double ax, double ay);

// True if (x, y) lies strictly inside the solid middle wall (outside the door) or beyond a border line.
bool wall_in_solid(double x, double y);

// Length of the shortest path from a to b that stays out of the solid middle wall (the true distance around the
// wall, through the door): exact, as a taut string — straight when the segment is clear, otherwise bent at the
// door's corners (29, 26), (35, 26), (29, 34), (35, 34). The agent is a point, as in wall_step. a and b are free
// positions (!wall_in_solid); the borders never matter (the arena is convex).
double wall_geodesic(WallPos a, WallPos b);

// Native render (65, 65, 3): white background, black walls, red Gaussian dot (σ = 1.7) normalized
// so its brightest pixel is 255.
void wall_render_native(uint8_t* rgb, WallPos p);
// Any size: native render, then bilinear resize (half-pixel centres, rounded to uint8) — JEPA-WMs'
// uint8 torchvision Resize. h = w = 65 returns the native image.
void wall_render(uint8_t* rgb, WallPos p, int h, int w);

// Bilinear resize with half-pixel centres (align_corners=False; source index clamped at 0), values
// rounded half-to-even, like torch.nn.functional.interpolate on the float image followed by round().
// No antialiasing (the identical result for upsampling). dst (dh, dw, c), src (sh, sw, c).
void image_resize_bilinear(uint8_t* dst, const uint8_t* src, int sh, int sw, int dh, int dw, int c);

// generate_random_state(seed): np.random.RandomState(seed); start_x, target_x, start_y, target_y,
// then a coin (< 0.5) that swaps start_x and target_x. Start and goal lie in opposite rooms.
struct WallInitGoal {
  WallPos start, goal;
};
WallInitGoal wall_sample_init_goal(uint32_t seed);

inline bool wall_success(WallPos p, WallPos goal) {
  const double dx = goal.x - p.x, dy = goal.y - p.y;
  return std::sqrt(dx * dx + dy * dy) < kWallSuccessDist;  // np.linalg.norm(goal - pos) < 4.5
}

}  // namespace jwm
