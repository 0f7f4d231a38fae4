#include "core/odometry/known_rotation_pnp.h"

#include <Eigen/Cholesky>

namespace trocar {

namespace {

// Adds the two rows of match (a, x) to the normal equations N t = r.
void accumulate(const Eigen::Vector3d& a, const Eigen::Vector2d& x, Eigen::Matrix3d* N,
                Eigen::Vector3d* r) {
  const Eigen::Vector3d r1(1, 0, -x.x()), r2(0, 1, -x.y());
  const double b1 = x.x() * a.z() - a.x(), b2 = x.y() * a.z() - a.y();
  *N += r1 * r1.transpose() + r2 * r2.transpose();
  *r += r1 * b1 + r2 * b2;
}

bool solveNormal(const Eigen::Matrix3d& N, const Eigen::Vector3d& r, Eigen::Vector3d* t) {
  const Eigen::LDLT<Eigen::Matrix3d> ldlt(N);
  if (ldlt.info() != Eigen::Success || !(ldlt.vectorD().minCoeff() > 1e-12)) return false;
  *t = ldlt.solve(r);
  return t->allFinite();
}

}  // namespace

uint64_t KnownRotationPnp::next() {
  rng_ ^= rng_ >> 12;
  rng_ ^= rng_ << 25;
  rng_ ^= rng_ >> 27;
  return rng_ * 0x2545F4914F6CDD1Dull;
}

int KnownRotationPnp::solve(const std::vector<Eigen::Vector3d>& p_w,
                            const std::vector<Eigen::Vector2d>& x_n, const SO3d& R_c_w, SE3d* T_c_w,
                            std::vector<uint8_t>* inlier) {
  const size_t n = std::min(p_w.size(), x_n.size());
  inlier->assign(n, 0);
  if (n < 2) return 0;
  a_.resize(n);
  const Eigen::Matrix3d R = R_c_w.matrix();
  for (size_t j = 0; j < n; ++j) a_[j] = R * p_w[j];
  const double thr2 = opt_.threshold * opt_.threshold;
  const auto fits = [&](size_t j, const Eigen::Vector3d& t) {
    const Eigen::Vector3d q = a_[j] + t;
    if (q.z() < opt_.min_depth) return false;
    return (q.head<2>() / q.z() - x_n[j]).squaredNorm() < thr2;
  };
  int best = 0;
  Eigen::Vector3d best_t = Eigen::Vector3d::Zero();
  for (int it = 0; it < opt_.iterations; ++it) {
    const size_t i = next() % n;
    size_t k = next() % (n - 1);
    if (k >= i) ++k;
    Eigen::Matrix3d N = Eigen::Matrix3d::Zero();
    Eigen::Vector3d r = Eigen::Vector3d::Zero();
    accumulate(a_[i], x_n[i], &N, &r);
    accumulate(a_[k], x_n[k], &N, &r);
    Eigen::Vector3d t;
    if (!solveNormal(N, r, &t)) continue;
    int count = 0;
    for (size_t j = 0; j < n; ++j) count += fits(j, t);
    if (count > best) best = count, best_t = t;
  }
  if (best < 2) return 0;
  // Refit on the inliers of the best sample, then take the inliers of the refit.
  Eigen::Matrix3d N = Eigen::Matrix3d::Zero();
  Eigen::Vector3d r = Eigen::Vector3d::Zero();
  for (size_t j = 0; j < n; ++j)
    if (fits(j, best_t)) accumulate(a_[j], x_n[j], &N, &r);
  Eigen::Vector3d t = best_t;
  if (!solveNormal(N, r, &t)) t = best_t;
  int count = 0;
  for (size_t j = 0; j < n; ++j) count += ((*inlier)[j] = fits(j, t) ? 1 : 0);
  if (count < best) {  // the refit lost support (rare, noisy): keep the sample's solution
    t = best_t;
    count = 0;
    for (size_t j = 0; j < n; ++j) count += ((*inlier)[j] = fits(j, t) ? 1 : 0);
  }
  *T_c_w = SE3d(R_c_w, t);
  return count;
}

}  // namespace trocar
