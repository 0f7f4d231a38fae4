#pragma once
// Where a board lay still in a recording (`trocar calibrate imu`). A sample is at rest when,
// over the window centred on it, every axis of the accelerometer and of the gyroscope varies
// no more than their noise allows and the gyroscope's mean is below a turn's rate. A rest is a
// run of such samples at least `min_rest_s` long, less `trim_s` at each end (where the turn
// into or out of it fades). Paper §V-B: the calibration assumes constant velocity; its
// readings are then the specific force −g alone and the field alone.
#include <Eigen/Core>
#include <cstdint>
#include <vector>

namespace trocar {

struct ImuSeries {
  std::vector<int64_t> t_ns;
  std::vector<Eigen::Vector3d> gyro;   ///< rad/s, raw
  std::vector<Eigen::Vector3d> accel;  ///< m/s², raw
};

struct RestOptions {
  double window_s = 0.4;
  double min_rest_s = 1.0;
  double trim_s = 0.2;
  double accel_std_max = 0.08;  ///< m/s² per axis (white noise of a BMI160 at 220 Hz: 0.027)
  double gyro_std_max = 0.006;  ///< rad/s per axis (0.0018)
  double gyro_mean_max = 0.05;  ///< rad/s: 3 °/s, well above any gyro bias
};

struct RestInterval {
  int64_t t0_ns = 0, t1_ns = 0;                     ///< first and last sample's stamps
  int first = 0, count = 0;                         ///< samples [first, first + count)
  Eigen::Vector3d accel = Eigen::Vector3d::Zero();  ///< mean reading
  Eigen::Vector3d gyro = Eigen::Vector3d::Zero();
  Eigen::Vector3d accel_std = Eigen::Vector3d::Zero();  ///< per axis, of one sample
  Eigen::Vector3d gyro_std = Eigen::Vector3d::Zero();
};

/// The rests of `s` in time order. Throws InputError when `s` is unordered or its sizes differ.
std::vector<RestInterval> findRests(const ImuSeries& s, const RestOptions& o = {});

}  // namespace trocar
