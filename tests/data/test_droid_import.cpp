// test_droid_import.cpp — DROID raw layout import: the test writes its own small DROID-layout episodes
// (trajectory.h5 through HDF5, MP4s through cv::VideoWriter) and checks subsampling, camera choice,
// 7-d states and pose-difference actions against hand-constructed rotations; bad inputs fail in one line.
#include "data/droid_import.h"
#include "tests/test_util.h"

#include <gtest/gtest.h>

#include <cmath>
#include <filesystem>
#include <fstream>
#include <opencv2/videoio.hpp>

#include "base/check.h"
#include "data/hdf5_util.h"
#include "data/trajectory.h"
using jwm::test::error_of;

namespace fs = std::filesystem;
using namespace jwm;

namespace {

constexpr int kT = 20, kW = 32, kH = 24;
constexpr double kDelta = 0.013;  // rad of extra x-rotation per trajectory row

fs::path tmp_dir() {
  fs::path d = fs::temp_directory_path() / fmt::format("jwm_test_droid_{}", ::getpid());
  fs::create_directories(d);
  return d;
}

// Hand-made rotations: R_t = Rx(kDelta·t) · R0, applied on the left, so R_{t+k} R_tᵀ = Rx(kDelta·k) exactly
// and the pose difference between kept rows t and t+k must be (kDelta·k, 0, 0).
const double kE0[3] = {0.3, -0.2, 0.5};

std::array<double, 9> rot_x(double a) { return {1, 0, 0, 0, std::cos(a), -std::sin(a), 0, std::sin(a), std::cos(a)}; }

std::array<double, 9> mul(const std::array<double, 9>& A, const std::array<double, 9>& B) {
  std::array<double, 9> C{};
  for (int i = 0; i < 3; ++i)
    for (int j = 0; j < 3; ++j)
      for (int k = 0; k < 3; ++k) C[i * 3 + j] += A[i * 3 + k] * B[k * 3 + j];
  return C;
}

double xyz_of(int t, int k) { return k == 0 ? 0.1 * t : k == 1 ? -0.05 * t * t : 0.3; }
double grip_of(int t) { return t / 20.0; }

cv::Vec3b color_of(int cam, int t) {  // RGB
  return cam == 0 ? cv::Vec3b(uint8_t(8 * t), uint8_t(255 - 8 * t), 100) : cv::Vec3b(50, uint8_t(8 * t), 200);
}

void write_video(const fs::path& p, int cam, int frames) {
  cv::VideoWriter w(p.string(), cv::VideoWriter::fourcc('m', 'p', '4', 'v'), 30, cv::Size(kW, kH));
  ASSERT_TRUE(w.isOpened()) << p;
  for (int t = 0; t < frames; ++t) {
    cv::Vec3b rgb = color_of(cam, t);
    w.write(cv::Mat(kH, kW, CV_8UC3, cv::Scalar(rgb[2], rgb[1], rgb[0])));  // BGR
  }
}

// One DROID-layout episode directory; `video_frames` < kT makes a truncated recording.
fs::path make_episode(const std::string& name, int video_frames = kT, bool with_gripper = true) {
  fs::path d = tmp_dir() / name;
  fs::remove_all(d);
  fs::create_directories(d / "recordings" / "MP4");
  std::vector<double> cart(kT * 6), grip(kT);
  for (int t = 0; t < kT; ++t) {
    auto e = droid_matrix_to_euler(mul(rot_x(kDelta * t), droid_euler_to_matrix(kE0)));
    for (int k = 0; k < 3; ++k) cart[t * 6 + k] = xyz_of(t, k), cart[t * 6 + 3 + k] = e[k];
    grip[t] = grip_of(t);
  }
  {
    h5::Loc f = h5::file_create((d / "trajectory.h5").string());
    h5::Loc obs = h5::group_create(f, "observation");
    h5::Loc rs = h5::group_create(obs, "robot_state");
    h5::dset_write(rs, "cartesian_position", {h5::Dtype::f64, {kT, 6}, {}, 0}, cart.data());
    if (with_gripper) h5::dset_write(rs, "gripper_position", {h5::Dtype::f64, {kT}, {}, 0}, grip.data());
  }
  std::ofstream(d / "metadata_TEST.json") << R"({"wrist_mp4_path": "/orig/recordings/MP4/33333.mp4",
    "ext1_mp4_path": "/orig/x/recordings/MP4/11111.mp4", "ext2_mp4_path": "/orig/x/recordings/MP4/22222.mp4"})";
  write_video(d / "recordings" / "MP4" / "11111.mp4", 0, video_frames);
  write_video(d / "recordings" / "MP4" / "22222.mp4", 1, video_frames);
  return d;
}


