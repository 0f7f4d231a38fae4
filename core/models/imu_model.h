#pragma once
// IMU measurement models, DESIGN.md §5 and paper §V-B.
//   gyroscope      ω̃ = ω_i + b_g + n_g,               b_g random walk
//   accelerometer  ã = (a - g)_i / d_a + b_a + n_a,    b_a random walk  (specific force f = a - g)
//   magnetometer   m̃ = m_i / d_m + b_m + n_m           (m_i: field at the IMU, incl. distortion)
// Noise densities follow Kalibr's imu.yaml: σ_discrete = density / sqrt(Δt) for white noise,
// density * sqrt(Δt) per step for the bias random walks.
#include <Eigen/Core>
#include <cstdint>
#include <random>
#include <vector>

#include "core/types/messages.h"

namespace trocar {

constexpr double kGravityNorm = 9.81;  ///< m/s², the paper's value
/// Gravity in the world frame (z against gravity).
inline Eigen::Vector3d gravityWorld() { return Eigen::Vector3d(0.0, 0.0, -kGravityNorm); }

struct ImuNoise {
  double gyro_noise_density = 1.2e-4;   ///< rad/s/√Hz   (BMI160 ≈ 0.007 °/s/√Hz)
  double gyro_random_walk = 2.0e-5;     ///< rad/s²/√Hz
  double accel_noise_density = 1.8e-3;  ///< m/s²/√Hz    (BMI160 ≈ 180 µg/√Hz)
  double accel_random_walk = 3.0e-4;    ///< m/s³/√Hz
  double mag_noise_ut = 0.4;            ///< µT per sample
};

/// Sensor errors of the paper's model; `correct*` invert it.
struct ImuIntrinsics {
  Eigen::Vector3d b_g = Eigen::Vector3d::Zero();  ///< rad/s
  Eigen::Vector3d b_a = Eigen::Vector3d::Zero();  ///< m/s²
  Eigen::Vector3d b_m = Eigen::Vector3d::Zero();  ///< µT
  double d_a = 1.0;                               ///< accelerometer scale divisor
  double d_m = 1.0;                               ///< magnetometer scale divisor
  /// Beyond the paper: soft iron, a symmetric matrix of determinant 1 (`trocar calibrate mag
  /// --ellipsoid`); identity is the paper's model.
  Eigen::Matrix3d mag_soft_iron = Eigen::Matrix3d::Identity();

  Eigen::Vector3d correctGyro(const Eigen::Vector3d& w_meas) const { return w_meas - b_g; }
  /// Specific force f = a - g in the IMU frame.
  Eigen::Vector3d correctAccel(const Eigen::Vector3d& a_meas) const { return d_a * (a_meas - b_a); }
  Eigen::Vector3d correctMag(const Eigen::Vector3d& m_meas) const {
    return d_m * (mag_soft_iron * (m_meas - b_m));
  }
};

/// Earth field plus an optional magnetic dipole (a steel table, a monitor arm) that distorts
/// it near the patient.
struct MagneticField {
  Eigen::Vector3d m_w = Eigen::Vector3d(48.6, 0.0, 0.0);  ///< µT, earth field in w
  Eigen::Vector3d dipole_p_w = Eigen::Vector3d(0.0, 0.0, -0.5);  ///< m
  Eigen::Vector3d dipole_moment_w = Eigen::Vector3d::Zero();     ///< A·m²; zero = no distortion

  /// Earth field of strength `field_ut`, inclination below the horizon, horizontal part along +x.
  static MagneticField earth(double field_ut, double inclination_rad);
  /// Field at p_w (µT).
  Eigen::Vector3d at(const Eigen::Vector3d& p_w) const;
};

/// Simulates one IMU board: turns true motion into biased, noisy samples. Deterministic for a
/// given seed and independent of call order: the bias random walks are a fixed function of time
/// (knots every 0.1 s with the walk's variance, linear in between), white noise comes from
/// per-stream generators.
class ImuSampler {
 public:
  ImuSampler(const ImuIntrinsics& initial, const ImuNoise& noise, double rate_hz, double duration_s,
             uint64_t seed);

  /// ω_i (rad/s) and specific force f_i = R_i_w (a_w - g_w) (m/s²), true values in frame i,
  /// at t_s seconds from the start; stamped t_ns.
  ImuSample sample(double t_s, int64_t t_ns, int imu, const Eigen::Vector3d& omega_i,
                   const Eigen::Vector3d& f_i);
  /// m_i: true field in frame i (µT).
  MagSample sampleMag(int64_t t_ns, int imu, const Eigen::Vector3d& m_i);

  /// The true sensor errors at t_s, for the ground truth.
  ImuIntrinsics intrinsicsAt(double t_s) const;

 private:
  static constexpr double kKnot = 0.1;  ///< s between bias knots
  Eigen::Vector3d gauss3(std::mt19937_64& rng);

  ImuIntrinsics x0_;
  ImuNoise noise_;
  double dt_;
  std::vector<Eigen::Vector3d> bg_, ba_;  ///< bias knots
  std::mt19937_64 rng_imu_, rng_mag_;
  std::normal_distribution<double> n01_{0.0, 1.0};
};

}  // namespace trocar
