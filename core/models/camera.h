#pragma once
// Camera models: pinhole with OpenCV's radial-tangential distortion, and the stereo rig.
// Deliberately free of OpenCV headers (this file is included almost everywhere); Eigen only.

#include <Eigen/Core>
#include <limits>

#include "core/geometry/se3.h"

namespace trocar {

/// Pinhole + radial-tangential distortion, OpenCV's (k1 k2 p1 p2 k3) model.
///
/// A point p_c = (X, Y, Z) in the camera frame c (x right, y down, z forward) maps to the pixel
/// u = (col, row), pixel centres at integer coordinates (OpenCV convention):
///
///   normalized:  x = X / Z,  y = Y / Z,  r^2 = x^2 + y^2
///   radial:      f(r^2) = 1 + k1 r^2 + k2 r^4 + k3 r^6
///   distorted:   xd = x f + 2 p1 x y + p2 (r^2 + 2 x^2)
///                yd = y f + p1 (r^2 + 2 y^2) + 2 p2 x y
///   pixel:       u = (fx xd + cx, fy yd + cy)
///
/// The polynomial is only a valid lens model while the distorted radius r f(r^2) grows with r.
/// Its derivative d(r f)/dr = g(r^2) with g(s) = 1 + 3 k1 s + 5 k2 s^2 + 7 k3 s^3; beyond the
/// smallest positive root s* of g the image folds back over itself, so a distorted pixel would
/// have two preimages and a far-off point could land in the middle of the image. project()
/// therefore rejects r^2 > s* (maxNormalizedRadius2()) and undistort() only returns solutions
/// with r^2 <= s*.
///
/// s* is cached: call finalize() after changing k1, k2 or k3 (fromHorizontalFov() does). A model
/// whose coefficients differ from the cached ones still gives correct results, it just recomputes
/// s* on every call (~50 ns, several times the cost of a projection); no member is written
/// lazily, so a const model is safe to share between threads.
struct PinholeRadtan {
  int width = 0, height = 0;
  double fx = 0, fy = 0, cx = 0, cy = 0;
  double k1 = 0, k2 = 0, p1 = 0, p2 = 0, k3 = 0;

  /// Square pixels, principal point at the image centre ((width-1)/2, (height-1)/2), no
  /// distortion. The fov spans the full sensor width, i.e. from the left edge of pixel column 0
  /// (u = -0.5) to the right edge of the last column (u = width - 0.5).
  /// Throws std::invalid_argument unless width, height > 0 and 0 < hfov_rad < pi.
  static PinholeRadtan fromHorizontalFov(int width, int height, double hfov_rad);

  /// Recomputes the cached fold-over limit from k1, k2, k3.
  void finalize();

  /// The model of this camera's image after `halvings` 2x2 box halvings (the LK pyramid's
  /// levels): pixel centre u maps to (u + 0.5) / 2^h - 0.5; the distortion is unchanged.
  PinholeRadtan downsampled(int halvings) const;

  /// Normalized (x/z, y/z) -> distorted normalized coordinates. Templated for Ceres Jets.
  template <typename T>
  Eigen::Matrix<T, 2, 1> distort(const Eigen::Matrix<T, 2, 1>& xn) const;
  /// d distort(xn) / d xn.
  Eigen::Matrix2d distortJacobian(const Eigen::Vector2d& xn) const;

  /// Projection to distorted pixels. Returns false (u untouched) if z <= 1e-9 or r^2 exceeds
  /// maxNormalizedRadius2(). Templated for Ceres Jets.
  template <typename T>
  bool project(const Eigen::Matrix<T, 3, 1>& p_c, Eigen::Matrix<T, 2, 1>* u) const;
  /// As above, with the analytic Jacobian d u / d p_c (J_u_p may be null).
  bool project(const Eigen::Vector3d& p_c, Eigen::Vector2d* u,
               Eigen::Matrix<double, 2, 3>* J_u_p) const;

  /// Distorted pixel -> undistorted normalized coordinates (x/z, y/z): Newton (Gauss-Newton on
  /// the square system distort(xn) = xd) from the radial-only inverse, kept inside the fold-over
  /// radius; converges to |distort(xn) - xd| < 1e-12 max(1, |xd|) in a few iterations. Returns
  /// false if it does not converge or the pixel has no preimage inside the fold-over radius.
  bool undistort(const Eigen::Vector2d& u, Eigen::Vector2d* xn) const;
  /// Distorted pixel -> unit bearing in c (z > 0). Returns false where undistort() does.
  bool unproject(const Eigen::Vector2d& u, Eigen::Vector3d* bearing) const;

  /// True if u lies on the sensor at least `border` px from its edges. The sensor spans
  /// [-0.5, width - 0.5) x [-0.5, height - 0.5) (pixel centres at integers), so with border = 0
  /// floor(u + 0.5) is a valid pixel index.
  bool inImage(const Eigen::Vector2d& u, double border = 0) const;

  /// s*: r^2 limit of monotonic radial distortion (infinity if r f(r^2) never turns).
  double maxNormalizedRadius2() const;

  /// Cache for maxNormalizedRadius2(), valid for the coefficients stored with it. The defaults
  /// match the default (zero) distortion, so default/aggregate construction needs no finalize().
  struct RadialLimitCache {
    double k1 = 0, k2 = 0, k3 = 0;
    double max_r2 = std::numeric_limits<double>::infinity();
  } radial_limit_cache;
};

/// Stereo rig: left camera c0 is the reference; p_c0 = T_c0_c1 * p_c1.
struct StereoRig {
  PinholeRadtan cam0, cam1;
  SE3d T_c0_c1;

  /// E with x0^T E x1 = 0 for normalized homogeneous points x0 (in c0), x1 (in c1):
  /// E = hat(t_c0_c1) * R_c0_c1, since p0 = R p1 + t implies p0 . (t x R p1) = p0 . (t x p0) = 0.
  Eigen::Matrix3d essential() const;
};

// ---------------------------------------------------------------------------------------------

template <typename T>
Eigen::Matrix<T, 2, 1> PinholeRadtan::distort(const Eigen::Matrix<T, 2, 1>& xn) const {
  const T& x = xn(0);
  const T& y = xn(1);
  const T xx = x * x, yy = y * y, xy = x * y;
  const T r2 = xx + yy;
  const T radial = T(1) + r2 * (T(k1) + r2 * (T(k2) + r2 * T(k3)));
  return Eigen::Matrix<T, 2, 1>(x * radial + T(2 * p1) * xy + T(p2) * (r2 + T(2) * xx),
                                y * radial + T(p1) * (r2 + T(2) * yy) + T(2 * p2) * xy);
}

template <typename T>
bool PinholeRadtan::project(const Eigen::Matrix<T, 3, 1>& p_c, Eigen::Matrix<T, 2, 1>* u) const {
  if (!(p_c(2) > T(1e-9))) return false;  // also rejects NaN
  const Eigen::Matrix<T, 2, 1> xn(p_c(0) / p_c(2), p_c(1) / p_c(2));
  if (!(xn.squaredNorm() <= T(maxNormalizedRadius2()))) return false;
  const Eigen::Matrix<T, 2, 1> xd = distort(xn);
  *u = Eigen::Matrix<T, 2, 1>(T(fx) * xd(0) + T(cx), T(fy) * xd(1) + T(cy));
  return true;
}

}  // namespace trocar