DroidImportOptions opts(const fs::path& in, const std::string& out) {
  DroidImportOptions o;
  o.in = in.string();
  o.out = out;
  o.progress = false;
  return o;
}

}  // namespace

// scipy's from_euler("xyz") is extrinsic: R = Rz·Ry·Rx. Checked on quarter turns by where e_y goes.
TEST(DroidImport, EulerConventionIsExtrinsicXyz) {
  const double q = M_PI / 2;
  double ex[3] = {q, 0, 0};
  auto R = droid_euler_to_matrix(ex);  // Rx(90°): e_y → e_z
  EXPECT_NEAR(R[1], 0, 1e-12);
  EXPECT_NEAR(R[4], 0, 1e-12);
  EXPECT_NEAR(R[7], 1, 1e-12);
  double exz[3] = {q, 0, q};
  R = droid_euler_to_matrix(exz);  // extrinsic: Rz(Rx(e_y)) = Rz(e_z) = e_z; intrinsic would give −e_x
  EXPECT_NEAR(R[1], 0, 1e-12);
  EXPECT_NEAR(R[4], 0, 1e-12);
  EXPECT_NEAR(R[7], 1, 1e-12);
  double e[3] = {0.4, -1.1, 2.7};
  auto back = droid_matrix_to_euler(droid_euler_to_matrix(e));
  for (int k = 0; k < 3; ++k) EXPECT_NEAR(back[k], e[k], 1e-12);
}

TEST(DroidImport, PoseDiffsOfHandMadeRotations) {
  // Pure z rotations commute: Δ = (0, 0, c1 − c0). Gripper and xyz are plain differences.
  std::vector<double> poses = {1, 2, 3, 0, 0, 0.25, 0.5, /**/ 1.5, 1, 3, 0, 0, 0.75, 0.25};
  auto a = droid_poses_to_diffs(poses, 2);
  const double want[14] = {0.5, -1, 0, 0, 0, 0.5, -0.25, 0, 0, 0, 0, 0, 0, 0};
  for (int k = 0; k < 14; ++k) EXPECT_NEAR(a[k], want[k], 1e-12) << k;
}

TEST(DroidImport, LeftCameraAt4Fps) {
  fs::path ep = make_episode("ep_left");
  std::string out = (tmp_dir() / "left.h5").string();
  droid_import(opts(ep, out));
  TrajectoryReader r(out);
  const TrajectoryInfo& in = r.info();
  EXPECT_EQ(in.env, "droid");
  EXPECT_DOUBLE_EQ(in.control_hz, 30.0 / 8);  // step ceil(30 / 4) = 8
  EXPECT_EQ(in.action_dim, 7);
  EXPECT_EQ(in.proprio_dim, 7);
  EXPECT_EQ(in.height, kH);
  EXPECT_EQ(in.width, kW);
  ASSERT_EQ(r.n_episodes(), 1);
  Episode e = r.read_episode(0);
  const int kept[] = {0, 8, 16};
  ASSERT_EQ(e.T, 3);
  for (int i = 0; i < 3; ++i) {
    const int t = kept[i];
    // Video frame kept[i] (lossy MPEG-4 of a flat colour: within a few levels).
    const uint8_t* px = &e.frames[(i * kH * kW + (kH / 2) * kW + kW / 2) * 3];
    cv::Vec3b want = color_of(0, t);
    for (int c = 0; c < 3; ++c) EXPECT_NEAR(px[c], want[c], 6) << "frame " << i << " channel " << c;
    for (int k = 0; k < 3; ++k) EXPECT_NEAR(e.proprio[i * 7 + k], xyz_of(t, k), 1e-6);
    EXPECT_NEAR(e.proprio[i * 7 + 6], grip_of(t), 1e-6);
    EXPECT_EQ(std::vector<float>(e.state.begin() + i * 7, e.state.begin() + i * 7 + 7),
              std::vector<float>(e.proprio.begin() + i * 7, e.proprio.begin() + i * 7 + 7));
  }
  for (int i = 0; i < 2; ++i) {
    const float* a = &e.actions[i * 7];
    const int t0 = kept[i], t1 = kept[i + 1];
    for (int k = 0; k < 3; ++k) EXPECT_NEAR(a[k], xyz_of(t1, k) - xyz_of(t0, k), 1e-6) << "step " << i;
    EXPECT_NEAR(a[3], kDelta * (t1 - t0), 1e-6) << "relative rotation R_{t+1} R_tᵀ about x";
    EXPECT_NEAR(a[4], 0, 1e-6);
    EXPECT_NEAR(a[5], 0, 1e-6);
    EXPECT_NEAR(a[6], grip_of(t1) - grip_of(t0), 1e-6);
  }
  for (int k = 0; k < 7; ++k) EXPECT_EQ(e.actions[2 * 7 + k], 0.f) << "last action is zero padding";
}

