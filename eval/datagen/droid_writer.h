// droid_writer.h — writes one episode in the DROID raw layout (docs/data-formats.md "DROID import"):
//   <dir>/trajectory.h5            observation/robot_state/{cartesian_position (T, 6), gripper_position (T,)},
//                                  observation/camera_extrinsics/<serial>_left (T, 6),
//                                  action/{cartesian_position (T, 6), gripper_position (T,)} (commanded targets)
//   <dir>/metadata_<uuid>.json     wrist_mp4_path, ext1_mp4_path, ext2_mp4_path (+ *_cam_serial, trajectory_length)
//   <dir>/recordings/MP4/<serial>.mp4   one video per camera, frame i ↔ trajectory row i
// defines: DroidCamera, DroidEpisodeWriter
//
// The episode is built in <dir>.partial and renamed to <dir> by finish(), so an interrupted writer never
// leaves a directory that looks complete. Details the reference leaves open: docs/environments/tabletop.md.
#pragma once
#include <array>
#include <cstdint>
#include <memory>
#include <span>
#include <string>
#include <vector>

namespace jwm {

struct DroidCamera {
  std::string role;    // "ext1", "ext2" or "wrist" (the metadata key prefix)
  std::string serial;  // file stem of recordings/MP4/<serial>.mp4 and of the extrinsics key
};

class DroidEpisodeWriter {
 public:
  DroidEpisodeWriter(const std::string& dir, const std::string& uuid, std::vector<DroidCamera> cams, int h, int w,
                     double fps);
  ~DroidEpisodeWriter();
  DroidEpisodeWriter(const DroidEpisodeWriter&) = delete;
  DroidEpisodeWriter& operator=(const DroidEpisodeWriter&) = delete;

  // One trajectory row. frames[c] is camera c's RGB image (h, w, 3); extrinsics[c] its pose (xyz, euler xyz).
  void add_step(std::span<const double> cartesian, double gripper, std::span<const double> action_cartesian,
                double action_gripper, const std::vector<const uint8_t*>& frames,
                const std::vector<std::array<double, 6>>& extrinsics);
  // extra_json: a JSON object merged into the metadata file (generator provenance).
  void finish(const std::string& extra_json);
  int64_t rows() const;

 private:
  struct Impl;
  std::unique_ptr<Impl> impl_;
};

}  // namespace jwm
