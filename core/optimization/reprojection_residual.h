#pragma once
// Reprojection residual with the landmark in its anchor keyframe (paper eq_res2D_new): a
// landmark x_c' is stored in the camera frame of the keyframe t' whose stereo pair created it,
// so that correcting poses does not drag landmarks fixed in the world along (§IV-A):
//   r_2D = Π_e(T_e_c0 T_c_w(t) T_w_c(t') x_c') - u     pixels, e the eye (c0 or c1)
// Π_e projects into eye e's distorted image (pinhole + radial-tangential), T_e_c0 is identity
// for c0 and T_c0_c1⁻¹ for c1. In its own anchor keyframe (t = t') the landmark is seen without
// any pose: r = Π_e(T_e_c0 x_c') - u, which ties the stereo depth to the metric baseline
// (AnchorReprojectionResidual). Times `weight` = α; the Huber loss acts on the weighted value
// (§IV-C, the paper's ρ(‖α r‖)). A point behind the camera or outside the lens model's valid
// radius returns false: Ceres treats the step as infeasible.
#include <Eigen/Core>

#include "core/models/camera.h"
#include "core/optimization/pose_block.h"

namespace trocar {

struct ReprojectionResidual {
  static constexpr int kSize = 2;
  static constexpr double kUnit = 1.0;  ///< px

  const PinholeRadtan* camera = nullptr;  ///< eye e
  SE3d T_e_c0;
  Eigen::Vector2d u;  ///< observed, distorted pixels
  double weight = 1;

  template <typename T>
  bool operator()(const T* pose, const T* anchor, const T* x, T* r) const {
    using Vec3 = Eigen::Matrix<T, 3, 1>;
    const Vec3 x_a = Eigen::Map<const Vec3>(x);
    const SO3<T> R_a = rotationOf(anchor);  // T_c_w of the anchor
    const Vec3 p_w = R_a.inverse() * (x_a - translationOf(anchor));
    const Vec3 p_c = rotationOf(pose) * p_w + translationOf(pose);
    return finish(p_c, r);
  }

  template <typename T>
  bool finish(const Eigen::Matrix<T, 3, 1>& p_c0, T* r) const {
    const Eigen::Matrix<T, 3, 1> p_e =
        T_e_c0.so3().cast<T>() * p_c0 + T_e_c0.translation().cast<T>();
    Eigen::Matrix<T, 2, 1> px;
    if (!camera->project(p_e, &px)) return false;
    const T s = T(weight / kUnit);
    r[0] = s * (px[0] - T(u[0]));
    r[1] = s * (px[1] - T(u[1]));
    return true;
  }
};

/// The landmark seen in its own anchor keyframe (t = t'): no pose involved.
struct AnchorReprojectionResidual {
  static constexpr int kSize = 2;
  ReprojectionResidual base;

  template <typename T>
  bool operator()(const T* x, T* r) const {
    return base.finish(Eigen::Matrix<T, 3, 1>(x[0], x[1], x[2]), r);
  }
};

}  // namespace trocar
