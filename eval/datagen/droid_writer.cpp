// droid_writer.cpp — the DROID raw-layout episode writer of droid_writer.h (HDF5 through data/hdf5_util.h,
// OpenCV video).
#include "eval/datagen/droid_writer.h"

#include <filesystem>
#include <nlohmann/json.hpp>
#include <opencv2/imgproc.hpp>
#include <opencv2/videoio.hpp>

#include "base/file_atomic.h"
#include "base/check.h"
#include "data/hdf5_util.h"

namespace fs = std::filesystem;

namespace jwm {

struct DroidEpisodeWriter::Impl {
  fs::path dir, partial;
  std::string uuid;
  std::vector<DroidCamera> cams;
  int h = 0, w = 0;
  double fps = 0;
  std::vector<cv::VideoWriter> videos;
  std::vector<double> cart, grip, act_cart, act_grip;  // (T, 6), (T,), (T, 6), (T,)
  std::vector<std::vector<double>> extr;               // per camera (T, 6)
  cv::Mat bgr;
  bool done = false;
};


DroidEpisodeWriter::DroidEpisodeWriter(const std::string& dir, const std::string& uuid, std::vector<DroidCamera> cams,
                                       int h, int w, double fps)
    : impl_(std::make_unique<Impl>()) {
  Impl& m = *impl_;
  JWM_CHECK(h > 0 && w > 0 && fps > 0, "droid writer: bad video geometry {}x{} at {} fps", h, w, fps);
  JWM_CHECK(!cams.empty(), "droid writer: no cameras");
  m.dir = dir;
  m.partial = file_partial_path(dir);
  m.uuid = uuid;
  m.cams = std::move(cams);
  m.h = h, m.w = w, m.fps = fps;
  JWM_CHECK(!fs::exists(m.dir), "droid writer: episode directory {} already exists", m.dir.string());
  std::error_code ec;
  fs::remove_all(m.partial, ec);
  fs::create_directories(m.partial / "recordings" / "MP4");
  for (const auto& c : m.cams) {
    const fs::path p = m.partial / "recordings" / "MP4" / (c.serial + ".mp4");
    m.videos.emplace_back(p.string(), cv::VideoWriter::fourcc('m', 'p', '4', 'v'), fps, cv::Size(w, h), true);
    JWM_CHECK(m.videos.back().isOpened(), "droid writer: OpenCV cannot open {} for MP4 (mp4v) writing", p.string());
  }
  m.extr.resize(m.cams.size());
}

DroidEpisodeWriter::~DroidEpisodeWriter() {
  if (!impl_ || impl_->done) return;
  for (auto& v : impl_->videos) v.release();
  std::error_code ec;
  fs::remove_all(impl_->partial, ec);  // never leave a half episode behind
}

int64_t DroidEpisodeWriter::rows() const { return static_cast<int64_t>(impl_->grip.size()); }

void DroidEpisodeWriter::add_step(std::span<const double> cartesian, double gripper,
                                  std::span<const double> action_cartesian, double action_gripper,
                                  const std::vector<const uint8_t*>& frames,
                                  const std::vector<std::array<double, 6>>& extrinsics) {
  Impl& m = *impl_;
  JWM_CHECK(!m.done, "droid writer: add_step after finish");
  JWM_CHECK(cartesian.size() == 6 && action_cartesian.size() == 6, "droid writer: cartesian poses must have 6 values");
  JWM_CHECK(frames.size() == m.cams.size() && extrinsics.size() == m.cams.size(),
            "droid writer: {} frames / {} extrinsics for {} cameras", frames.size(), extrinsics.size(), m.cams.size());
  m.cart.insert(m.cart.end(), cartesian.begin(), cartesian.end());
  m.grip.push_back(gripper);
  m.act_cart.insert(m.act_cart.end(), action_cartesian.begin(), action_cartesian.end());
  m.act_grip.push_back(action_gripper);
  for (size_t c = 0; c < m.cams.size(); ++c) {
    m.extr[c].insert(m.extr[c].end(), extrinsics[c].begin(), extrinsics[c].end());
    const cv::Mat rgb(m.h, m.w, CV_8UC3, const_cast<uint8_t*>(frames[c]));
    cv::cvtColor(rgb, m.bgr, cv::COLOR_RGB2BGR);  // VideoWriter takes BGR
    m.videos[c].write(m.bgr);
  }
}

void DroidEpisodeWriter::finish(const std::string& extra_json) {
  Impl& m = *impl_;
  JWM_CHECK(!m.done, "droid writer: finish called twice");
  const hsize_t T = m.grip.size();
  JWM_CHECK(T > 0, "droid writer: episode {} has no rows", m.dir.string());
  for (auto& v : m.videos) v.release();

  const std::string h5path = (m.partial / "trajectory.h5").string();
  {
    // Groups in DROID's key order; object modification times are not recorded (data/hdf5_util.h), so the
    // same episode gives the same bytes.
    auto f64 = [](const h5::Loc& g, const char* name, const std::vector<double>& v, std::vector<hsize_t> dims) {
      h5::dset_write(g, name, h5::DsetSpec{h5::Dtype::f64, std::move(dims), {}, 0}, v.data());
    };
    const h5::Loc f = h5::file_create(h5path);
    const h5::Loc obs = h5::group_create(f, "observation");
    const h5::Loc robot = h5::group_create(obs, "robot_state");
    f64(robot, "cartesian_position", m.cart, {T, 6});
    f64(robot, "gripper_position", m.grip, {T});
    const h5::Loc extr = h5::group_create(obs, "camera_extrinsics");
    for (size_t c = 0; c < m.cams.size(); ++c) f64(extr, (m.cams[c].serial + "_left").c_str(), m.extr[c], {T, 6});
    const h5::Loc act = h5::group_create(f, "action");
    f64(act, "cartesian_position", m.act_cart, {T, 6});
    f64(act, "gripper_position", m.act_grip, {T});
    h5::file_flush(f);
  }
  h5::file_seal(h5path);

  nlohmann::json j = nlohmann::json::parse(extra_json.empty() ? "{}" : extra_json);
  j["uuid"] = m.uuid;
  j["trajectory_length"] = T;
  for (const auto& c : m.cams) {
    j[c.role + "_mp4_path"] = "recordings/MP4/" + c.serial + ".mp4";
    j[c.role + "_cam_serial"] = c.serial;
  }
  const fs::path jp = m.partial / ("metadata_" + m.uuid + ".json");
  file_write_atomic(jp.string(), j.dump(2) + "\n");
  file_publish(m.partial.string(), m.dir.string(), /*dir=*/true);
  m.done = true;
}

}  // namespace jwm
