#pragma once
// Calibration of a sequence: stereo rig, shaft line (trocar constraint), IMU extrinsics,
// sensor errors and time offsets, and the world's references (gravity, magnetic field).
// Stored as mav0/trocar.yaml beside the EuRoC files; read as strictly as trocard's
// configuration (InputError names file, line and key): `format: trocar-calibration-1`, no
// unknown or duplicate key, one YAML document, plain numbers, each in a sane range (focal
// lengths (0, 1e5] px, the principal point within 2 image sizes of the image, distortion
// |k| <= 10, rotations finite and orthonormal, translations within 10 m, time offsets integer
// ns within ±1 hour, noise figures >= 0, |g_w| in [9, 10.5] m/s²).
#include <Eigen/Core>
#include <cstdint>
#include <string>
#include <vector>

#include "core/geometry/se3.h"
#include "core/models/camera.h"
#include "core/models/imu_model.h"
#include "core/models/trocar_constraint.h"

namespace trocar {

struct ImuCalibration {
  SE3d T_c_i;                 ///< IMU board in camera c0
  int64_t time_offset_ns = 0; ///< stamp = true time + offset
  double rate_hz = 220.0;
  double mag_rate_hz = 25.0;
  ImuIntrinsics intrinsics;
  ImuNoise noise;
};

struct SequenceCalibration {
  StereoRig rig;
  double camera_rate_hz = 60.0;
  TrocarConstraint constraint;
  Eigen::Vector3d p_w_trocar = Eigen::Vector3d::Zero();  ///< the world origin by construction
  Eigen::Vector3d g_w = Eigen::Vector3d(0, 0, -9.81);
  Eigen::Vector3d m_w = Eigen::Vector3d(48.6, 0, 0);     ///< µT
  std::vector<ImuCalibration> imus;
  int64_t ir_time_offset_ns = 0;
  /// The IR tracker's marker in c0. The tracker reports T_w_m (mav0/ir0/data.csv);
  /// EurocReader hands out T_w_c = T_w_m T_c_m⁻¹. Optional in the file (identity: the marker's
  /// pose is the camera's).
  SE3d T_c_m;
};

/// Writes / reads mav0/trocar.yaml.
void writeCalibration(const std::string& path, const SequenceCalibration& calib);
SequenceCalibration readCalibration(const std::string& path);
/// A rig's calibration: our trocar-calibration-1 file, or a Kalibr camchain YAML (the cameras
/// and T_c0_c1 only: cam1.T_cn_cnm1 is T_c1_c0; no shaft axis, so only vision-only odometry
/// can run on it). Throws InputError naming the file, line and key.
SequenceCalibration readRigCalibration(const std::string& path);

/// One file imported into `c` (`trocar calibrate import`), what it holds replacing c's: ours
/// (all of it), a Kalibr camchain (the cameras, T_c0_c1; with T_cam_imu and
/// timeshift_cam_imu also imu0's T_c_i and time offset), a Kalibr IMU chain (each board's noise,
/// rate, time offset and, against imu0, its pose). Throws InputError naming file, line and key.
void importCalibration(const std::string& path, SequenceCalibration* c);
/// A ROS camera_info pair (plumb_bob) into c's cameras and T_c0_c1 (from the rectification
/// matrices and the right projection's baseline).
void importRosStereo(const std::string& left, const std::string& right, SequenceCalibration* c);
/// An OpenCV FileStorage file of a stereo calibration (stereo_calib's M1 D1 M2 D2 R T, or
/// K1/K2, cameraMatrix1/2, distCoeffs1/2; image_width and image_height if present, else c's
/// resolution) into c's cameras and T_c0_c1 (R, T: p_c1 = R p_c0 + T).
void importOpenCvStereo(const std::string& path, SequenceCalibration* c);

}  // namespace trocar
