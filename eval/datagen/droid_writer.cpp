// droid_writer.cpp — the DROID raw-layout episode writer of droid_writer.h (HDF5 C API, OpenCV video).
#include "eval/datagen/droid_writer.h"

#include <hdf5.h>

#include <filesystem>
#include <fstream>
#include <nlohmann/json.hpp>
#include <opencv2/imgproc.hpp>
#include <opencv2/videoio.hpp>

#include "base/check.h"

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

namespace {

// Writes a float64 dataset at a slash path, creating the intermediate groups. Object modification times
// are not recorded, so the same episode gives a byte-identical file.
void h5_write_f64(hid_t file, const std::string& fname, const std::string& key, const std::vector<double>& v,
                  std::vector<hsize_t> dims) {
  hsize_t n = 1;
  for (hsize_t d : dims) n *= d;
  JWM_CHECK(n == v.size(), "{}: key {}: {} values for shape of {} elements", fname, key, v.size(), n);
  for (size_t pos = key.find('/'); pos != std::string::npos; pos = key.find('/', pos + 1)) {
    const std::string g = key.substr(0, pos);
    if (H5Lexists(file, g.c_str(), H5P_DEFAULT) > 0) continue;
    const hid_t gcpl = H5Pcreate(H5P_GROUP_CREATE);
    H5Pset_obj_track_times(gcpl, 0);
    const hid_t gid = H5Gcreate2(file, g.c_str(), H5P_DEFAULT, gcpl, H5P_DEFAULT);
    H5Pclose(gcpl);
    JWM_CHECK(gid >= 0, "{}: cannot create group {}", fname, g);
    H5Gclose(gid);
  }
  const hid_t dcpl = H5Pcreate(H5P_DATASET_CREATE);
  H5Pset_obj_track_times(dcpl, 0);
  const hid_t space = H5Screate_simple(static_cast<int>(dims.size()), dims.data(), nullptr);
  const hid_t ds = H5Dcreate2(file, key.c_str(), H5T_IEEE_F64LE, space, H5P_DEFAULT, dcpl, H5P_DEFAULT);
  const bool ok = ds >= 0 && H5Dwrite(ds, H5T_NATIVE_DOUBLE, H5S_ALL, H5S_ALL, H5P_DEFAULT, v.data()) >= 0;
  if (ds >= 0) H5Dclose(ds);
  H5Sclose(space);
  H5Pclose(dcpl);
  JWM_CHECK(ok, "{}: cannot write key {}", fname, key);
}

}  // namespace

DroidEpisodeWriter::DroidEpisodeWriter(const std::string& dir, const std::string& uuid, std::vector<DroidCamera> cams,
                                       int h, int w, double fps)
    : impl_(std::make_unique<Impl>()) {
  Impl& m = *impl_;
  JWM_CHECK(h > 0 && w > 0 && fps > 0, "droid writer: bad video geometry {}x{} at {} fps", h, w, fps);
  JWM_CHECK(!cams.empty(), "droid writer: no cameras");
  m.dir = dir;
  m.partial = dir + ".partial";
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
  const hid_t fcpl = H5Pcreate(H5P_FILE_CREATE);
  H5Pset_obj_track_times(fcpl, 0);  // root group too
  const hid_t f = H5Fcreate(h5path.c_str(), H5F_ACC_TRUNC, fcpl, H5P_DEFAULT);
  H5Pclose(fcpl);
  JWM_CHECK(f >= 0, "droid writer: cannot create {}", h5path);
  try {
    h5_write_f64(f, h5path, "observation/robot_state/cartesian_position", m.cart, {T, 6});
    h5_write_f64(f, h5path, "observation/robot_state/gripper_position", m.grip, {T});
    for (size_t c = 0; c < m.cams.size(); ++c)
      h5_write_f64(f, h5path, "observation/camera_extrinsics/" + m.cams[c].serial + "_left", m.extr[c], {T, 6});
    h5_write_f64(f, h5path, "action/cartesian_position", m.act_cart, {T, 6});
    h5_write_f64(f, h5path, "action/gripper_position", m.act_grip, {T});
  } catch (...) {
    H5Fclose(f);
    throw;
  }
  JWM_CHECK(H5Fclose(f) >= 0, "droid writer: cannot close {}", h5path);

  nlohmann::json j = nlohmann::json::parse(extra_json.empty() ? "{}" : extra_json);
  j["uuid"] = m.uuid;
  j["trajectory_length"] = T;
  for (const auto& c : m.cams) {
    j[c.role + "_mp4_path"] = "recordings/MP4/" + c.serial + ".mp4";
    j[c.role + "_cam_serial"] = c.serial;
  }
  const fs::path jp = m.partial / ("metadata_" + m.uuid + ".json");
  {
    std::ofstream out(jp);
    out << j.dump(2) << "\n";
    JWM_CHECK(out.good(), "droid writer: cannot write {}", jp.string());
  }
  fs::rename(m.partial, m.dir);
  m.done = true;
}

}  // namespace jwm
