#pragma once
// Gyroscope residual between consecutive keyframes (paper eq_g, eq_resg), with the board's bias
// as a state (Forster et al., TRO 2017, eq. 44):
//   r_g = (R_w_c1 ΔR_c(b)) ⊖ R_w_c2 = Log(ΔR_c(b)⁻¹ R_w_c1⁻¹ R_w_c2)
//       = Log(ΔR_c(b)⁻¹ R_c_w1 R_c_w2⁻¹),      ΔR_c(b) ≈ ΔR_c(b0) Exp(J_b (b - b0))
// ΔR_c, J_b and b0 come from GyroPreintegration (one board). Sign as the paper's ⊖: zero when
// the two keyframes differ by exactly the integrated rotation. In rad (Table II) times
// `weight` = α. No robust loss (§VI-B).
#include <Eigen/Core>

#include "core/optimization/pose_block.h"

namespace trocar {

struct GyroResidual {
  static constexpr int kSize = 3;
  static constexpr double kUnit = 1.0;  ///< rad

  SO3d dR_c;               ///< ΔR_c(b0)
  Eigen::Matrix3d J_bias;  ///< d Log / d b at b0
  Eigen::Vector3d b0;      ///< rad/s, the board's IMU frame
  double weight = 1;

  template <typename T>
  bool operator()(const T* pose1, const T* pose2, const T* bias, T* r) const {
    const Eigen::Matrix<T, 3, 1> db = Eigen::Map<const Eigen::Matrix<T, 3, 1>>(bias) - b0.cast<T>();
    const SO3<T> dR = dR_c.cast<T>() * SO3<T>::exp(J_bias.cast<T>() * db);
    const Eigen::Matrix<T, 3, 1> e =
        (dR.inverse() * rotationOf(pose1) * rotationOf(pose2).inverse()).log();
    const T s = T(weight / kUnit);
    for (int k = 0; k < 3; ++k) r[k] = s * e[k];
    return true;
  }
};

}  // namespace trocar
