#include "core/optimization/reprojection_cost.h"

namespace trocar {

Eigen::Matrix<double, 3, 4> rotatedPointJacobian(const Eigen::Quaterniond& q,
                                                 const Eigen::Vector3d& p) {
  const Eigen::Vector3d v = q.vec();
  const double w = q.w();
  Eigen::Matrix<double, 3, 4> J;
  J.leftCols<3>() =
      2 * (v * p.transpose() + v.dot(p) * Eigen::Matrix3d::Identity() - 2 * p * v.transpose()) -
      2 * w * SO3d::hat(p);
  J.col(3) = 2 * v.cross(p);
  // Storage (x, y, z, w) is the order of q.coeffs(); the normalisation removes the radial part.
  const Eigen::Vector4d c = q.coeffs();
  return J * (Eigen::Matrix4d::Identity() - c * c.transpose());
}

bool ReprojectionCost::Evaluate(double const* const* parameters, double* residuals,
                                double** jacobians) const {
  const double* pose = parameters[0];
  const double* anchor = parameters[1];
  const Eigen::Map<const Eigen::Vector3d> x(parameters[2]);
  const Eigen::Quaterniond q(pose[3], pose[0], pose[1], pose[2]);
  const Eigen::Quaterniond q_a(anchor[3], anchor[0], anchor[1], anchor[2]);
  const Eigen::Matrix3d R = q.toRotationMatrix(), R_a = q_a.toRotationMatrix();
  const Eigen::Matrix3d R_e = r_.T_e_c0.so3().matrix();
  const Eigen::Vector3d y = x - translationOf(anchor);
  const Eigen::Vector3d p_w = R_a.transpose() * y;
  const Eigen::Vector3d p_c = R * p_w + translationOf(pose);
  const Eigen::Vector3d p_e = R_e * p_c + r_.T_e_c0.translation();
  Eigen::Vector2d px;
  Eigen::Matrix<double, 2, 3> J_pi;
  if (!r_.camera->project(p_e, &px, jacobians ? &J_pi : nullptr)) return false;
  const double w = r_.weight / ReprojectionResidual::kUnit;
  Eigen::Map<Eigen::Vector2d> res(residuals);
  res = w * (px - r_.u);
  if (!jacobians) return true;
  const Eigen::Matrix<double, 2, 3> A = w * J_pi * R_e;  // ∂r/∂p_c
  const Eigen::Matrix<double, 2, 3> B = A * R;           // ∂r/∂p_w
  using RowMajor27 = Eigen::Matrix<double, 2, 7, Eigen::RowMajor>;
  if (jacobians[0]) {
    Eigen::Map<RowMajor27> J(jacobians[0]);
    J.leftCols<4>() = A * rotatedPointJacobian(q, p_w);
    J.rightCols<3>() = A;
  }
  if (jacobians[1]) {
    // R_aᵀ y = R(q_a*) y with q_a* = (-v, w): the sign flips the first three columns.
    Eigen::Matrix<double, 3, 4> Jc = rotatedPointJacobian(q_a.conjugate(), y);
    Jc.leftCols<3>() *= -1;
    Eigen::Map<RowMajor27> J(jacobians[1]);
    J.leftCols<4>() = B * Jc;
    J.rightCols<3>() = -B * R_a.transpose();
  }
  if (jacobians[2]) {
    Eigen::Map<Eigen::Matrix<double, 2, 3, Eigen::RowMajor>> J(jacobians[2]);
    J = B * R_a.transpose();
  }
  return true;
}

}  // namespace trocar
