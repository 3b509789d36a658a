// replay.cpp — `jwm env-replay` (see replay.h). Frames keep each env's render orientation (e.g. PointMaze
// frames are bottom-row-first like the reference datasets), so videos show exactly what datasets store.
#include "eval/replay.h"

#include <fmt/format.h>

#include <filesystem>
#include <fstream>
#include <opencv2/imgcodecs.hpp>
#include <opencv2/imgproc.hpp>
#include <opencv2/videoio.hpp>

#include "base/check.h"
#include "base/file_atomic.h"
#include "base/file_identity.h"

namespace fs = std::filesystem;

namespace jwm {
namespace {

// Removes a temporary output if replay_run leaves early.
struct TempPath {
  fs::path p;
  bool keep = false;
  ~TempPath() {
    if (!keep && !p.empty()) {
      std::error_code ec;
      fs::remove_all(p, ec);
    }
  }
};

}  // namespace

void replay_run(const ReplayOptions& o) {
  auto env = env_make(o.env);
  const EnvSpec sp = env->spec();
  JWM_CHECK(!o.out_csv.empty(), "env-replay: --out is required");
  file_check_not_input("env-replay: --out", o.out_csv, {{"--actions", o.actions_csv}});
  if (!o.frames_mp4.empty())
    file_check_not_input("env-replay: --frames", o.frames_mp4, {{"--actions", o.actions_csv}}, {".partial.mp4"});
  JWM_CHECK(!o.init_state.empty() || o.seed.has_value(), "env-replay: give --init-state or --seed");
  if (!o.init_state.empty())
    JWM_CHECK(static_cast<int>(o.init_state.size()) == sp.state_dim,
              "env-replay: --init-state has {} values, expected {} (the {} state dim)", o.init_state.size(),
              sp.state_dim, sp.name);
  int64_t T = 0;
  const std::vector<double> actions = replay_read_actions(o.actions_csv, sp.action_dim, T);  // (T, A)
  JWM_CHECK(o.render_size == -1 || o.render_size > 0,
            "env-replay: --render-size {}: expected a positive size (or -1: native)", o.render_size);
  const int R = o.render_size > 0 ? o.render_size : sp.render_size;
  JWM_CHECK(R > 0 && R <= 2048, "env-replay: --render-size {}: expected 1..2048", R);
  const bool frames = !o.frames_mp4.empty() || !o.frames_dir.empty();
  if (!o.frames_dir.empty()) {
    std::error_code ec;
    JWM_CHECK(!fs::exists(o.frames_dir) || (fs::is_directory(o.frames_dir) && fs::is_empty(o.frames_dir, ec)),
              "env-replay: --frames-dir {}: exists and is not an empty directory", o.frames_dir);
  }

  if (!o.init_state.empty()) {
    env->reset(0);  // clean simulator data, then the requested state
    env->set_state(o.init_state);
  } else {
    env->reset(*o.seed);
  }

  TempPath csv_tmp{fs::path(file_partial_path(o.out_csv))};
  // VideoWriter picks the container from the extension, so the temporary name keeps ".mp4".
  TempPath mp4_tmp{o.frames_mp4.empty() ? fs::path() : fs::path(o.frames_mp4 + ".partial.mp4")};
  TempPath dir_tmp{o.frames_dir.empty() ? fs::path() : fs::path(o.frames_dir + ".partial")};
  std::ofstream out(csv_tmp.p);
  JWM_CHECK(out.good(), "{}: cannot create the states CSV", csv_tmp.p.string());
  out << "t";
  for (int k = 0; k < sp.state_dim; ++k) out << ",s" << k;
  out << "\n";

  cv::VideoWriter video;
  if (!o.frames_mp4.empty()) {
    video.open(mp4_tmp.p.string(), cv::VideoWriter::fourcc('m', 'p', '4', 'v'), std::max(1.0, sp.control_hz),
               cv::Size(R, R));
    JWM_CHECK(video.isOpened(), "{}: OpenCV cannot open an mp4v video writer", o.frames_mp4);
  }
  if (!o.frames_dir.empty()) {
    std::error_code ec;
    fs::remove_all(dir_tmp.p, ec);
    fs::create_directories(dir_tmp.p, ec);
    JWM_CHECK(!ec, "{}: cannot create directory: {}", dir_tmp.p.string(), ec.message());
  }
  std::vector<uint8_t> rgb(static_cast<size_t>(R) * R * 3);  // (R, R, 3)
  cv::Mat bgr(R, R, CV_8UC3);
  for (int64_t t = 0; t <= T; ++t) {
    const auto s = env->state();
    out << t;
    for (double v : s) out << "," << fmt::format("{:.17g}", v);
    out << "\n";
    if (frames) {
      env->render(rgb.data(), R, R);
      cv::cvtColor(cv::Mat(R, R, CV_8UC3, rgb.data()), bgr, cv::COLOR_RGB2BGR);
      if (video.isOpened()) video.write(bgr);
      if (!o.frames_dir.empty()) {
        const fs::path png = dir_tmp.p / fmt::format("frame_{:06d}.png", t);
        JWM_CHECK(cv::imwrite(png.string(), bgr), "{}: cannot write PNG", png.string());
      }
    }
    if (t < T) env->step(std::span<const double>(actions.data() + t * sp.action_dim, sp.action_dim));
  }
  out.close();
  JWM_CHECK(out.good(), "{}: write failed", csv_tmp.p.string());
  if (video.isOpened()) video.release();

  std::error_code ec;
  if (!o.frames_mp4.empty()) {
    file_publish(mp4_tmp.p.string(), o.frames_mp4);
    mp4_tmp.keep = true;
  }
  if (!o.frames_dir.empty()) {
    if (fs::exists(o.frames_dir)) fs::remove(o.frames_dir, ec);  // checked empty above
    file_publish(dir_tmp.p.string(), o.frames_dir, /*dir=*/true);
    dir_tmp.keep = true;
  }
  file_publish(csv_tmp.p.string(), o.out_csv);  // last: the states CSV marks a finished replay
  csv_tmp.keep = true;
}

}  // namespace jwm
