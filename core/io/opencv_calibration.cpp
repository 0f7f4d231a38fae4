// OpenCV FileStorage stereo calibrations (core/io/calibration.h's importOpenCvStereo): read
// with cv::FileStorage, whose format (%YAML:1.0, !!opencv-matrix) yaml-cpp does not take.
#include <opencv2/core.hpp>
#include <string>

#include "core/io/calibration.h"
#include "core/util/error.h"

namespace trocar {
namespace {

cv::Mat firstOf(const cv::FileStorage& fs, std::initializer_list<const char*> names,
                const std::string& path, const char* what, int rows, int cols) {
  for (const char* n : names) {
    cv::Mat m;
    fs[n] >> m;
    if (m.empty()) continue;
    m.convertTo(m, CV_64F);
    if (static_cast<int>(m.total()) < rows * cols)
      throw InputError(path + ": " + n + ": expected " + std::to_string(rows) + "x" +
                       std::to_string(cols) + " numbers, got " + std::to_string(m.total()));
    return m.reshape(1, 1);
  }
  std::string list;
  for (const char* n : names) list += std::string(list.empty() ? "" : ", ") + n;
  throw InputError(path + ": no " + what + " (looked for " + list + ")");
}

PinholeRadtan camera(const cv::Mat& K, const cv::Mat& D, const PinholeRadtan& size) {
  PinholeRadtan c = size;
  c.fx = K.at<double>(0), c.fy = K.at<double>(4), c.cx = K.at<double>(2), c.cy = K.at<double>(5);
  c.k1 = D.at<double>(0), c.k2 = D.at<double>(1), c.p1 = D.at<double>(2), c.p2 = D.at<double>(3);
  c.k3 = D.total() > 4 ? D.at<double>(4) : 0.0;
  c.finalize();
  return c;
}

}  // namespace

namespace {

void importStereo(const std::string& path, SequenceCalibration* c) {
  cv::FileStorage fs;
  try {
    if (!fs.open(path, cv::FileStorage::READ)) throw InputError(path + ": cannot open");
  } catch (const cv::Exception& e) {
    throw InputError(path + ": not an OpenCV FileStorage file (" + e.msg + ")");
  }
  const cv::Mat K1 = firstOf(fs, {"M1", "K1", "cameraMatrix1"}, path, "left camera matrix", 3, 3);
  const cv::Mat D1 = firstOf(fs, {"D1", "distCoeffs1"}, path, "left distortion", 1, 4);
  const cv::Mat K2 = firstOf(fs, {"M2", "K2", "cameraMatrix2"}, path, "right camera matrix", 3, 3);
  const cv::Mat D2 = firstOf(fs, {"D2", "distCoeffs2"}, path, "right distortion", 1, 4);
  const cv::Mat R = firstOf(fs, {"R"}, path, "rotation R (p_c1 = R p_c0 + T)", 3, 3);
  const cv::Mat T = firstOf(fs, {"T"}, path, "translation T", 3, 1);
  PinholeRadtan size = c->rig.cam0;
  if (!fs["image_width"].empty()) size.width = static_cast<int>(fs["image_width"]);
  if (!fs["image_height"].empty()) size.height = static_cast<int>(fs["image_height"]);
  if (size.width <= 0 || size.height <= 0)
    throw InputError(path +
                     ": no image_width / image_height, and no calibration to take them from");
  c->rig.cam0 = camera(K1, D1, size);
  c->rig.cam1 = camera(K2, D2, size);
  Eigen::Matrix3d R_c1_c0;
  for (int i = 0; i < 9; ++i) R_c1_c0(i / 3, i % 3) = R.at<double>(i);
  if ((R_c1_c0.transpose() * R_c1_c0 - Eigen::Matrix3d::Identity()).norm() > 1e-6)
    throw InputError(path + ": R: not a rotation");
  const SE3d T_c1_c0(SO3d::fromMatrix(R_c1_c0),
                     Eigen::Vector3d(T.at<double>(0), T.at<double>(1), T.at<double>(2)));
  c->rig.T_c0_c1 = T_c1_c0.inverse();
}

}  // namespace

void importOpenCvStereo(const std::string& path, SequenceCalibration* c) {
  try {
    importStereo(path, c);
  } catch (const cv::Exception& e) {  // a node of the wrong kind: OpenCV asserts
    throw InputError(path + ": not a stereo calibration OpenCV can read (" + e.err + ")");
  }
}

}  // namespace trocar
