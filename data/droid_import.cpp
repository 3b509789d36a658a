// droid_import.cpp — DROID raw layout → trajectory dataset (see droid_import.h).
#include "data/droid_import.h"

#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <sstream>
#include <nlohmann/json.hpp>
#include <opencv2/imgproc.hpp>
#include <opencv2/videoio.hpp>

#include "base/check.h"
#include "base/file_identity.h"
#include "base/progress.h"
#include "data/hdf5_util.h"
#include "data/trajectory.h"

namespace fs = std::filesystem;

namespace jwm {

std::array<double, 9> droid_euler_to_matrix(const double e[3]) {
  const double ca = std::cos(e[0]), sa = std::sin(e[0]), cb = std::cos(e[1]), sb = std::sin(e[1]);
  const double cc = std::cos(e[2]), sc = std::sin(e[2]);
  // Rz(c)·Ry(b)·Rx(a)
  return {cc * cb, cc * sb * sa - sc * ca, cc * sb * ca + sc * sa,
          sc * cb, sc * sb * sa + cc * ca, sc * sb * ca - cc * sa,
          -sb,     cb * sa,                cb * ca};
}

std::array<double, 3> droid_matrix_to_euler(const std::array<double, 9>& R) {
  const double sb = std::clamp(-R[6], -1.0, 1.0);
  const double b = std::asin(sb);
  if (std::sqrt(R[7] * R[7] + R[8] * R[8]) < 1e-9) {
    // Gimbal lock (b = ±π/2): only a ∓ c is determined; like scipy, put it all in c (a = 0).
    return {0.0, b, std::atan2(-R[1], R[4])};
  }
  return {std::atan2(R[7], R[8]), b, std::atan2(R[3], R[0])};
}

std::vector<double> droid_poses_to_diffs(const std::vector<double>& poses, int64_t T) {
  JWM_CHECK(static_cast<int64_t>(poses.size()) == T * 7, "poses_to_diffs: expected {} values (T={}, 7), got {}", T * 7,
            T, poses.size());
  std::vector<double> a(static_cast<std::size_t>(T * 7), 0.0);  // (T, 7)
  for (int64_t t = 0; t + 1 < T; ++t) {
    const double* p = &poses[t * 7];
    const double* q = &poses[(t + 1) * 7];
    double* o = &a[t * 7];
    for (int k = 0; k < 3; ++k) o[k] = q[k] - p[k];
    const auto Rp = droid_euler_to_matrix(p + 3), Rq = droid_euler_to_matrix(q + 3);
    std::array<double, 9> D{};  // Rq · Rpᵀ
    for (int i = 0; i < 3; ++i)
      for (int j = 0; j < 3; ++j)
        for (int k = 0; k < 3; ++k) D[i * 3 + j] += Rq[i * 3 + k] * Rp[j * 3 + k];
    const auto e = droid_matrix_to_euler(D);
    for (int k = 0; k < 3; ++k) o[3 + k] = e[k];
    o[6] = q[6] - p[6];
  }
  return a;
}

namespace {

// Reads a float32/float64 dataset of the expected shape as doubles.
std::vector<double> read_doubles(const h5::Loc& g, const std::string& name, const std::vector<int64_t>& shape,
                                 std::vector<hsize_t>* dims_out) {
  h5::DsetInfo info = h5::dset_info(g, name);
  const std::string key = g.child_key(name);
  JWM_CHECK(info.dtype == h5::Dtype::f64 || info.dtype == h5::Dtype::f32, "{}: key {}: expected float64 or float32, got {}",
            g.file, key, h5::dtype_name(info.dtype));
  std::vector<hsize_t> dims = h5::dset_expect(g, name, info.dtype, shape);
  std::size_t n = 1;
  for (hsize_t d : dims) n *= d;
  std::vector<double> v(n);
  if (info.dtype == h5::Dtype::f64) {
    h5::dset_read(g, name, h5::Dtype::f64, v.data());
  } else {
    std::vector<float> f(n);
    h5::dset_read(g, name, h5::Dtype::f32, f.data());
    std::copy(f.begin(), f.end(), v.begin());
  }
  if (dims_out) *dims_out = dims;
  return v;
}

// (T, 7) = [cartesian_position (6), gripper_position (1)] at every trajectory row.
std::vector<double> read_states(const std::string& h5path, int64_t* T_out) {
  h5::Loc f = h5::file_open(h5path, false);
  h5::Loc obs = h5::group_open(f, "observation");
  h5::Loc rs = h5::group_open(obs, "robot_state");
  std::vector<hsize_t> dims;
  std::vector<double> cart = read_doubles(rs, "cartesian_position", {-1, 6}, &dims);
  const int64_t T = static_cast<int64_t>(dims[0]);
  JWM_CHECK(T > 0, "{}: key {}: expected at least one row", h5path, rs.child_key("cartesian_position"));
  h5::DsetInfo gi = h5::dset_info(rs, "gripper_position");
  std::vector<double> grip = gi.dims.size() == 1 ? read_doubles(rs, "gripper_position", {T}, nullptr)
                                                 : read_doubles(rs, "gripper_position", {T, 1}, nullptr);
  std::vector<double> s(static_cast<std::size_t>(T * 7));
  for (int64_t t = 0; t < T; ++t) {
    for (int k = 0; k < 6; ++k) s[t * 7 + k] = cart[t * 6 + k];
    s[t * 7 + 6] = grip[t];
  }
  for (double v : s) JWM_CHECK(std::isfinite(v), "{}: key {}: non-finite robot state", h5path, rs.key);
  *T_out = T;
  return s;
}

// The camera's MP4: metadata json key → basename → <dir>/recordings/MP4/<basename>.
std::string find_video(const fs::path& dir, const std::string& camera) {
  const std::string key = camera == "left" ? "ext1_mp4_path" : "ext2_mp4_path";
  std::vector<fs::path> jsons;
  for (const auto& e : fs::directory_iterator(dir))
    if (e.is_regular_file() && e.path().extension() == ".json") jsons.push_back(e.path());
  std::sort(jsons.begin(), jsons.end());
  JWM_CHECK(!jsons.empty(), "{}: no metadata *.json in the episode directory (expected key {})", dir.string(), key);
  for (const fs::path& jp : jsons) {
    nlohmann::json j;
    const std::string text = file_read_all("DROID metadata", jp.string());  // unreadable: an error, not skipped
    try {
      j = nlohmann::json::parse(text);
    } catch (const std::exception&) {
      continue;  // the official loader also skips unparsable json files
    }
    if (!j.contains(key)) continue;
    JWM_CHECK(j[key].is_string(), "{}: key {}: expected a string path", jp.string(), key);
    const fs::path given = j[key].get<std::string>();
    const fs::path local = dir / "recordings" / "MP4" / given.filename();
    if (fs::exists(local)) return local.string();
    if (fs::exists(dir / given)) return (dir / given).string();
    JWM_FAIL("{}: key {}: video {} not found (looked for {})", jp.string(), key, given.string(), local.string());
  }
  JWM_FAIL("{}: no metadata json with key {} (camera '{}')", dir.string(), key, camera);
}

struct DroidEpisode {
  Episode ep;
  int height = 0, width = 0;
  double video_fps = 0;
  int step = 1;
};

DroidEpisode import_episode(const fs::path& dir, const DroidImportOptions& o) {
  const std::string h5path = (dir / "trajectory.h5").string();
  int64_t T = 0;
  std::vector<double> states = read_states(h5path, &T);  // (T, 7)
  const std::string vpath = find_video(dir, o.camera);
  cv::VideoCapture cap(vpath, cv::CAP_FFMPEG);
  JWM_CHECK(cap.isOpened(), "{}: cannot open video (corrupt, truncated or unsupported codec)", vpath);
  const double vfps = cap.get(cv::CAP_PROP_FPS);
  JWM_CHECK(std::isfinite(vfps) && vfps > 0, "{}: video reports frame rate {}; expected > 0", vpath, vfps);
  DroidEpisode r;
  r.video_fps = vfps;
  r.step = std::max(1, static_cast<int>(std::ceil(vfps / o.fps - 1e-9)));
  std::vector<int64_t> kept;
  std::vector<uint8_t> frames;  // (T', H, W, 3)
  cv::Mat bgr, rgb, sized;
  int64_t decoded = 0;
  while (cap.read(bgr)) {
    if (decoded % r.step == 0 && decoded < T) {
      JWM_CHECK(bgr.type() == CV_8UC3, "{}: frame {}: expected 8-bit 3-channel video", vpath, decoded);
      cv::cvtColor(bgr, rgb, cv::COLOR_BGR2RGB);
      if (o.size > 0) {
        cv::resize(rgb, sized, cv::Size(o.size, o.size), 0, 0, cv::INTER_LINEAR);
      } else {
        sized = rgb;
      }
      if (kept.empty()) r.height = sized.rows, r.width = sized.cols;
      JWM_CHECK(sized.rows == r.height && sized.cols == r.width, "{}: frame {} is {}x{}, expected {}x{}", vpath, decoded,
                sized.cols, sized.rows, r.width, r.height);
      const uint8_t* p = sized.isContinuous() ? sized.data : sized.clone().data;
      frames.insert(frames.end(), p, p + std::size_t(r.height) * r.width * 3);
      kept.push_back(decoded);
    }
    ++decoded;
  }
  JWM_CHECK(decoded > 0, "{}: no decodable frames (corrupt or truncated video)", vpath);
  // Frame i aligns with trajectory row i; a large mismatch means a truncated video or the wrong file.
  const int64_t tol = std::max<int64_t>(2, T / 50);
  JWM_CHECK(std::llabs(decoded - T) <= tol,
            "{}: decoded {} frames but {} has {} rows (expected equal within {}; truncated video?)", vpath, decoded,
            h5path, T, tol);
  const int64_t n = static_cast<int64_t>(kept.size());
  std::vector<double> sub(static_cast<std::size_t>(n * 7));  // (n, 7)
  for (int64_t i = 0; i < n; ++i)
    std::copy_n(&states[kept[i] * 7], 7, &sub[i * 7]);
  std::vector<double> act = droid_poses_to_diffs(sub, n);  // (n, 7)
  r.ep.T = n;
  r.ep.frames = std::move(frames);
  r.ep.actions.assign(act.begin(), act.end());
  r.ep.proprio.assign(sub.begin(), sub.end());
  r.ep.state = r.ep.proprio;
  return r;
}

std::vector<fs::path> list_episodes(const std::string& in) {
  std::vector<fs::path> dirs;
  JWM_CHECK(fs::exists(in), "{}: not found (expected a DROID episode directory, a tree of them, or a list file)", in);
  if (fs::is_regular_file(in)) {
    std::istringstream f(file_read_all("--data", in));
    std::string line;
    while (std::getline(f, line)) {
      // The official CSV is space-delimited with the path first.
      auto b = line.find_first_not_of(" \t\r");
      if (b == std::string::npos || line[b] == '#') continue;
      auto e = line.find_first_of(" \t\r,", b);
      fs::path p = line.substr(b, e == std::string::npos ? std::string::npos : e - b);
      if (p.filename() == "trajectory.h5") p = p.parent_path();
      if (p.is_relative()) p = fs::path(in).parent_path() / p;
      dirs.push_back(p);
    }
    JWM_CHECK(!dirs.empty(), "{}: list file names no episode directories", in);
    return dirs;
  }
  if (fs::exists(fs::path(in) / "trajectory.h5")) return {fs::path(in)};
  for (const auto& e : fs::recursive_directory_iterator(in))
    if (e.is_regular_file() && e.path().filename() == "trajectory.h5") dirs.push_back(e.path().parent_path());
  std::sort(dirs.begin(), dirs.end());
  JWM_CHECK(!dirs.empty(), "{}: no trajectory.h5 found below this directory", in);
  return dirs;
}

}  // namespace

void droid_import(const DroidImportOptions& o) {
  JWM_CHECK(o.camera == "left" || o.camera == "right", "--camera '{}': expected left or right", o.camera);
  JWM_CHECK(o.fps > 0 && std::isfinite(o.fps), "--fps {}: expected > 0", o.fps);
  JWM_CHECK(o.size >= 0, "--size {}: expected >= 0", o.size);
  JWM_CHECK(!o.out.empty(), "--out: expected an output path");
  std::vector<fs::path> dirs = list_episodes(o.in);
  std::unique_ptr<TrajectoryWriter> w;
  TrajectoryInfo info;
  int64_t written = 0, skipped = 0;
  double hz = 0;
  ProgressBar bar(o.progress, "import-droid", static_cast<int64_t>(dirs.size()), "episodes");
  for (std::size_t k = 0; k < dirs.size(); ++k) {
    DroidEpisode d;
    try {
      d = import_episode(dirs[k], o);
      JWM_CHECK(d.ep.T >= 2, "{}: only {} frame(s) at {} fps; expected at least 2", dirs[k].string(), d.ep.T, o.fps);
      if (w) {
        JWM_CHECK(d.height == info.height && d.width == info.width,
                  "{}: frames are {}x{} but earlier episodes are {}x{} (use --size to resize all)", dirs[k].string(),
                  d.width, d.height, info.width, info.height);
      }
    } catch (const Error& e) {
      if (!o.skip_bad) throw;
      std::fprintf(stderr, "import-droid: skipping %s: %s\n", dirs[k].string().c_str(), e.what());
      ++skipped;
      bar.set(static_cast<int64_t>(k + 1));
      continue;
    }
    if (!w) {
      hz = d.video_fps / d.step;
      info.env = "droid";
      info.control_hz = hz;
      info.provenance = fmt::format("jwm import-droid --in {} --camera {} --fps {} --size {} (video {} fps, step {})",
                                    o.in, o.camera, o.fps, o.size, d.video_fps, d.step);
      info.n_episodes = 0;  // known only at the end (--skip-bad)
      info.action_dim = info.proprio_dim = info.state_dim = 7;
      info.height = d.height;
      info.width = d.width;
      w = std::make_unique<TrajectoryWriter>(o.out, info);
    }
    w->write_episode(written++, d.ep);
    bar.set(static_cast<int64_t>(k + 1));
  }
  JWM_CHECK(w, "{}: none of the {} episodes could be imported", o.in, dirs.size());
  w->finalize();
  if (o.progress)
    std::fprintf(stderr, "import-droid: wrote %s: %lld episodes (%lld skipped) at %.3g Hz, %dx%d, %.1f MiB\n",
                 o.out.c_str(), (long long)written, (long long)skipped, hz, info.width, info.height,
                 fs::file_size(o.out) / 1048576.0);
}

}  // namespace jwm
