#pragma once
// Accelerometer residual (paper eq_resa): with the scope quasi-static (constant velocity, as in
// Madgwick's filter), the mean specific force over a keyframe's interval is -g, so its direction
// measures the camera's tilt:
//   r_a = g_c - R_c_w g_w,   g_c = -R_c_i f_i (mean corrected specific force, rotated into c0)
// In the paper's unit (Table II: g = 9.81 m/s²) times `weight` = α. No robust loss: the error
// is approximately Gaussian (§VI-B); a keyframe whose |f| is far from |g| (the scope
// accelerating) is not given one (window_optimizer.h).
#include <Eigen/Core>

#include "core/optimization/pose_block.h"

namespace trocar {

struct GravityResidual {
  static constexpr int kSize = 3;
  static constexpr double kUnit = 9.81;  ///< m/s²

  Eigen::Vector3d g_c;  ///< measured, m/s²
  Eigen::Vector3d g_w;  ///< the world's gravity, m/s²
  double weight = 1;

  template <typename T>
  bool operator()(const T* pose, T* r) const {
    const Eigen::Matrix<T, 3, 1> e = g_c.cast<T>() - rotationOf(pose) * g_w.cast<T>();
    const T s = T(weight / kUnit);
    for (int k = 0; k < 3; ++k) r[k] = s * e[k];
    return true;
  }
};

}  // namespace trocar
