#include "core/calib/hand_eye.h"

#include <Eigen/Cholesky>
#include <Eigen/Eigenvalues>
#include <algorithm>
#include <cmath>
#include <string>

#include "core/calib/procrustes.h"
#include "core/util/error.h"

namespace trocar {
namespace {

// The camera's pose at t, on the geodesic between its neighbours; false across a hole.
bool cameraAt(const std::vector<int64_t>& t, const std::vector<SE3d>& T, int64_t at,
              int64_t max_gap, SE3d* out) {
  const auto it = std::upper_bound(t.begin(), t.end(), at);
  if (it == t.begin() || it == t.end()) return false;
  const size_t k = static_cast<size_t>(it - t.begin()) - 1;
  if (t[k + 1] - t[k] > max_gap) return false;
  const double f = static_cast<double>(at - t[k]) / static_cast<double>(t[k + 1] - t[k]);
  const SO3d R = T[k].so3() * SO3d::exp((T[k].so3().inverse() * T[k + 1].so3()).log() * f);
  *out = SE3d(R, (1 - f) * T[k].translation() + f * T[k + 1].translation());
  return true;
}

// R_X from relative rotations over ~10 poses: A_jᵀA_j+k = Xᵀ (B_jᵀB_j+k) X, so their rotation
// vectors obey a = R_Xᵀ b (Kabsch). Needs no start, where the alternation below does.
Eigen::Matrix3d relativeRotationStart(const std::vector<SE3d>& A, const std::vector<SE3d>& B) {
  const size_t k = std::min<size_t>(10, A.size() / 2);
  Eigen::Matrix3d H = Eigen::Matrix3d::Zero();
  for (size_t j = 0; j + k < A.size(); ++j) {
    const Eigen::Vector3d a = (A[j].so3().inverse() * A[j + k].so3()).log();
    const Eigen::Vector3d b = (B[j].so3().inverse() * B[j + k].so3()).log();
    H += b * a.transpose();  // R = argmin Σ|a − R b|² = nearestRotation(Σ a bᵀ)
  }
  return nearestRotation(H.transpose()).transpose();
}

// R_Z and R_X minimising Σ |R_Z R_c,j R_X − R_m,j|², alternating from the relative rotations'.
void solveRotations(const std::vector<SE3d>& A, const std::vector<SE3d>& B, Eigen::Matrix3d* R_Z,
                    Eigen::Matrix3d* R_X) {
  *R_X = relativeRotationStart(A, B);
  for (int it = 0; it < 20; ++it) {
    Eigen::Matrix3d Mz = Eigen::Matrix3d::Zero(), Mx = Eigen::Matrix3d::Zero();
    for (size_t j = 0; j < A.size(); ++j)
      Mz += A[j].so3().matrix() * R_X->transpose() * B[j].so3().matrix().transpose();
    *R_Z = nearestRotation(Mz);
    for (size_t j = 0; j < A.size(); ++j)
      Mx += B[j].so3().matrix().transpose() * R_Z->transpose() * A[j].so3().matrix();
    *R_X = nearestRotation(Mx);
  }
}

}  // namespace

HandEyeResult solveHandEye(const std::vector<int64_t>& ir_t_ns, const std::vector<SE3d>& T_v_m,
                           const std::vector<int64_t>& cam_t_ns, const std::vector<SE3d>& T_w_c,
                           int64_t offset_ns, int64_t max_gap_ns) {
  std::vector<SE3d> A, B;  // A_j = Z B_j X
  for (size_t j = 0; j < ir_t_ns.size(); ++j) {
    SE3d c;
    if (cameraAt(cam_t_ns, T_w_c, ir_t_ns[j] - offset_ns, max_gap_ns, &c))
      A.push_back(T_v_m[j]), B.push_back(c);
  }
  HandEyeResult r;
  r.pairs = static_cast<int>(A.size());
  if (r.pairs < 20) {
    throw InputError("only " + std::to_string(r.pairs) +
                     " tracker poses fall where the cameras have vision (20 needed)");
  }
  Eigen::Matrix3d R_Z, R_X;
  solveRotations(A, B, &R_Z, &R_X);
  // [I  R_Z R_c,j] [t_Z; t_X] = p_m,j − R_Z p_c,j
  Eigen::Matrix<double, 6, 6> N = Eigen::Matrix<double, 6, 6>::Zero();
  Eigen::Matrix<double, 6, 1> g = Eigen::Matrix<double, 6, 1>::Zero();
  for (size_t j = 0; j < A.size(); ++j) {
    Eigen::Matrix<double, 3, 6> J;
    J << Eigen::Matrix3d::Identity(), R_Z * B[j].so3().matrix();
    const Eigen::Vector3d y = A[j].translation() - R_Z * B[j].translation();
    N += J.transpose() * J;
    g += J.transpose() * y;
  }
  const Eigen::Matrix<double, 6, 1> x = N.ldlt().solve(g);
  r.T_v_w = SE3d(SO3d::fromMatrix(R_Z), x.head<3>());
  r.T_c_m = SE3d(SO3d::fromMatrix(R_X), x.tail<3>());
  double sp = 0, sr = 0;
  for (size_t j = 0; j < A.size(); ++j) {
    const SE3d e = (r.T_v_w * B[j] * r.T_c_m).inverse() * A[j];
    sp += e.translation().squaredNorm();
    sr += e.so3().log().squaredNorm();
  }
  r.rms_m = std::sqrt(sp / r.pairs);
  r.rms_rad = std::sqrt(sr / r.pairs);
  // Cov(x) = σ² N⁻¹ with σ² the per-axis residual; t_X's block, its largest eigenvalue.
  const Eigen::Matrix<double, 6, 6> cov = N.inverse() * (sp / (3.0 * r.pairs));
  const Eigen::Matrix3d cov_x = cov.block<3, 3>(3, 3);
  r.sigma_t_m = std::sqrt(std::max(
      0.0, Eigen::SelfAdjointEigenSolver<Eigen::Matrix3d>(cov_x).eigenvalues().maxCoeff()));
  return r;
}

}  // namespace trocar
