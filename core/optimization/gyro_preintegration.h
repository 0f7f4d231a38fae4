#pragma once
// The gyroscope between two keyframes for the window (paper eq_g), with what the optimisation
// needs beyond the rotation (Forster et al., "On-Manifold Preintegration", TRO 2017, §VI-A):
//   ΔR_c(b) = Π_k Exp(R_c_i (ω̃_k - b) Δt_k)                       (eq_g, bias b in the IMU frame)
//   ΔR_c(b0 + δb) ≈ ΔR_c(b0) Exp(J_b δb)                             (first order in the bias)
//   J_b   ← Exp(φ_k)ᵀ J_b - J_r(φ_k) R_c_i Δt_k,   φ_k = R_c_i (ω̃_k - b0) Δt_k
//   Σ     ← Exp(φ_k)ᵀ Σ Exp(φ_k) + J_r(φ_k) (σ_g² / Δt_k) Δt_k² J_r(φ_k)ᵀ
// with σ_g the gyro noise density (rad/s/√Hz): Σ is the covariance of Log(ΔR_true⁻¹ ΔR) from
// white noise alone. One board per preintegration; samples are piecewise constant, as in
// GyroIntegrator, and the interval [t1, t2] is integrated exactly.
#include <Eigen/Core>
#include <cstdint>

#include "core/geometry/so3.h"

namespace trocar {

class GyroPreintegration {
 public:
  GyroPreintegration() = default;
  /// R_c_i: the board's rotation into c0; b0: the bias the samples are corrected by (rad/s,
  /// IMU frame), the linearisation point; noise_density: σ_g.
  GyroPreintegration(const SO3d& R_c_i, const Eigen::Vector3d& b0, double noise_density);

  /// Integrates the raw rate ω̃_i (rad/s) held for dt_s seconds.
  void add(const Eigen::Vector3d& w_i, double dt_s);

  const SO3d& dR() const { return dR_; }
  const Eigen::Matrix3d& J_bias() const { return J_b_; }
  const Eigen::Matrix3d& covariance() const { return cov_; }
  const Eigen::Vector3d& bias0() const { return b0_; }
  double duration_s() const { return dt_sum_; }
  /// ΔR at another bias, to first order: ΔR(b0) Exp(J_b (b - b0)).
  SO3d dR(const Eigen::Vector3d& b) const { return dR_ * SO3d::exp(J_b_ * (b - b0_)); }

 private:
  SO3d R_c_i_;
  Eigen::Vector3d b0_ = Eigen::Vector3d::Zero();
  double sigma2_ = 0;
  SO3d dR_;
  Eigen::Matrix3d J_b_ = Eigen::Matrix3d::Zero();
  Eigen::Matrix3d cov_ = Eigen::Matrix3d::Zero();
  double dt_sum_ = 0;
};

}  // namespace trocar
