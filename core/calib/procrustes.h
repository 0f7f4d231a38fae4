#pragma once
// The proper rotation nearest a 3x3 matrix (polar decomposition by SVD): the step every
// Procrustes/Kabsch solve in core/calib ends with.
#include <Eigen/Core>
#include <Eigen/SVD>

namespace trocar {

/// argmax_R tr(Rᵀ M) over rotations: U diag(1, 1, det(U Vᵀ)) Vᵀ for M = U Σ Vᵀ. So Kabsch's
/// argmin_R Σ |s_j − R r_j|² is nearestRotation(Σ s_j r_jᵀ).
inline Eigen::Matrix3d nearestRotation(const Eigen::Matrix3d& M) {
  const Eigen::JacobiSVD<Eigen::Matrix3d> svd(M, Eigen::ComputeFullU | Eigen::ComputeFullV);
  Eigen::Matrix3d D = Eigen::Matrix3d::Identity();
  D(2, 2) = (svd.matrixU() * svd.matrixV().transpose()).determinant() < 0 ? -1 : 1;
  return svd.matrixU() * D * svd.matrixV().transpose();
}

}  // namespace trocar
