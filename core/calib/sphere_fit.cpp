#include "core/calib/sphere_fit.h"

#include <Eigen/Dense>
#include <algorithm>
#include <cmath>
#include <string>

#include "core/util/error.h"

namespace trocar {
namespace {

void check(const std::vector<Eigen::Vector3d>& r, const std::vector<double>& sigma,
           const char* what) {
  if (r.size() != sigma.size())
    throw InputError(std::string(what) + ": " + std::to_string(r.size()) + " readings but " +
                     std::to_string(sigma.size()) + " noise figures");
  if (r.size() < 5)
    throw InputError(std::string(what) + ": " + std::to_string(r.size()) +
                     " readings; a sphere needs 5 at least, in different orientations");
  for (double s : sigma)
    if (!(s > 0) || !std::isfinite(s))
      throw InputError(std::string(what) + ": a noise figure <= 0");
}

double directionSpread(const std::vector<Eigen::Vector3d>& r, const Eigen::Vector3d& b) {
  Eigen::Matrix3d S = Eigen::Matrix3d::Zero();
  for (const Eigen::Vector3d& x : r) {
    const Eigen::Vector3d u = (x - b).normalized();
    S += u * u.transpose();
  }
  S /= static_cast<double>(r.size());
  return Eigen::SelfAdjointEigenSolver<Eigen::Matrix3d>(S).eigenvalues()(0);
}

// How far the readings themselves spread, before any fit: the smallest variance of their
// cloud over its mean squared distance from the origin (≈ the sphere's radius², a bias being
// small beside it). 1/3 for an even cover, 1/12 for a hemisphere, 0 for a ring or one
// orientation, whatever centre a fit would pick for them.
double cloudSpread(const std::vector<Eigen::Vector3d>& r) {
  Eigen::Vector3d mean = Eigen::Vector3d::Zero();
  double norm2 = 0;
  for (const Eigen::Vector3d& x : r) mean += x, norm2 += x.squaredNorm();
  mean /= static_cast<double>(r.size());
  norm2 /= static_cast<double>(r.size());
  Eigen::Matrix3d C = Eigen::Matrix3d::Zero();
  for (const Eigen::Vector3d& x : r) C += (x - mean) * (x - mean).transpose();
  C /= static_cast<double>(r.size());
  return Eigen::SelfAdjointEigenSolver<Eigen::Matrix3d>(C).eigenvalues()(0) / norm2;
}

// Residuals, χ² and the reported statistics of a fit whose b and W are set.
void finish(const std::vector<Eigen::Vector3d>& r, const std::vector<double>& sigma, double R,
            int params, SphereFitResult* f) {
  f->residuals.clear();
  double ss = 0, chi2 = 0;
  f->max_abs = 0;
  for (size_t k = 0; k < r.size(); ++k) {
    const double e = (f->W * (r[k] - f->b)).norm() - R;
    f->residuals.push_back(e);
    ss += e * e;
    chi2 += e * e / (sigma[k] * sigma[k]);
    f->max_abs = std::max(f->max_abs, std::abs(e));
  }
  const double n = static_cast<double>(r.size());
  f->rms = std::sqrt(ss / n);
  f->chi2_dof = chi2 / std::max(1.0, n - params);
  f->spread = directionSpread(r, f->b);
}

}  // namespace

SphereFitResult fitSphere(const std::vector<Eigen::Vector3d>& r, const std::vector<double>& sigma,
                          double radius, const char* what, double min_spread) {
  check(r, sigma, what);
  const int n = static_cast<int>(r.size());
  // Linear start: |r|² = 2 rᵀ b + c.
  Eigen::MatrixXd A(n, 4);
  Eigen::VectorXd y(n);
  for (int k = 0; k < n; ++k) {
    const double w = 1.0 / sigma[static_cast<size_t>(k)];
    A.row(k) << 2 * w * r[static_cast<size_t>(k)].transpose(), w;
    y(k) = w * r[static_cast<size_t>(k)].squaredNorm();
  }
  const Eigen::Vector4d x = A.colPivHouseholderQr().solve(y);
  SphereFitResult f;
  f.b = x.head<3>();
  const double r2 = x(3) + f.b.squaredNorm();
  const double spread = cloudSpread(r);
  if (!(r2 > 0) || !(spread >= min_spread))
    throw InputError(std::string(what) + ": its readings point along too few directions to tell " +
                     "its bias from its scale (spread " + std::to_string(spread) + ", at least " +
                     std::to_string(min_spread) +
                     "; an even cover gives 0.33): turn it so that they point every way, up, "
                     "down and to each side");
  f.d = radius / std::sqrt(r2);
  // Gauss-Newton on p = (b, d): e_k = d |r_k − b| − R.
  Eigen::Matrix4d H;
  for (int it = 0; it < 30; ++it) {
    H.setZero();
    Eigen::Vector4d g = Eigen::Vector4d::Zero();
    for (int k = 0; k < n; ++k) {
      const Eigen::Vector3d e = r[static_cast<size_t>(k)] - f.b;
      const double len = e.norm(),
                   w = 1.0 / (sigma[static_cast<size_t>(k)] * sigma[static_cast<size_t>(k)]);
      Eigen::Vector4d J;
      J << -f.d * e / len, len;
      H += w * J * J.transpose();
      g += w * J * (f.d * len - radius);
    }
    const Eigen::Vector4d step = H.ldlt().solve(-g);
    f.b += step.head<3>();
    f.d += step(3);
    if (step.head<3>().norm() < 1e-12 * radius && std::abs(step(3)) < 1e-12) break;
  }
  f.W = f.d * Eigen::Matrix3d::Identity();
  finish(r, sigma, radius, 4, &f);
  const Eigen::Matrix4d C = H.inverse() * std::max(1.0, f.chi2_dof);
  f.b_sigma = C.diagonal().head<3>().cwiseSqrt();
  f.d_sigma = std::sqrt(C(3, 3));
  return f;
}

SphereFitResult fitEllipsoid(const std::vector<Eigen::Vector3d>& r,
                             const std::vector<double>& sigma, double radius,
                             const SphereFitResult& start) {
  check(r, sigma, "fitEllipsoid");
  using Vec9 = Eigen::Matrix<double, 9, 1>;
  using Mat9 = Eigen::Matrix<double, 9, 9>;
  static constexpr int kI[6] = {0, 0, 0, 1, 1, 2}, kJ[6] = {0, 1, 2, 1, 2, 2};
  SphereFitResult f = start;
  auto cost = [&](const Eigen::Vector3d& b, const Eigen::Matrix3d& W) {
    double c = 0;
    for (size_t k = 0; k < r.size(); ++k) {
      const double e = ((W * (r[k] - b)).norm() - radius) / sigma[k];
      c += e * e;
    }
    return c;
  };
  // Levenberg-Marquardt on p = (b, W00 W01 W02 W11 W12 W22): e_k = |W (r_k − b)| − R.
  double lambda = 1e-3, c = cost(f.b, f.W);
  Mat9 H;
  for (int it = 0; it < 100; ++it) {
    H.setZero();
    Vec9 g = Vec9::Zero();
    for (size_t k = 0; k < r.size(); ++k) {
      const Eigen::Vector3d e = r[k] - f.b, v = f.W * e;
      const double len = v.norm(), w = 1.0 / (sigma[k] * sigma[k]);
      const Eigen::Vector3d u = v / len;
      Vec9 J;
      J.head<3>() = -(f.W * u);
      for (int p = 0; p < 6; ++p) {
        const int i = kI[p], j = kJ[p];
        J(3 + p) = i == j ? u(i) * e(j) : u(i) * e(j) + u(j) * e(i);
      }
      H += w * J * J.transpose();
      g += w * J * (len - radius);
    }
    Mat9 D = H;
    D.diagonal() *= 1 + lambda;
    const Vec9 step = D.ldlt().solve(-g);
    Eigen::Vector3d b = f.b + step.head<3>();
    Eigen::Matrix3d W = f.W;
    for (int p = 0; p < 6; ++p) {
      W(kI[p], kJ[p]) += step(3 + p);
      W(kJ[p], kI[p]) = W(kI[p], kJ[p]);
    }
    const double c_new = cost(b, W);
    if (c_new < c) {
      const bool done = c - c_new < 1e-12 * c;
      f.b = b, f.W = W, c = c_new, lambda = std::max(1e-9, lambda / 10);
      if (done) break;
    } else {
      lambda *= 10;
      if (lambda > 1e9) break;
    }
  }
  // The scale as the paper's d: W's geometric mean (the soft iron's volume kept).
  f.d = std::cbrt(f.W.determinant());
  finish(r, sigma, radius, 9, &f);
  const Mat9 C = H.inverse() * std::max(1.0, f.chi2_dof);
  f.b_sigma = C.diagonal().head<3>().cwiseSqrt();
  f.d_sigma = NAN;
  return f;
}

}  // namespace trocar
