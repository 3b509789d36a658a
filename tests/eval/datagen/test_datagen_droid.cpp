// test_datagen_droid.cpp — the DROID-layout recorder: trajectory.h5 keys/shapes (HDF5 C API), metadata
// json, MP4 frame counts (cv::VideoCapture), frame ↔ row alignment, determinism by (seed, episode),
// commanded-vs-reached poses, and bad-input errors that leave nothing behind.
#include "tests/test_util.h"
#include <gtest/gtest.h>
#include <hdf5.h>

#include <filesystem>
#include <fstream>
#include <nlohmann/json.hpp>
#include <opencv2/imgproc.hpp>
#include <opencv2/videoio.hpp>

#include "comm/comm.h"
#include "eval/datagen/datagen.h"
#include "eval/envs/tabletop_env.h"

JWM_TEST_MPI_ENVIRONMENT()

namespace fs = std::filesystem;

namespace jwm {
namespace {


fs::path tmp_root() {
  const fs::path p = fs::temp_directory_path() / fmt::format("jwm_test_droid_{}", getpid());
  fs::create_directories(p);
  return p;
}

void run(const fs::path& out, int64_t episodes, int64_t steps, uint64_t seed, int R) {
  Comm comm;
  DatagenOptions o;
  o.env = "tabletop";
  o.format = "droid";
  o.out = out.string();
  o.episodes = episodes;
  o.steps = steps;
  o.seed = seed;
  o.render_size = R;
  o.progress = false;
  datagen_droid_run(comm, o);
}

// Reads a float64 dataset; returns its dims in *dims.
std::vector<double> read_f64(const fs::path& file, const std::string& key, std::vector<hsize_t>* dims) {
  const hid_t f = H5Fopen(file.c_str(), H5F_ACC_RDONLY, H5P_DEFAULT);
  EXPECT_GE(f, 0) << file;
  const hid_t d = H5Dopen2(f, key.c_str(), H5P_DEFAULT);
  EXPECT_GE(d, 0) << key;
  std::vector<double> v;
  if (d >= 0) {
    const hid_t sp = H5Dget_space(d);
    const int nd = H5Sget_simple_extent_ndims(sp);
    dims->assign(nd, 0);
    H5Sget_simple_extent_dims(sp, dims->data(), nullptr);
    hsize_t n = 1;
    for (auto x : *dims) n *= x;
    v.resize(n);
    const hid_t t = H5Dget_type(d);
    EXPECT_EQ(H5Tget_class(t), H5T_FLOAT);
    EXPECT_EQ(H5Tget_size(t), 8u);
    H5Tclose(t);
    H5Dread(d, H5T_NATIVE_DOUBLE, H5S_ALL, H5S_ALL, H5P_DEFAULT, v.data());
    H5Sclose(sp);
    H5Dclose(d);
  }
  H5Fclose(f);
  return v;
}

nlohmann::json read_metadata(const fs::path& ep) {
  for (const auto& e : fs::directory_iterator(ep))
    if (e.path().extension() == ".json") {
      std::ifstream in(e.path());
      return nlohmann::json::parse(in);
    }
  ADD_FAILURE() << "no metadata json in " << ep;
  return {};
}

TEST(DatagenDroid, LayoutKeysShapesVideosAndAlignment) {
  const fs::path root = tmp_root(), out = root / "droid_a";
  fs::remove_all(out);
  const int64_t N = 2, T = 8;
  const int R = 48;
  run(out, N, T, 7, R);
  EXPECT_FALSE(fs::exists(out.string() + ".partial"));
  // episodes.csv lists every episode directory.
  std::ifstream csv(out / "episodes.csv");
  std::vector<std::string> lines;
  for (std::string l; std::getline(csv, l);) lines.push_back(l);
  ASSERT_EQ(lines.size(), size_t(N));
  for (int64_t i = 0; i < N; ++i) {
    const fs::path ep = lines[i];
    ASSERT_TRUE(fs::exists(ep / "trajectory.h5")) << ep;
    const fs::path h5 = ep / "trajectory.h5";
    std::vector<hsize_t> dims;
    const auto cart = read_f64(h5, "observation/robot_state/cartesian_position", &dims);
    EXPECT_EQ(dims, (std::vector<hsize_t>{T, 6}));
    const auto grip = read_f64(h5, "observation/robot_state/gripper_position", &dims);
    EXPECT_EQ(dims, (std::vector<hsize_t>{T}));
    const auto acart = read_f64(h5, "action/cartesian_position", &dims);
    EXPECT_EQ(dims, (std::vector<hsize_t>{T, 6}));
    read_f64(h5, "action/gripper_position", &dims);
    EXPECT_EQ(dims, (std::vector<hsize_t>{T}));
    for (double g : grip) {
      EXPECT_GE(g, 0);
      EXPECT_LE(g, 1);
    }
    // The commanded absolute pose of row t is (nearly) reached at row t+1 (4 Hz, settled controller).
    for (int64_t t = 0; t + 1 < T; ++t)
      for (int k = 0; k < 3; ++k) EXPECT_NEAR(cart[(t + 1) * 6 + k], acart[t * 6 + k], 0.012) << "t=" << t;

    const auto meta = read_metadata(ep);
    for (const char* role : {"ext1", "ext2", "wrist"}) {
      const std::string key = std::string(role) + "_mp4_path";
      ASSERT_TRUE(meta.contains(key)) << key;
      const std::string rel = meta[key];
      EXPECT_EQ(fs::path(rel).parent_path(), fs::path("recordings/MP4"));
      const fs::path mp4 = ep / rel;
      ASSERT_TRUE(fs::exists(mp4)) << mp4;
      const std::string serial = meta[std::string(role) + "_cam_serial"];
      EXPECT_EQ(mp4.stem().string(), serial);
      read_f64(h5, "observation/camera_extrinsics/" + serial + "_left", &dims);
      EXPECT_EQ(dims, (std::vector<hsize_t>{T, 6}));
      cv::VideoCapture cap(mp4.string());
      ASSERT_TRUE(cap.isOpened()) << mp4;
      EXPECT_NEAR(cap.get(cv::CAP_PROP_FPS), 4.0, 1e-6);
      int frames = 0;
      cv::Mat f, first;
      while (cap.read(f)) {
        if (frames == 0) first = f.clone();
        EXPECT_EQ(f.cols, R);
        EXPECT_EQ(f.rows, R);
        ++frames;
      }
      EXPECT_EQ(frames, T) << mp4;
      EXPECT_EQ(meta["trajectory_length"], T);
      if (i == 0 && std::string(role) == "ext1") {
        // Frame 0 is the initial state: compare with the row-0 pose's own render (lossy codec → loose).
        auto env = tabletop_make(TabletopTask::reach);
        std::vector<double> s0 = env->state();
        std::vector<uint8_t> img(R * R * 3);
        // Rebuild the initial state: the recorder reset with its episode seed; find it by matching row 0.
        bool found = false;
        for (const auto& m : meta.items())
          if (m.key() == "episode_seed") {
            env->reset(m.value().get<uint64_t>() & 0xffffffffull);
            found = true;
          }
        ASSERT_TRUE(found);
        const auto p = env->proprio();
        for (int k = 0; k < 6; ++k) EXPECT_DOUBLE_EQ(p[k], cart[k]);
        env->render(img.data(), R, R);
        cv::Mat rgb(R, R, CV_8UC3, img.data()), bgr;
        cv::cvtColor(rgb, bgr, cv::COLOR_RGB2BGR);
        cv::Mat diff;
        cv::absdiff(bgr, first, diff);
        EXPECT_LT(cv::mean(diff)[0], 12.0);
      }
    }
  }
  // Refuses to overwrite an existing output.
  EXPECT_THROW(run(out, 1, 6, 7, 32), std::exception);
  fs::remove_all(root);
}

std::vector<double> ep_cart(const fs::path& out, int64_t i) {
  std::vector<hsize_t> dims;
  return read_f64(out / fmt::format("episode_{:06d}", i) / "trajectory.h5", "observation/robot_state/cartesian_position",
                  &dims);
}

std::string file_bytes(const fs::path& p) {
  std::ifstream in(p, std::ios::binary);
  EXPECT_TRUE(in.good()) << p;
  return std::string(std::istreambuf_iterator<char>(in), {});
}

TEST(DatagenDroid, DeterministicBySeedAndEpisodeIndexOnly) {
  const fs::path root = tmp_root();
  run(root / "a", 2, 6, 3, 24);
  run(root / "b", 3, 6, 3, 24);  // a different episode count must not change episodes 0 and 1
  run(root / "c", 2, 6, 4, 24);
  EXPECT_EQ(ep_cart(root / "a", 0), ep_cart(root / "b", 0));
  EXPECT_EQ(ep_cart(root / "a", 1), ep_cart(root / "b", 1));
  // Byte-identical files (no HDF5 timestamps, deterministic encoder input).
  for (const char* f : {"trajectory.h5", "recordings/MP4/11000001.mp4"})
    EXPECT_EQ(file_bytes(root / "a" / "episode_000001" / f), file_bytes(root / "b" / "episode_000001" / f)) << f;
  EXPECT_NE(ep_cart(root / "a", 0), ep_cart(root / "c", 0));
  EXPECT_NE(ep_cart(root / "a", 0), ep_cart(root / "a", 1));
  fs::remove_all(root);
}

TEST(DatagenDroid, BadOptionsFailWithoutOutput) {
  const fs::path root = tmp_root(), out = root / "bad";
  Comm comm;
  DatagenOptions o;
  o.env = "pusht";
  o.format = "droid";
  o.out = out.string();
  o.progress = false;
  EXPECT_THROW(datagen_droid_run(comm, o), std::exception);
  o.env = "tabletop";
  o.steps = 3;
  EXPECT_THROW(datagen_droid_run(comm, o), std::exception);
  EXPECT_FALSE(fs::exists(out));
  EXPECT_FALSE(fs::exists(out.string() + ".partial"));
  fs::remove_all(root);
}

}  // namespace
}  // namespace jwm
