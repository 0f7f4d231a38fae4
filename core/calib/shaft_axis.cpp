#include "core/calib/shaft_axis.h"

#include <Eigen/Cholesky>
#include <Eigen/Eigenvalues>
#include <cmath>
#include <string>

#include "core/util/error.h"

namespace trocar {
namespace {

// p_w with every q_k = R_k p_w + t_k taken as one point q: [−R_k  I] [p; q] = t_k.
Eigen::Vector3d startingTrocar(const std::vector<SE3d>& T_c_w) {
  Eigen::Matrix<double, 6, 6> N = Eigen::Matrix<double, 6, 6>::Zero();
  Eigen::Matrix<double, 6, 1> g = Eigen::Matrix<double, 6, 1>::Zero();
  for (const SE3d& T : T_c_w) {
    Eigen::Matrix<double, 3, 6> J;
    J << -T.so3().matrix(), Eigen::Matrix3d::Identity();
    N += J.transpose() * J;
    g += J.transpose() * T.translation();
  }
  const Eigen::SelfAdjointEigenSolver<Eigen::Matrix<double, 6, 6>> eig(N);
  if (eig.eigenvalues()(0) < 1e-6 * eig.eigenvalues()(5)) {
    throw InputError("the scope did not pivot enough to find its trocar");
  }
  return N.ldlt().solve(g).head<3>();
}

// The line through the points: their mean and principal direction.
void fitLine(const std::vector<Eigen::Vector3d>& q, Eigen::Vector3d* mean, Eigen::Vector3d* d) {
  *mean = Eigen::Vector3d::Zero();
  for (const auto& x : q) *mean += x;
  *mean /= static_cast<double>(q.size());
  Eigen::Matrix3d S = Eigen::Matrix3d::Zero();
  for (const auto& x : q) S += (x - *mean) * (x - *mean).transpose();
  *d = Eigen::SelfAdjointEigenSolver<Eigen::Matrix3d>(S).eigenvectors().col(2);
}

// The trocar nearest every pose's line.
Eigen::Vector3d nearestTrocar(const std::vector<SE3d>& T_c_w, const Eigen::Vector3d& o,
                              const Eigen::Vector3d& d) {
  const Eigen::Matrix3d P = Eigen::Matrix3d::Identity() - d * d.transpose();
  Eigen::Matrix3d N = Eigen::Matrix3d::Zero();
  Eigen::Vector3d g = Eigen::Vector3d::Zero();
  for (const SE3d& T : T_c_w) {
    const Eigen::Matrix3d R = T.so3().matrix();
    N += R.transpose() * P * R;
    g -= R.transpose() * P * (T.translation() - o);
  }
  return N.ldlt().solve(g);
}

}  // namespace

ShaftAxisFit fitShaftAxis(const std::vector<SE3d>& T_w_c) {
  if (T_w_c.size() < 50) {
    throw InputError("only " + std::to_string(T_w_c.size()) + " poses (50 needed)");
  }
  std::vector<SE3d> T_c_w;
  for (const SE3d& T : T_w_c) T_c_w.push_back(T.inverse());
  ShaftAxisFit f;
  f.poses = static_cast<int>(T_c_w.size());
  f.p_w = startingTrocar(T_c_w);
  std::vector<Eigen::Vector3d> q(T_c_w.size());
  Eigen::Vector3d mean, d;
  // Alternation converges linearly, slowly where the spread along the line is small: up to
  // 20000 rounds of two 3x3 solves, until the trocar moves less than a nanometre.
  for (int it = 0; it < 20000; ++it) {
    for (size_t k = 0; k < q.size(); ++k) q[k] = T_c_w[k] * f.p_w;
    fitLine(q, &mean, &d);
    const Eigen::Vector3d p = nearestTrocar(T_c_w, mean, d);
    const bool settled = (p - f.p_w).norm() < 1e-12;
    f.p_w = p;
    if (settled) break;
  }
  for (size_t k = 0; k < q.size(); ++k) q[k] = T_c_w[k] * f.p_w;
  fitLine(q, &mean, &d);
  if (d.dot(mean) < 0) d = -d;  // towards the trocar: from the camera out to the points
  f.d_c = d;
  f.o_c = mean - d.dot(mean) * d;
  double along = 0, off = 0;
  for (const auto& x : q) {
    const double s = d.dot(x - mean);
    along += s * s;
    off += (x - mean - s * d).squaredNorm();
  }
  f.spread_m = std::sqrt(along / static_cast<double>(q.size()));
  f.rms_m = std::sqrt(off / static_cast<double>(q.size()));
  f.direction_sigma_rad =
      f.spread_m > 0 ? f.rms_m / (f.spread_m * std::sqrt(static_cast<double>(q.size()))) : INFINITY;
  return f;
}

}  // namespace trocar
