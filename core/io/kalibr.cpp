#include "core/io/kalibr.h"

#include "core/io/csv.h"

namespace trocar {
namespace {

std::string vecList(const Eigen::Vector3d& v) {
  return "[" + formatDouble(v.x()) + ", " + formatDouble(v.y()) + ", " + formatDouble(v.z()) + "]";
}

// The imu.yaml keys of a board whose readings are raw (empty for corrected ones).
std::string rawIntrinsics(const ImuIntrinsics& k) {
  const ImuIntrinsics neutral;
  if (k.b_g == neutral.b_g && k.b_a == neutral.b_a && k.d_a == neutral.d_a) return "";
  return "\n  trocar_gyroscope_bias: " + vecList(k.b_g) +
         "  # rad/s\n  trocar_accelerometer_bias: " + vecList(k.b_a) +
         "  # m/s^2\n  trocar_accelerometer_scale_divisor: " + formatDouble(k.d_a);
}

// Body frame B of EuRoC and Kalibr = imu0 (c0 if there is no IMU).
SE3d T_b_c0(const SequenceCalibration& c) {
  return c.imus.empty() ? SE3d() : c.imus[0].T_c_i.inverse();
}

}  // namespace

std::string eurocMatrixBlock(const SE3d& T) {
  const Eigen::Matrix4d M = T.matrix();
  std::string s = "  cols: 4\n  rows: 4\n  data: [";
  for (int r = 0; r < 4; ++r)
    for (int c = 0; c < 4; ++c) s += formatDouble(M(r, c)) + (r == 3 && c == 3 ? "" : ", ");
  return s + "]\n";
}

std::string kalibrMatrixRows(const SE3d& T, const std::string& indent) {
  const Eigen::Matrix4d M = T.matrix();
  std::string s;
  for (int r = 0; r < 4; ++r) {
    s += indent + "- [";
    for (int c = 0; c < 4; ++c) s += formatDouble(M(r, c)) + (c == 3 ? "]\n" : ", ");
  }
  return s;
}

std::string kalibrImuYaml(const SequenceCalibration& c) {
  // Kalibr's imu.yaml has no place for a known bias or scale: say what the readings carry.
  std::string y =
      "# Kalibr-style IMU chain. Stamps are true time + time_offset (s). Readings of a board with\n"
      "# trocar_* keys are raw: they carry those biases and the accelerometer's scale (the\n"
      "# paper's model, mav0/trocar.yaml: f = d_a (a_raw - b_a), w = w_raw - b_g). `trocar export\n"
      "# SEQUENCE --synced --out DIR` writes a copy without offsets and with the readings\n"
      "# corrected (docs/benchmark.md).\n";
  for (size_t i = 0; i < c.imus.size(); ++i) {
    const ImuCalibration& m = c.imus[i];
    const SE3d T_b_i = T_b_c0(c) * m.T_c_i;
    y += "imu" + std::to_string(i) + ":\n  T_i_b:\n" + kalibrMatrixRows(T_b_i.inverse(), "  ") +
         "  accelerometer_noise_density: " + formatDouble(m.noise.accel_noise_density) +
         "\n  accelerometer_random_walk: " + formatDouble(m.noise.accel_random_walk) +
         "\n  gyroscope_noise_density: " + formatDouble(m.noise.gyro_noise_density) +
         "\n  gyroscope_random_walk: " + formatDouble(m.noise.gyro_random_walk) + "\n  model: " +
         std::string(m.intrinsics.d_a == 1.0 ? "calibrated" : "scale-misalignment") +
         rawIntrinsics(m.intrinsics) + "\n  rostopic: /imu" + std::to_string(i) +
         "\n  time_offset: " + formatDouble(m.time_offset_ns * 1e-9) +
         "\n  update_rate: " + formatDouble(m.rate_hz) + "\n";
  }
  return y;
}

std::string kalibrCamchainYaml(const SequenceCalibration& c) {
  const PinholeRadtan* cams[2] = {&c.rig.cam0, &c.rig.cam1};
  const SE3d T_b_c[2] = {T_b_c0(c), T_b_c0(c) * c.rig.T_c0_c1};
  std::string chain;
  for (int e = 0; e < 2; ++e) {
    const PinholeRadtan& k = *cams[e];
    chain += "cam" + std::to_string(e) + ":\n  T_cam_imu:\n" +
             kalibrMatrixRows(T_b_c[e].inverse(), "  ");
    if (e == 1) chain += "  T_cn_cnm1:\n" + kalibrMatrixRows(c.rig.T_c0_c1.inverse(), "  ");
    chain += "  cam_overlaps: [" + std::string(e == 0 ? "1" : "0") +
             "]\n  camera_model: pinhole\n  distortion_coeffs: [" + formatDouble(k.k1) + ", " +
             formatDouble(k.k2) + ", " + formatDouble(k.p1) + ", " + formatDouble(k.p2) +
             "]\n  distortion_model: radtan\n  intrinsics: [" + formatDouble(k.fx) + ", " +
             formatDouble(k.fy) + ", " + formatDouble(k.cx) + ", " + formatDouble(k.cy) +
             "]\n  resolution: [" + std::to_string(k.width) + ", " + std::to_string(k.height) +
             "]\n  rostopic: /cam" + std::to_string(e) + "/image_raw\n  timeshift_cam_imu: " +
             formatDouble(c.imus.empty() ? 0.0 : c.imus[0].time_offset_ns * 1e-9) + "\n";
  }
  return chain;
}

}  // namespace trocar
