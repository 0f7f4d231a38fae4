#pragma once
// A keyframe pose T_c_w as the window's Ceres problem holds it: 7 doubles, the rotation R_c_w as
// Eigen's quaternion storage (x, y, z, w), then t_c_w. Its manifold is SO(3) x R^3
// (ceres::ProductManifold<EigenQuaternionManifold, EuclideanManifold<3>>), i.e. full 6-DoF: the
// paper optimises T_CT in SE(3) and lets the pivot residual (eq_respivot) pull it onto the
// 4-DoF constraint, so a trocar estimate that is slightly off (V4) does not force every pose
// through the wrong point. Rotation and translation are perturbed separately (not SE(3)'s
// coupled exponential): the residuals' Jacobians are simpler and the optimum is the same.
#include <Eigen/Core>
#include <Eigen/Geometry>

#include "core/geometry/se3.h"

namespace trocar {

constexpr int kPoseBlockSize = 7;

template <typename T>
SO3<T> rotationOf(const T* pose) {
  return SO3<T>(Eigen::Quaternion<T>(pose[3], pose[0], pose[1], pose[2]));
}

template <typename T>
Eigen::Matrix<T, 3, 1> translationOf(const T* pose) {
  return Eigen::Matrix<T, 3, 1>(pose[4], pose[5], pose[6]);
}

inline void toPoseBlock(const SE3d& T_c_w, double* pose) {
  const Eigen::Quaterniond& q = T_c_w.so3().quaternion();
  pose[0] = q.x();
  pose[1] = q.y();
  pose[2] = q.z();
  pose[3] = q.w();
  for (int k = 0; k < 3; ++k) pose[4 + k] = T_c_w.translation()[k];
}

inline SE3d fromPoseBlock(const double* pose) {
  return SE3d(rotationOf(pose), translationOf(pose));
}

}  // namespace trocar
