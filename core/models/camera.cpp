#include "core/models/camera.h"

#include <Eigen/LU>
#include <algorithm>
#include <cmath>
#include <numbers>
#include <stdexcept>
#include <utility>

namespace trocar {
namespace {

constexpr double kInf = std::numeric_limits<double>::infinity();

// Root of f in [lo, hi], where f is monotonic (increasing or not) and changes sign, to ~1e-15
// relative, starting from r in [lo, hi]. Newton steps are taken only while they stay inside the
// bracket and at least halve, bisection otherwise (Numerical Recipes' rtsafe): where f' -> 0, as
// near the fold-over, plain Newton bounces between the bracket ends and crawls (100+ iterations
// instead of ~5).
template <typename F>
double safeguardedRoot(const F& f_df, bool increasing, double lo, double hi, double r) {
  double step = hi - lo;
  for (int i = 0; i < 200; ++i) {
    const auto [f, df] = f_df(r);
    if (f == 0) return r;
    ((f > 0) == increasing ? hi : lo) = r;
    const double newton = f / df;
    if (std::abs(newton) <= 1e-15 * std::abs(r)) return r - newton;
    if (hi - lo <= 1e-15 * std::abs(hi)) return r;
    if (r - newton > lo && r - newton < hi && std::abs(2 * newton) <= std::abs(step)) {
      step = newton;
      r -= newton;
    } else {
      step = 0.5 * (hi - lo);
      r = lo + step;
    }
  }
  return r;
}

// g(s) = c[0] + c[1] s + c[2] s^2 + c[3] s^3.
double evalCubic(const double c[4], double s) { return c[0] + s * (c[1] + s * (c[2] + s * c[3])); }

// Smallest positive root s* of g(s) = 1 + 3 k1 s + 5 k2 s^2 + 7 k3 s^3 = d(r f(r^2))/dr, or
// infinity. g is monotonic between the positive roots of g', so the first sign change is found
// by checking g at those critical points and then solving inside one monotonic piece.
double radialFoldOverRadius2(double k1, double k2, double k3) {
  const double c[4] = {1.0, 3 * k1, 5 * k2, 7 * k3};
  // g'(s) = d + b s + a s^2.
  const double a = 3 * c[3], b = 2 * c[2], d = c[1];
  const auto g_dg = [&](double s) { return std::pair(evalCubic(c, s), d + s * (b + s * a)); };
  // Positive roots of g', ascending (allocation-free: this also runs on every call of a model
  // whose cache is stale).
  double ends[2];
  int n = 0;
  const auto add = [&](double s) {
    if (s > 0 && std::isfinite(s)) ends[n++] = s;
  };
  if (a != 0) {
    const double disc = b * b - 4 * a * d;
    if (disc >= 0) {
      // Numerically stable quadratic roots (no cancellation in -b +- sqrt(disc)).
      const double q = -0.5 * (b + std::copysign(std::sqrt(disc), b));
      if (q != 0) {
        add(q / a);
        add(d / q);
      }
    }
  } else if (b != 0) {
    add(-d / b);
  }
  if (n == 2 && ends[1] < ends[0]) std::swap(ends[0], ends[1]);

  double lo = 0;  // g(lo) > 0 is invariant: g(0) = 1
  for (int i = 0; i < n; ++i) {
    if (evalCubic(c, ends[i]) <= 0)
      return safeguardedRoot(g_dg, false, lo, ends[i], 0.5 * (lo + ends[i]));
    lo = ends[i];
  }
  // Last piece [lo, inf): g decreases to -inf iff its leading coefficient is negative.
  const double lead = c[3] != 0 ? c[3] : c[2] != 0 ? c[2] : c[1];
  if (!(lead < 0)) return kInf;
  double hi = std::max(2 * lo, 1.0);
  while (evalCubic(c, hi) > 0) hi *= 2;  // terminates: g -> -inf
  return safeguardedRoot(g_dg, false, lo, hi, 0.5 * (lo + hi));
}

// r in [0, sqrt(max_r2)] with rho(r) = r f(r^2) = rd, ignoring tangential distortion; the end of
// the range if rd lies beyond it. rho increases on that range, so the root is bracketed.
double invertRadial(double k1, double k2, double k3, double rd, double max_r2) {
  const auto rho = [&](double r) {
    const double s = r * r;
    return r * (1 + s * (k1 + s * (k2 + s * k3)));
  };
  double hi = std::sqrt(max_r2);
  if (std::isfinite(hi)) {
    if (rho(hi) <= rd) return hi;
  } else {  // no fold-over: rho is unbounded
    hi = std::max(rd, 1.0);
    for (int i = 0; i < 64 && rho(hi) < rd; ++i) hi *= 2;
  }
  const auto e_de = [&](double r) {
    const double s = r * r;
    return std::pair(rho(r) - rd, 1 + s * (3 * k1 + s * (5 * k2 + s * 7 * k3)));
  };
  return safeguardedRoot(e_de, true, 0.0, hi, std::min(rd, hi));
}

}  // namespace

PinholeRadtan PinholeRadtan::fromHorizontalFov(int width, int height, double hfov_rad) {
  if (width <= 0 || height <= 0 || !(hfov_rad > 0 && hfov_rad < std::numbers::pi)) {
    throw std::invalid_argument(
        "PinholeRadtan::fromHorizontalFov: need width, height > 0 and 0 < hfov < pi");
  }
  PinholeRadtan cam;
  cam.width = width;
  cam.height = height;
  // The sensor is width px wide (edges at -0.5 and width - 0.5), so tan(hfov/2) = (width/2) / fx.
  cam.fx = cam.fy = 0.5 * width / std::tan(0.5 * hfov_rad);
  cam.cx = 0.5 * (width - 1);
  cam.cy = 0.5 * (height - 1);
  cam.finalize();
  return cam;
}

void PinholeRadtan::finalize() {
  radial_limit_cache = {k1, k2, k3, radialFoldOverRadius2(k1, k2, k3)};
}

double PinholeRadtan::maxNormalizedRadius2() const {
  const RadialLimitCache& c = radial_limit_cache;
  if (c.k1 == k1 && c.k2 == k2 && c.k3 == k3) return c.max_r2;
  return radialFoldOverRadius2(k1, k2, k3);  // stale cache: correct but slow, see class comment
}

Eigen::Matrix2d PinholeRadtan::distortJacobian(const Eigen::Vector2d& xn) const {
  const double x = xn.x(), y = xn.y();
  const double r2 = x * x + y * y;
  const double radial = 1 + r2 * (k1 + r2 * (k2 + r2 * k3));
  const double dradial_dr2 = k1 + r2 * (2 * k2 + r2 * 3 * k3);
  Eigen::Matrix2d J;
  J(0, 0) = radial + 2 * x * x * dradial_dr2 + 2 * p1 * y + 6 * p2 * x;
  J(0, 1) = 2 * x * y * dradial_dr2 + 2 * p1 * x + 2 * p2 * y;
  J(1, 0) = J(0, 1);  // d yd/dx happens to be the same expression as d xd/dy
  J(1, 1) = radial + 2 * y * y * dradial_dr2 + 6 * p1 * y + 2 * p2 * x;
  return J;
}

bool PinholeRadtan::project(const Eigen::Vector3d& p_c, Eigen::Vector2d* u,
                            Eigen::Matrix<double, 2, 3>* J_u_p) const {
  if (!project<double>(p_c, u)) return false;
  if (J_u_p) {
    const double iz = 1.0 / p_c.z();
    const Eigen::Vector2d xn = p_c.head<2>() * iz;
    Eigen::Matrix<double, 2, 3> J_xn_p;
    J_xn_p << iz, 0, -xn.x() * iz, 0, iz, -xn.y() * iz;
    *J_u_p = Eigen::Vector2d(fx, fy).asDiagonal() * distortJacobian(xn) * J_xn_p;
  }
  return true;
}

PinholeRadtan PinholeRadtan::downsampled(int halvings) const {
  PinholeRadtan c = *this;
  const double s = 1.0 / static_cast<double>(1 << halvings);
  c.width = width >> halvings;
  c.height = height >> halvings;
  c.fx = fx * s;
  c.fy = fy * s;
  c.cx = (cx + 0.5) * s - 0.5;
  c.cy = (cy + 0.5) * s - 0.5;
  c.finalize();
  return c;
}

bool PinholeRadtan::undistort(const Eigen::Vector2d& u, Eigen::Vector2d* xn) const {
  constexpr int kMaxIterations = 20;
  const double max_r2 = maxNormalizedRadius2();
  const Eigen::Vector2d xd((u.x() - cx) / fx, (u.y() - cy) / fy);
  if (!xd.allFinite()) return false;
  // Normalized units: ~1e-9 px at laparoscope focal lengths; relative for strong pincushion.
  const double tolerance = 1e-12 * std::max(1.0, xd.norm());
  // Start from the radial-only inverse: Newton from xd itself needs many iterations (or lands on
  // the folded-over branch) where the distortion is strong.
  Eigen::Vector2d x = xd;
  if (const double rd = xd.norm(); rd > 0) x *= invertRadial(k1, k2, k3, rd, max_r2) / rd;
  for (int i = 0; i < kMaxIterations; ++i) {
    const Eigen::Vector2d e = distort(x) - xd;
    if (!e.allFinite()) return false;
    if (e.norm() < tolerance) {
      if (!(x.squaredNorm() <= max_r2)) return false;
      *xn = x;
      return true;
    }
    // A singular J makes x non-finite, which the next pass rejects.
    Eigen::Vector2d step = distortJacobian(x).inverse() * e;
    // Keep the iterate on the monotonic branch, so it converges to the preimage project() accepts
    // rather than to the folded-over one.
    for (int k = 0; k < 30 && !((x - step).squaredNorm() <= max_r2); ++k) step *= 0.5;
    x -= step;
  }
  return false;
}

bool PinholeRadtan::unproject(const Eigen::Vector2d& u, Eigen::Vector3d* bearing) const {
  Eigen::Vector2d xn;
  if (!undistort(u, &xn)) return false;
  *bearing = xn.homogeneous().normalized();
  return true;
}

bool PinholeRadtan::inImage(const Eigen::Vector2d& u, double border) const {
  return u.x() >= border - 0.5 && u.x() < width - 0.5 - border && u.y() >= border - 0.5 &&
         u.y() < height - 0.5 - border;
}

Eigen::Matrix3d StereoRig::essential() const {
  return SO3d::hat(T_c0_c1.translation()) * T_c0_c1.so3().matrix();
}

}  // namespace trocar
