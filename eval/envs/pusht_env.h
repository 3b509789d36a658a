// pusht_env.h — Push-T (Chipmunk 7) pieces beyond the Env interface: constants, the scripted pushing
// expert used for datasets and goal generation, and block-pose helpers the tests and docs refer to.
// defines: PushTPose, PushTExpert, pusht_block_pose, pusht_block_error, env_make_pusht
//
// State (7): agent x, agent y, block x, block y, block angle in [0, 2π), agent vx, agent vy (px, px/s,
// 512-px world, y grows downward). The block (x, y) is the T's body origin (mid-point of the bar's outer
// edge), as in the reference. Action (2): target offset in units of 100 px (target = agent + 100·a).
// See docs/environments/pusht.md.
#pragma once
#include <array>
#include <cstdint>
#include <memory>
#include <span>

#include "eval/envs/env.h"

namespace jwm {

inline constexpr double kPushTSuccessPos = 20.0;                  // px, on agent xy + block xy jointly
inline constexpr double kPushTSuccessAngle = 3.14159265358979323846 / 9;  // rad, wrapped
inline constexpr double kPushTGoalX = 256, kPushTGoalY = 256;      // the green "visual anchor" T
inline constexpr double kPushTGoalAngle = 3.14159265358979323846 / 4;

struct PushTPose {
  double x = 0, y = 0, angle = 0;  // block body origin and angle
};

PushTPose pusht_block_pose(std::span<const double> state);  // state (7)
// Block-only errors of a state against a target pose: origin distance (px) and wrapped |Δangle| (rad).
std::array<double, 2> pusht_block_error(std::span<const double> state, const PushTPose& target);

// Scripted pusher: rotates the T by pushing near a bar end / stem tip, then translates it along body
// axes by pushing through the centre of gravity, re-approaching around the block (the agent is kinematic
// and frictionless contacts only push along the face normal). Gaussian noise of noise_px (px) is added to
// every commanded target offset.
class PushTExpert {
 public:
  PushTExpert(const PushTPose& target, double noise_px, uint64_t seed);
  void set_target(const PushTPose& target);
  const PushTPose& target() const { return target_; }
  // True once the block is within (pos_tol, angle_tol) of the target (the expert then idles).
  bool reached(std::span<const double> state) const;
  std::array<double, 2> act(std::span<const double> state);  // state (7) → env action (2)

 private:
  PushTPose target_;
  double noise_px_;
  uint64_t rng_;
  int prim_ = -1;        // current push primitive (index into the primitive table), -1 none
  bool pushing_ = false; // reached the pre-push point of prim_ and in contact range
  bool rotating_ = false;
};

std::unique_ptr<Env> env_make_pusht();

}  // namespace jwm