TEST(DroidImport, RightCameraTreeAndResize) {
  fs::path root = tmp_dir() / "tree";
  fs::remove_all(root);
  fs::create_directories(root / "lab");
  fs::rename(make_episode("tmp_b"), root / "lab" / "b");
  fs::rename(make_episode("tmp_a"), root / "lab" / "a");
  std::string out = (tmp_dir() / "right.h5").string();
  DroidImportOptions o = opts(root, out);
  o.camera = "right";
  o.fps = 15;  // step 2
  o.size = 16;
  droid_import(o);
  TrajectoryReader r(out);
  EXPECT_EQ(r.n_episodes(), 2);
  EXPECT_EQ(r.info().height, 16);
  EXPECT_EQ(r.info().width, 16);
  Episode e = r.read_episode(1);
  ASSERT_EQ(e.T, 10);
  for (int i = 0; i < 10; ++i) {
    const uint8_t* px = &e.frames[(i * 256 + 8 * 16 + 8) * 3];
    cv::Vec3b want = color_of(1, 2 * i);
    for (int c = 0; c < 3; ++c) EXPECT_NEAR(px[c], want[c], 6) << "frame " << i;
  }
  EXPECT_NEAR(e.actions[3], kDelta * 2, 1e-6);
}

TEST(DroidImport, BadInputsFailInOneLine) {
  std::string out = (tmp_dir() / "bad.h5").string();
  // Corrupt MP4.
  fs::path ep = make_episode("ep_corrupt");
  std::ofstream(ep / "recordings" / "MP4" / "11111.mp4", std::ios::trunc) << "not a video at all";
  std::string e = error_of([&] { droid_import(opts(ep, out)); });
  EXPECT_NE(e.find("11111.mp4"), std::string::npos) << e;
  EXPECT_EQ(e.find('\n'), std::string::npos) << e;
  EXPECT_FALSE(fs::exists(out));
  // Truncated recording: the video is much shorter than the trajectory.
  ep = make_episode("ep_short", 10);
  e = error_of([&] { droid_import(opts(ep, out)); });
  EXPECT_NE(e.find("decoded 10 frames"), std::string::npos) << e;
  // Missing key.
  ep = make_episode("ep_nogrip", kT, false);
  e = error_of([&] { droid_import(opts(ep, out)); });
  EXPECT_NE(e.find("trajectory.h5"), std::string::npos) << e;
  EXPECT_NE(e.find("/observation/robot_state/gripper_position"), std::string::npos) << e;
  EXPECT_FALSE(fs::exists(out));
  // Missing metadata json.
  ep = make_episode("ep_nojson");
  fs::remove(ep / "metadata_TEST.json");
  e = error_of([&] { droid_import(opts(ep, out)); });
  EXPECT_NE(e.find("json"), std::string::npos) << e;
  // --skip-bad imports what it can.
  fs::path root = tmp_dir() / "mixed";
  fs::remove_all(root);
  fs::create_directories(root);
  fs::rename(make_episode("tmp_good"), root / "good");
  fs::rename(make_episode("tmp_bad", kT, false), root / "bad");
  DroidImportOptions o = opts(root, out);
  o.skip_bad = true;
  droid_import(o);
  EXPECT_EQ(TrajectoryReader(out).n_episodes(), 1);
}

namespace {
// Removes this process's scratch directory after all tests.
struct ScratchCleanup : ::testing::Environment {
  void TearDown() override { std::error_code ec; fs::remove_all(fs::temp_directory_path() / fmt::format("jwm_test_droid_{}", ::getpid()), ec); }
};
const auto* const kScratchCleanup = ::testing::AddGlobalTestEnvironment(new ScratchCleanup);
}  // namespace
