// calibrate import | export: ours through Kalibr's files and back, an OpenCV FileStorage stereo
// calibration and a ROS camera_info pair (written here with OpenCV as the independent oracle:
// cv::stereoRectify's R1 R2 P2) into the same rig, and malformed files named.
#include <gtest/gtest.h>

#include <filesystem>
#include <fstream>
#include <opencv2/calib3d.hpp>
#include <opencv2/core.hpp>
#include <string>

#include "core/io/calibration.h"
#include "tests/unit/run_command.h"

namespace trocar {
namespace {

CommandResult trocar(const std::string& args) {
  return runCommand(std::string(TROCAR_BIN_DIR) + "/trocar " + args);
}

SequenceCalibration sampleRig() {
  SequenceCalibration c;
  c.rig.cam0 = PinholeRadtan::fromHorizontalFov(1280, 720, 1.3);
  c.rig.cam0.k1 = -0.28, c.rig.cam0.k2 = 0.09, c.rig.cam0.p1 = 4e-4, c.rig.cam0.p2 = -3e-4;
  c.rig.cam0.finalize();
  c.rig.cam1 = c.rig.cam0;
  c.rig.cam1.fx += 1.5, c.rig.cam1.cx += 0.8;
  c.rig.cam1.finalize();
  c.rig.T_c0_c1 = SE3d(SO3d::exp({0.001, 0.0026, -0.0004}), {0.0045, 3e-5, -2e-5});
  for (int b = 0; b < 2; ++b) {
    ImuCalibration i;
    i.T_c_i = SE3d(SO3d::exp({1.57, 0.1 * b, 3.1 * b}), {0.03 - 0.05 * b, 0.02 * b, -0.3});
    i.time_offset_ns = 166'000'000 + b * 1000;
    i.noise.gyro_noise_density = 1.5e-4 + b * 1e-5;
    c.imus.push_back(i);
  }
  return c;
}

void expectSameRig(const StereoRig& a, const StereoRig& b, double tol) {
  for (const auto& [x, y] : {std::pair{&a.cam0, &b.cam0}, std::pair{&a.cam1, &b.cam1}}) {
    EXPECT_NEAR(x->fx, y->fx, tol);
    EXPECT_NEAR(x->cy, y->cy, tol);
    EXPECT_NEAR(x->k1, y->k1, tol);
    EXPECT_NEAR(x->p2, y->p2, tol);
    EXPECT_EQ(x->width, y->width);
  }
  EXPECT_LT((a.T_c0_c1.matrix() - b.T_c0_c1.matrix()).norm(), tol);
}

TEST(CalibrateIo, OursThroughKalibrAndBackIsTheSameRig) {
  const std::string d = ::testing::TempDir() + "/calib_io_kalibr";
  std::filesystem::remove_all(d);
  std::filesystem::create_directories(d);
  const SequenceCalibration c = sampleRig();
  writeCalibration(d + "/rig.yaml", c);
  ASSERT_EQ(trocar("calibrate export " + d + "/rig.yaml --kalibr " + d + "/kalibr").code, 0);
  const CommandResult r = trocar("calibrate import " + d + "/kalibr/camchain-imucam.yaml " + d +
                                 "/kalibr/imu.yaml --out " + d + "/back.yaml");
  ASSERT_EQ(r.code, 0) << r.out;
  const SequenceCalibration b = readCalibration(d + "/back.yaml");
  expectSameRig(b.rig, c.rig, 1e-9);
  ASSERT_EQ(b.imus.size(), 2u);
  for (size_t k = 0; k < 2; ++k) {
    EXPECT_LT((b.imus[k].T_c_i.matrix() - c.imus[k].T_c_i.matrix()).norm(), 1e-9) << k;
    EXPECT_EQ(b.imus[k].time_offset_ns, c.imus[k].time_offset_ns) << k;
    EXPECT_DOUBLE_EQ(b.imus[k].noise.gyro_noise_density, c.imus[k].noise.gyro_noise_density);
  }
  // A Kalibr key of the wrong kind names the file, line and key.
  std::ofstream(d + "/bad.yaml") << "imu0:\n  accelerometer_noise_density: fast\n";
  const CommandResult bad = trocar("calibrate import " + d + "/bad.yaml --calibration " + d +
                                   "/rig.yaml --out " + d + "/x.yaml");
  EXPECT_EQ(bad.code, 2);
  EXPECT_NE(bad.out.find("bad.yaml:2: imu0.accelerometer_noise_density"), std::string::npos)
      << bad.out;
  EXPECT_FALSE(std::filesystem::exists(d + "/x.yaml"));
  std::filesystem::remove_all(d);
}

// OpenCV's own files: stereo_calib's FileStorage, and the ROS pair from cv::stereoRectify.
TEST(CalibrateIo, OpenCvAndRosFilesGiveTheRigTheyDescribe) {
  const std::string d = ::testing::TempDir() + "/calib_io_cv";
  std::filesystem::remove_all(d);
  std::filesystem::create_directories(d);
  const SequenceCalibration c = sampleRig();
  auto K = [](const PinholeRadtan& p) -> cv::Mat {
    return (cv::Mat_<double>(3, 3) << p.fx, 0, p.cx, 0, p.fy, p.cy, 0, 0, 1);
  };
  auto D = [](const PinholeRadtan& p) -> cv::Mat {
    return (cv::Mat_<double>(1, 5) << p.k1, p.k2, p.p1, p.p2, p.k3);
  };
  const SE3d T_c1_c0 = c.rig.T_c0_c1.inverse();
  cv::Mat R(3, 3, CV_64F), T(3, 1, CV_64F);
  for (int i = 0; i < 9; ++i) R.at<double>(i) = T_c1_c0.so3().matrix()(i / 3, i % 3);
  for (int i = 0; i < 3; ++i) T.at<double>(i) = T_c1_c0.translation()(i);
  {
    cv::FileStorage fs(d + "/stereo.yml", cv::FileStorage::WRITE);
    fs << "image_width" << 1280 << "image_height" << 720 << "M1" << K(c.rig.cam0) << "D1"
       << D(c.rig.cam0) << "M2" << K(c.rig.cam1) << "D2" << D(c.rig.cam1) << "R" << R << "T" << T;
  }
  ASSERT_EQ(trocar("calibrate import " + d + "/stereo.yml --out " + d + "/cv.yaml").code, 0);
  expectSameRig(readCalibration(d + "/cv.yaml").rig, c.rig, 1e-9);

  cv::Mat R1, R2, P1, P2, Q;
  cv::stereoRectify(K(c.rig.cam0), D(c.rig.cam0), K(c.rig.cam1), D(c.rig.cam1), {1280, 720}, R, T,
                    R1, R2, P1, P2, Q);
  auto ros = [&](const std::string& path, const PinholeRadtan& p, const cv::Mat& Rr,
                 const cv::Mat& P) {
    auto list = [](const cv::Mat& m) {
      std::string s;
      char b[40];
      for (size_t i = 0; i < m.total(); ++i)
        std::snprintf(b, sizeof b, "%s%.17g", i ? ", " : "", m.at<double>(static_cast<int>(i))),
            s += b;
      return s;
    };
    std::ofstream f(path);
    f << "image_width: 1280\nimage_height: 720\ncamera_name: eye\ncamera_matrix:\n  rows: 3\n  "
         "cols: 3\n  data: ["
      << list(K(p))
      << "]\ndistortion_model: plumb_bob\ndistortion_coefficients:\n  rows: 1\n  cols: 5\n  data: "
         "[";
    f << list(D(p));
    f << "]\nrectification_matrix:\n  rows: 3\n  cols: 3\n  data: [" << list(Rr)
      << "]\nprojection_matrix:\n  rows: 3\n  cols: 4\n  data: [" << list(P) << "]\n";
  };
  ros(d + "/left.yaml", c.rig.cam0, R1, P1);
  ros(d + "/right.yaml", c.rig.cam1, R2, P2);
  const CommandResult r =
      trocar("calibrate import " + d + "/left.yaml " + d + "/right.yaml --out " + d + "/ros.yaml");
  ASSERT_EQ(r.code, 0) << r.out;
  expectSameRig(readCalibration(d + "/ros.yaml").rig, c.rig, 1e-9);
  EXPECT_EQ(trocar("calibrate import " + d + "/left.yaml --out " + d + "/x.yaml").code,
            2);  // no pair
  std::ofstream(d + "/junk.yml") << "%YAML:1.0\nM1: 3\n";
  const CommandResult junk = trocar("calibrate import " + d + "/junk.yml --out " + d + "/x.yaml");
  EXPECT_EQ(junk.code, 2);
  EXPECT_NE(junk.out.find("junk.yml"), std::string::npos) << junk.out;
  EXPECT_FALSE(std::filesystem::exists(d + "/x.yaml"));
  std::filesystem::remove_all(d);
}

}  // namespace
}  // namespace trocar
