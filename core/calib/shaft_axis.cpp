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

// The line's point nearest c0's centre, given its direction.
Eigen::Vector3d lineOrigin(const std::vector<Eigen::Vector3d>& q, const Eigen::Vector3d& d) {
  Eigen::Vector3d mean = Eigen::Vector3d::Zero();
  for (const auto& x : q) mean += x;
  mean /= static_cast<double>(q.size());
  return mean - d.dot(mean) * d;
}

}  // namespace

RollAxis rollAxis(const std::vector<SO3d>& R_w_c, int stride) {
  if (stride < 1 || static_cast<int>(R_w_c.size()) < stride + 20)
    throw InputError("only " + std::to_string(R_w_c.size()) + " poses for rotations " +
                     std::to_string(stride) + " apart");
  std::vector<Eigen::Vector3d> all;  // θ a per pair
  for (size_t k = 0; k + static_cast<size_t>(stride) < R_w_c.size(); ++k)
    all.push_back((R_w_c[k].inverse() * R_w_c[k + static_cast<size_t>(stride)]).log());
  // A turn about the trocar along any other axis is a pivot with a part roll: only the pairs
  // whose axis lies near the dominant one are the roll's. The dominant axis of them all, then
  // of those within 15°, 8°, 4° and 2° of it (the pivots pull the first one off by degrees),
  // then at 2° until they are the same pairs.
  static constexpr double kConeDeg[] = {15, 8, 4, 2};
  std::vector<Eigen::Vector3d> w = all;
  RollAxis r;
  for (int it = 0; it < 12; ++it) {
    Eigen::Matrix3d M = Eigen::Matrix3d::Zero();
    for (const Eigen::Vector3d& x : w) M += x * x.transpose();
    const Eigen::SelfAdjointEigenSolver<Eigen::Matrix3d> eig(M);
    r.d_c = eig.eigenvectors().col(2);
    if (it == 0) r.dominance = eig.eigenvalues()(2) / std::max(eig.eigenvalues()(1), 1e-300);
    const double cone = kConeDeg[std::min(it, 3)] * M_PI / 180;
    std::vector<Eigen::Vector3d> near;
    for (const Eigen::Vector3d& x : all)
      if (x.norm() > 1e-9 && std::abs(x.normalized().dot(r.d_c)) > std::cos(cone))
        near.push_back(x);
    if (near.size() < 20 || (it >= 3 && near.size() == w.size())) break;
    w = near;
  }
  r.pairs = static_cast<int>(w.size());
  double along = 0, across = 0;
  for (const Eigen::Vector3d& x : w) {
    const double s = r.d_c.dot(x);
    along += s * s;
    across += (x - s * r.d_c).squaredNorm();
  }
  r.roll_rms_rad = std::sqrt(along / static_cast<double>(w.size()));
  // Each pair's turn across the axis, over its turn about it, is how far its axis leans.
  r.sigma_rad =
      std::sqrt(across / std::max(along, 1e-300)) / std::sqrt(static_cast<double>(w.size()));
  return r;
}

ShaftAxisFit fitShaftAxis(const std::vector<SE3d>& T_w_c, const Eigen::Vector3d* d_fixed) {
  if (T_w_c.size() < 50) {
    throw InputError("only " + std::to_string(T_w_c.size()) + " poses (50 needed)");
  }
  std::vector<SE3d> T_c_w;
  for (const SE3d& T : T_w_c) T_c_w.push_back(T.inverse());
  ShaftAxisFit f;
  f.poses = static_cast<int>(T_c_w.size());
  f.p_w = startingTrocar(T_c_w);
  std::vector<Eigen::Vector3d> q(T_c_w.size());
  Eigen::Vector3d mean, d = d_fixed ? d_fixed->normalized() : Eigen::Vector3d::UnitZ();
  // Alternation converges linearly, slowly where the spread along the line is small: up to
  // 20000 rounds of two 3x3 solves, until the trocar moves less than a nanometre.
  for (int it = 0; it < 20000; ++it) {
    for (size_t k = 0; k < q.size(); ++k) q[k] = T_c_w[k] * f.p_w;
    if (d_fixed) {
      mean = lineOrigin(q, d);
    } else {
      fitLine(q, &mean, &d);
    }
    const Eigen::Vector3d p = nearestTrocar(T_c_w, mean, d);
    const bool settled = (p - f.p_w).norm() < 1e-12;
    f.p_w = p;
    if (settled) break;
  }
  for (size_t k = 0; k < q.size(); ++k) q[k] = T_c_w[k] * f.p_w;
  if (d_fixed) {
    mean = Eigen::Vector3d::Zero();
    for (const auto& x : q) mean += x;
    mean /= static_cast<double>(q.size());
  } else {
    fitLine(q, &mean, &d);
  }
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
