// droid_import.h — `jwm import-droid`: DROID raw episodes (trajectory.h5 + MP4) → a trajectory dataset.
// defines: DroidImportOptions, droid_import, droid_poses_to_diffs, droid_euler_to_matrix, droid_matrix_to_euler
//
// Layout read (what the official jepa-wms DROID loader, app/plan_common/datasets/droid_dset.py, reads;
// docs/data-formats.md "DROID import"): one directory per episode with trajectory.h5
//   observation/robot_state/cartesian_position (T, 6)  xyz + euler xyz (radians, scipy "xyz" = extrinsic)
//   observation/robot_state/gripper_position   (T,) or (T, 1)
// a metadata *.json naming ext1_mp4_path ("left") / ext2_mp4_path ("right"), and recordings/MP4/<serial>.mp4
// whose frame i aligns with trajectory row i. Each episode is subsampled to `fps` with step
// ceil(video_fps / fps) starting at frame 0; state = proprio = [xyz, euler xyz, gripper] (7-d);
// action t = poses_to_diffs(state t → t+1) (Δxyz, euler of R_{t+1} R_tᵀ, Δgripper), last action zero.
#pragma once
#include <array>
#include <cstdint>
#include <string>
#include <vector>

namespace jwm {

struct DroidImportOptions {
  std::string in;   // an episode directory, a directory searched recursively for trajectory.h5, or a text
                    // file listing episode directories one per line (the official CSV)
  std::string out;  // trajectory dataset (.h5)
  std::string camera = "left";  // "left" = ext1, "right" = ext2
  double fps = 4;
  int size = 0;            // > 0: resize frames to size × size (bilinear); 0: keep the video's size
  bool skip_bad = false;   // skip (and report) unreadable episodes instead of failing
  bool progress = true;
};

void droid_import(const DroidImportOptions& o);

// Rotation matrices (row-major 3×3) for scipy's Rotation.from_euler("xyz") — extrinsic x, then y, then z:
// R = Rz(c)·Ry(b)·Rx(a) — and its inverse as_euler("xyz").
std::array<double, 9> droid_euler_to_matrix(const double e[3]);
std::array<double, 3> droid_matrix_to_euler(const std::array<double, 9>& R);
// poses (T, 7) → actions (T, 7): rows 0..T-2 the pose differences, row T-1 zeros (padding).
std::vector<double> droid_poses_to_diffs(const std::vector<double>& poses, int64_t T);

}  // namespace jwm
