#pragma once
// Pivot residual (paper eq_respivot, generalised to any shaft line, DESIGN.md §2). The trocar
// p_w_trocar, seen from the camera, lies on the shaft line {o_c + s d_c}:
//   r_pivot = B (R_c_w p_w_trocar + t_c_w - o_c)       metres; B = [b1ᵀ; b2ᵀ], b1, b2 ⟂ d_c
// With the trocar at the world origin and the paper's shaft (o_c = 0, d_c = e_x) this is the
// paper's t_y e_y + t_z e_z. No robust loss: there is no measurement noise in it (§VI-B).
// Residual in the paper's unit (Table II: cm) times `weight` = α, see window_weights.h.
#include <Eigen/Core>

#include "core/optimization/pose_block.h"

namespace trocar {

struct PivotResidual {
  static constexpr int kSize = 2;
  static constexpr double kUnit = 0.01;  ///< the paper's unit for it: cm

  Eigen::Matrix<double, 2, 3> B;  ///< rows b1ᵀ, b2ᵀ (TrocarConstraint::pivotBasis)
  Eigen::Vector3d o_c;
  Eigen::Vector3d p_w_trocar;
  double weight = 1;

  template <typename T>
  bool operator()(const T* pose, T* r) const {
    const Eigen::Matrix<T, 3, 1> p_c =
        rotationOf(pose) * p_w_trocar.cast<T>() + translationOf(pose) - o_c.cast<T>();
    const Eigen::Matrix<T, 2, 1> e = B.cast<T>() * p_c;
    const T s = T(weight / kUnit);
    r[0] = s * e[0];
    r[1] = s * e[1];
    return true;
  }
};

}  // namespace trocar
