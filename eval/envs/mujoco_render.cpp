// mujoco_render.cpp — MJCF-from-string loading and the OSMesa offscreen renderer of mujoco_render.h.
// See environments.md §2.7: OSMesaCreateContextExt + OSMesaMakeCurrent, then mjr_makeContext and
// mjr_setBuffer(mjFB_OFFSCREEN); pixels come back bottom row first (mjr_readPixels order).
#include "eval/envs/mujoco_render.h"

#include <GL/osmesa.h>

#include <algorithm>
#include <cstring>
#include <vector>

#include "base/check.h"

namespace jwm {

mjModel* mujoco_model_from_xml(const std::string& xml) {
  // mjVFS holds fixed-size name tables (megabytes): keep it off the stack.
  auto vfs = std::make_unique<mjVFS>();
  mj_defaultVFS(vfs.get());
  const char* fname = "model.xml";
  JWM_CHECK(mj_makeEmptyFileVFS(vfs.get(), fname, static_cast<int>(xml.size())) == 0,
            "MuJoCo VFS: cannot allocate {} bytes for the MJCF string", xml.size());
  const int idx = mj_findFileVFS(vfs.get(), fname);
  std::memcpy(vfs->filedata[idx], xml.data(), xml.size());
  char err[1024] = {0};
  mjModel* m = mj_loadXML(fname, vfs.get(), err, sizeof(err));
  mj_deleteVFS(vfs.get());
  JWM_CHECK(m != nullptr, "MuJoCo could not compile the MJCF model: {}", err);
  return m;
}

struct MujocoRenderer::Impl {
  OSMesaContext gl = nullptr;
  std::vector<uint8_t> window;  // (bh, bw, 4) default framebuffer OSMesa insists on; we draw offscreen
  int bw = 0, bh = 0;
  mjvScene scn;
  mjvOption opt;
  mjrContext con;
  std::vector<uint8_t> rows;  // (w*3) scratch row for the vertical flip

  void make_current() {
    JWM_CHECK(OSMesaMakeCurrent(gl, window.data(), GL_UNSIGNED_BYTE, bw, bh),
              "OSMesaMakeCurrent failed ({}x{} buffer)", bw, bh);
  }
};

MujocoRenderer::MujocoRenderer(const mjModel* m, int max_h, int max_w)
    : impl_(std::make_unique<Impl>()), m_(m), max_h_(max_h), max_w_(max_w) {
  JWM_CHECK(m != nullptr, "MujocoRenderer: null model");
  JWM_CHECK(max_h > 0 && max_w > 0 && max_h <= 4096 && max_w <= 4096,
            "MujocoRenderer: render size {}x{} out of range [1, 4096]", max_h, max_w);
  Impl& r = *impl_;
  r.gl = OSMesaCreateContextExt(OSMESA_RGBA, 24, 8, 0, nullptr);
  JWM_CHECK(r.gl != nullptr, "OSMesaCreateContextExt failed (is libosmesa6 installed?)");
  r.bw = max_w;
  r.bh = max_h;
  r.window.assign(static_cast<size_t>(r.bw) * r.bh * 4, 0);
  r.make_current();

  mjv_defaultOption(&r.opt);
  mjv_defaultScene(&r.scn);
  mjv_makeScene(m, &r.scn, 2000);
  mjr_defaultContext(&r.con);
  // The offscreen framebuffer size is read from the model at context creation: give a private copy the
  // requested size so the caller's model stays untouched.
  mjModel* mc = mj_copyModel(nullptr, m);
  // The offscreen buffer is exactly the largest render, not the model's 640x480 default: every render resolves
  // (MSAA) and clears the whole buffer, so a 224x224 frame paid for 640x480 (1.6x the time per PointMaze frame;
  // the pixels are bit-identical, tests/eval/envs/test_mujoco_render.cpp).
  mc->vis.global.offwidth = max_w;
  mc->vis.global.offheight = max_h;
  mjr_makeContext(mc, &r.con, mjFONTSCALE_100);
  mj_deleteModel(mc);
  mjr_setBuffer(mjFB_OFFSCREEN, &r.con);
  JWM_CHECK(r.con.currentBuffer == mjFB_OFFSCREEN, "MuJoCo offscreen framebuffer is not available under OSMesa");
}

MujocoRenderer::~MujocoRenderer() {
  if (!impl_ || !impl_->gl) return;
  OSMesaMakeCurrent(impl_->gl, impl_->window.data(), GL_UNSIGNED_BYTE, impl_->bw, impl_->bh);
  mjr_freeContext(&impl_->con);
  mjv_freeScene(&impl_->scn);
  OSMesaDestroyContext(impl_->gl);
}

void MujocoRenderer::render(uint8_t* rgb, mjData* d, const mjvCamera& cam, int h, int w, bool flip_vertical) {
  JWM_CHECK(h > 0 && w > 0 && h <= max_h_ && w <= max_w_,
            "MujocoRenderer: requested {}x{} but this renderer was created for at most {}x{}", h, w, max_h_, max_w_);
  Impl& r = *impl_;
  r.make_current();
  mjvCamera c = cam;  // mjv_updateScene may write tracking state into the camera
  mjv_updateScene(m_, d, &r.opt, nullptr, &c, mjCAT_ALL, &r.scn);
  mjr_setBuffer(mjFB_OFFSCREEN, &r.con);
  const mjrRect vp{0, 0, w, h};
  mjr_render(vp, &r.scn, &r.con);
  mjr_readPixels(rgb, nullptr, vp, &r.con);  // (h, w, 3), bottom row first
  if (flip_vertical) {
    const size_t row = static_cast<size_t>(w) * 3;
    r.rows.resize(row);
    for (int y = 0; y < h / 2; ++y) {
      uint8_t* a = rgb + y * row;
      uint8_t* b = rgb + (h - 1 - y) * row;
      std::memcpy(r.rows.data(), a, row);
      std::memcpy(a, b, row);
      std::memcpy(b, r.rows.data(), row);
    }
  }
}

void MujocoRenderer::render_camera(uint8_t* rgb, mjData* d, const std::string& camera_name, int h, int w,
                                   bool flip_vertical) {
  const int id = mj_name2id(m_, mjOBJ_CAMERA, camera_name.c_str());
  JWM_CHECK(id >= 0, "MujocoRenderer: the model has no camera named '{}'", camera_name);
  render_camera(rgb, d, id, h, w, flip_vertical);
}

void MujocoRenderer::render_camera(uint8_t* rgb, mjData* d, int camera_id, int h, int w, bool flip_vertical) {
  JWM_CHECK(camera_id >= 0 && camera_id < m_->ncam, "MujocoRenderer: camera id {} out of range [0, {})", camera_id,
            m_->ncam);
  mjvCamera cam;
  mjv_defaultCamera(&cam);
  cam.type = mjCAMERA_FIXED;
  cam.fixedcamid = camera_id;
  render(rgb, d, cam, h, w, flip_vertical);
}

}  // namespace jwm
