#pragma once
// Magnetometer residual (paper eq_resm): the field measured in c0 against the world's field:
//   r_m = m_c - R_c_w m_w,   m_c = R_c_i m_i (hard- and soft-iron corrected)
// In µT (Table II) times `weight` = α. No robust loss (§VI-B). A keyframe whose field is
// disturbed (magnitude or inclination off the world's, e.g. an instrument's motor nearby) is
// not given one (window_optimizer.h: the gate).
#include <Eigen/Core>

#include "core/optimization/pose_block.h"

namespace trocar {

struct FieldResidual {
  static constexpr int kSize = 3;
  static constexpr double kUnit = 1.0;  ///< µT

  Eigen::Vector3d m_c;  ///< measured, µT
  Eigen::Vector3d m_w;  ///< the world's field, µT
  double weight = 1;

  template <typename T>
  bool operator()(const T* pose, T* r) const {
    const Eigen::Matrix<T, 3, 1> e = m_c.cast<T>() - rotationOf(pose) * m_w.cast<T>();
    const T s = T(weight / kUnit);
    for (int k = 0; k < 3; ++k) r[k] = s * e[k];
    return true;
  }
};

}  // namespace trocar
