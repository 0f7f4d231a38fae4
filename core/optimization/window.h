#pragma once
// What the windowed optimisation (paper §IV-C) works on, without Ceres: a few keyframes with
// their poses and IMU means, the landmarks anchored in them (eq_res2D_new), every observation
// of those landmarks by a keyframe, and the gyroscope preintegrated between consecutive
// keyframes per board. Indices refer to this window's vectors. Keyframes marked `fixed` enter
// as constants: older keyframes that anchor landmarks observed in the window (they fix the
// gauge, see WindowOptimizer).
#include <Eigen/Core>
#include <cstdint>
#include <vector>

#include "core/geometry/se3.h"
#include "core/optimization/gyro_preintegration.h"

namespace trocar {

/// One board's means over a keyframe's interval, rotated into c0 (m/s², µT).
struct WindowImuMean {
  int board = 0;
  bool has_gravity = false;
  Eigen::Vector3d g_c = Eigen::Vector3d::Zero();  ///< -R_c_i mean(f_i): gravity as measured
  bool has_field = false;
  Eigen::Vector3d m_c = Eigen::Vector3d::Zero();  ///< R_c_i mean(m_i)
};

struct WindowKeyframe {
  int64_t t_ns = 0;
  SE3d T_c_w;          ///< the odometry's estimate: the initial value
  bool fixed = false;  ///< held constant (outside the window proper)
  std::vector<WindowImuMean> imu;
};

struct WindowLandmark {
  int anchor = 0;                                 ///< keyframe index
  Eigen::Vector3d x_c = Eigen::Vector3d::Zero();  ///< in the anchor's c0 frame, metres
};

struct WindowObservation {
  int keyframe = 0;
  int landmark = 0;
  int eye = 0;                                  ///< 0: c0, 1: c1
  Eigen::Vector2d u = Eigen::Vector2d::Zero();  ///< distorted pixels, full resolution
};

/// The gyroscope of one board from keyframe `from` to keyframe `from + 1`.
struct WindowGyro {
  int from = 0;
  int board = 0;
  GyroPreintegration preintegration;
};

struct Window {
  std::vector<WindowKeyframe> keyframes;  ///< oldest first
  std::vector<WindowLandmark> landmarks;
  std::vector<WindowObservation> observations;
  std::vector<WindowGyro> gyro;
  /// Per board: the bias the window starts from (rad/s, IMU frame) and its standard deviation.
  std::vector<Eigen::Vector3d> bias_prior;
  std::vector<double> bias_prior_sigma;
  Eigen::Vector3d p_w_trocar = Eigen::Vector3d::Zero();
  bool has_trocar = true;  ///< false: no pivot residuals (V4 before its estimate is trusted)
  Eigen::Vector3d g_w = Eigen::Vector3d(0, 0, -9.81);
  Eigen::Vector3d m_w = Eigen::Vector3d(48.6, 0, 0);
};

}  // namespace trocar
