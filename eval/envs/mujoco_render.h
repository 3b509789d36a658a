// mujoco_render.h — MuJoCo helpers shared by the MuJoCo environments (PointMaze, tabletop arm):
// loading a model from an MJCF string, and an OSMesa offscreen renderer.
// defines: mujoco_model_from_xml, MujocoRenderer
//
// Each MujocoRenderer owns its own OSMesa GL context, mjvScene and mjrContext, so any number of them can
// live in one process (one per Env). Every call that touches GL makes the renderer's context current
// first; use them from one thread at a time (OSMesa binds the context to the calling thread).
#pragma once
#include <mujoco/mujoco.h>

#include <cstdint>
#include <memory>
#include <string>

namespace jwm {

// Compiles an MJCF document held in memory (no files are read). Throws jwm::Error with MuJoCo's message
// on a bad model. The caller owns the result (mj_deleteModel, or wrap in MujocoModelPtr).
mjModel* mujoco_model_from_xml(const std::string& xml);

struct MujocoModelDeleter {
  void operator()(mjModel* m) const { mj_deleteModel(m); }
};
struct MujocoDataDeleter {
  void operator()(mjData* d) const { mj_deleteData(d); }
};
using MujocoModelPtr = std::unique_ptr<mjModel, MujocoModelDeleter>;
using MujocoDataPtr = std::unique_ptr<mjData, MujocoDataDeleter>;

class MujocoRenderer {
 public:
  // max_h, max_w bound every later render() size: they size MuJoCo's offscreen framebuffer
  // (MuJoCo 2.2.2 cannot resize it later). The model's own visual settings (lights, offsamples, ...)
  // are used as is; `m` must outlive the renderer.
  MujocoRenderer(const mjModel* m, int max_h, int max_w);
  ~MujocoRenderer();
  MujocoRenderer(const MujocoRenderer&) = delete;
  MujocoRenderer& operator=(const MujocoRenderer&) = delete;

  // Renders the current kinematics of `d` (whatever mj_forward/mj_step last computed — no mj_forward is
  // called here) seen by `cam` into rgb (h, w, 3). Rows are in mjr_readPixels order (row 0 = bottom of
  // the GL framebuffer) unless flip_vertical, which gives the usual top-row-first screen view.
  void render(uint8_t* rgb, mjData* d, const mjvCamera& cam, int h, int w, bool flip_vertical);
  // Same from a fixed camera of the model, by name (throws naming the camera if absent).
  void render_camera(uint8_t* rgb, mjData* d, const std::string& camera_name, int h, int w, bool flip_vertical);
  // Same by camera id (0 ≤ id < m->ncam).
  void render_camera(uint8_t* rgb, mjData* d, int camera_id, int h, int w, bool flip_vertical);

  int max_h() const { return max_h_; }
  int max_w() const { return max_w_; }

 private:
  struct Impl;
  std::unique_ptr<Impl> impl_;
  const mjModel* m_;
  int max_h_, max_w_;
};

}  // namespace jwm
