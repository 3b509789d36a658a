// tabletop_env.h — the MuJoCo tabletop arm beyond the Env interface: task variants, pose helpers
// (DROID's euler-xyz convention and action rule) and the scripted reach / grasp-lift experts shared by
// the planning tasks, `jwm gen-data --env tabletop` and the DROID-style recorder.
// defines: TabletopTask, TabletopEnv, tabletop_make, euler_xyz_to_mat, mat_to_euler_xyz, pose_apply_delta,
//          pose_delta, TabletopReachExpert, TabletopGraspScript
//
// State (30): qpos (15: hand x y z, hinge rz ry rx, finger l r, cube free joint x y z qw qx qy qz),
// qvel (14), wall flag (1: 1 = the wall is in the scene). Proprio (7): end-effector xyz (m), euler xyz
// (rad, scipy "xyz" = extrinsic, R = Rz·Ry·Rx), gripper closure in [0, 1]. Action (7): Δxyz, Δeuler xyz
// (R_new = R(Δ)·R), Δgripper, applied to the measured pose (jepa-wms-code.md §4.10 compute_new_pose).
// 4 env steps per second. See docs/environments/tabletop.md.
#pragma once
#include <array>
#include <cstdint>
#include <memory>
#include <span>
#include <string>
#include <vector>

#include "eval/envs/env.h"

namespace jwm {

enum class TabletopTask { mixed, reach, reach_wall };

using Mat3 = std::array<double, 9>;  // row-major 3×3
Mat3 euler_xyz_to_mat(double ax, double ay, double az);
std::array<double, 3> mat_to_euler_xyz(const Mat3& r);
// pose = (x, y, z, ex, ey, ez, g): returns compute_new_pose(pose, delta) with the gripper clipped to [0, 1].
std::array<double, 7> pose_apply_delta(std::span<const double> pose, std::span<const double> delta);
// poses_to_diffs of one pair: Δxyz, euler(R1·R0ᵀ), Δgripper.
std::array<double, 7> pose_delta(std::span<const double> pose0, std::span<const double> pose1);

inline constexpr double kTabletopReachTol = 0.05;  // m, Metaworld reach's success radius
inline constexpr int kTabletopStateDim = 30;

class TabletopEnv : public Env {
 public:
  // Renders from a named fixed camera: "ext1" (left exterior, the Env's render), "ext2", "wrist".
  virtual void render_camera(uint8_t* rgb, const std::string& camera, int h, int w) = 0;
  // Camera pose (xyz + euler xyz) in the world, for DROID's observation/camera_extrinsics.
  virtual std::array<double, 6> camera_pose(const std::string& camera) const = 0;
  virtual TabletopTask task() const = 0;
  virtual std::array<double, 3> cube_pos() const = 0;
  virtual double cube_yaw() const = 0;
};

std::unique_ptr<TabletopEnv> tabletop_make(TabletopTask task);

// Cartesian P-controller to a goal xyz (rotation and gripper held); goes over the wall when present and
// the goal is on its other side.
class TabletopReachExpert {
 public:
  explicit TabletopReachExpert(std::array<double, 3> goal) : goal_(goal) {}
  std::vector<double> act(const TabletopEnv& env) const;

 private:
  std::array<double, 3> goal_;
};

// Reach the cube, descend, close, lift, carry: the scripted DROID-style trajectory, with per-episode
// Gaussian action noise (noise_m on Δxyz, noise_m·3 rad on Δeuler).
class TabletopGraspScript {
 public:
  TabletopGraspScript(const TabletopEnv& env, uint64_t seed, double noise_m);
  std::vector<double> act(const TabletopEnv& env);
  int phase() const { return phase_; }

 private:
  uint64_t rng_;
  double noise_;
  int phase_ = 0, phase_steps_ = 0;
  double lift_z_, carry_dx_, carry_dy_, yaw_;
  std::array<double, 3> cube0_;
};

}  // namespace jwm
