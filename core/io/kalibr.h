#pragma once
// Kalibr's calibration files for a rig (what Kalibr-reading VIO systems take): the camera chain
// camchain-imucam.yaml (each camera's T_cam_imu against imu0, cam1's T_cn_cnm1 = T_c1_c0,
// timeshift_cam_imu: t_imu = t_cam + shift) and the IMU chain imu.yaml (each board's noise
// figures, T_i_b against imu0, time_offset; a board whose readings are raw also has our
// trocar_* keys, since Kalibr's `model: calibrated` would not be true of them). Written into
// every sequence (core/io/euroc.h) and by `trocar calibrate export`; read by `import`.
#include <string>

#include "core/geometry/se3.h"
#include "core/io/calibration.h"

namespace trocar {

std::string kalibrCamchainYaml(const SequenceCalibration& c);
std::string kalibrImuYaml(const SequenceCalibration& c);

/// A 4x4 transform as Kalibr writes it: one "- [a, b, c, d]" row per line after `indent`.
std::string kalibrMatrixRows(const SE3d& T, const std::string& indent);
/// A 4x4 transform as EuRoC's sensor.yaml writes it (cols, rows, data).
std::string eurocMatrixBlock(const SE3d& T);

}  // namespace trocar
