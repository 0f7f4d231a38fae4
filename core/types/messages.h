#pragma once
// Typed messages between stages. Time is int64_t t_ns on one monotonic clock.
#include <Eigen/Core>
#include <cstdint>

#include "core/geometry/se3.h"
#include "core/types/image.h"

namespace trocar {

/// One gyroscope + accelerometer sample of IMU `imu`, in that IMU's frame i.
struct ImuSample {
  int64_t t_ns = 0;
  int imu = 0;
  Eigen::Vector3d gyro_i = Eigen::Vector3d::Zero();   ///< rad/s
  Eigen::Vector3d accel_i = Eigen::Vector3d::Zero();  ///< specific force, m/s^2
};

/// One magnetometer sample of IMU board `imu`, in that IMU's frame i.
struct MagSample {
  int64_t t_ns = 0;
  int imu = 0;
  Eigen::Vector3d mag_i = Eigen::Vector3d::Zero();  ///< µT
};

/// A pose of camera c0 in the world (trocar) frame.
struct PoseStamped {
  int64_t t_ns = 0;
  SE3d T_w_c;
};

/// A stereo pair captured at t_ns (left = c0, right = c1).
struct StereoFrame {
  int64_t t_ns = 0;
  int64_t sequence = 0;
  ImageU8 left;
  ImageU8 right;
};

}  // namespace trocar
