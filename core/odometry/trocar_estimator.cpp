#include "core/odometry/trocar_estimator.h"

#include <Eigen/Eigenvalues>
#include <cmath>

namespace trocar {

TrocarEstimator::TrocarEstimator(const TrocarConstraint& shaft, const TrocarEstimatorOptions& o)
    : shaft_(shaft), opt_(o) {}

double TrocarEstimator::distance(const SE3d& T_w_c, const Eigen::Vector3d& p) const {
  const Eigen::Vector3d a = T_w_c * shaft_.o_c(), u = T_w_c.so3() * shaft_.d_c();
  const Eigen::Vector3d d = p - a;
  return (d - u * u.dot(d)).norm();
}

void TrocarEstimator::transform(const SE3d& D) {
  const Eigen::Matrix3d R = D.so3().matrix();
  for (Line& l : lines_) l.a = D * l.a, l.u = R * l.u;
  p_ = D * p_;
  p_trusted_ = D * p_trusted_;
  cov_ = R * cov_ * R.transpose();
}

bool TrocarEstimator::add(const SE3d& T_w_c) {
  if (has_trusted_) {
    // Against the last trusted estimate: far lines also spoil the current fit's trust.
    far_ = distance(T_w_c, p_trusted_) > opt_.moved_m ? far_ + 1 : 0;
    if (far_ >= opt_.moved_count) {
      // The scope pivots about another point now: forget the old lines.
      lines_.erase(lines_.begin(), lines_.end() - (far_ - 1));  // keep the far ones before this
      trusted_ = has_trusted_ = false;
      far_ = 0;
      ++restarts_;
    }
  }
  lines_.push_back({T_w_c * shaft_.o_c(), T_w_c.so3() * shaft_.d_c()});
  while (static_cast<int>(lines_.size()) > opt_.window) lines_.pop_front();
  if (static_cast<int>(lines_.size()) < 2) return false;
  solve();
  return true;
}

void TrocarEstimator::solve() {
  Eigen::Matrix3d A = Eigen::Matrix3d::Zero();
  Eigen::Vector3d b = Eigen::Vector3d::Zero();
  for (const Line& l : lines_) {
    const Eigen::Matrix3d P = Eigen::Matrix3d::Identity() - l.u * l.u.transpose();
    A += P;
    b += P * l.a;
  }
  const double n = static_cast<double>(lines_.size());
  const Eigen::SelfAdjointEigenSolver<Eigen::Matrix3d> eig(A / n);
  const double lambda_min = eig.eigenvalues()(0);
  if (lambda_min < 1e-9) return;  // all lines parallel: no intersection yet
  const Eigen::Vector3d p = A.ldlt().solve(b);
  double se = 0;
  for (const Line& l : lines_) {
    const Eigen::Vector3d d = p - l.a;
    se += (d - l.u * l.u.dot(d)).squaredNorm();
  }
  p_ = p;
  rms_ = std::sqrt(se / n);
  // Each line contributes 2 constraints: σ² per direction ≈ se / (2N - 3).
  const double sigma2 = se / std::max(1.0, 2 * n - 3);
  cov_ = sigma2 * A.inverse();
  trusted_ = static_cast<int>(lines_.size()) >= opt_.min_lines &&
             lambda_min >= opt_.min_eigenvalue && rms_ <= opt_.max_rms_m;
  if (trusted_) p_trusted_ = p_, has_trusted_ = true;
}

}  // namespace trocar
