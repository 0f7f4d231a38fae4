#pragma once

#include <Eigen/Core>
#include <Eigen/Geometry>
#include <cmath>
#include <cstddef>

namespace trocar {
namespace detail {

// Squared angle below which exp and the Jacobian coefficients use their Taylor series. The closed
// forms cancel near 0 (worst: Barfoot's (2th - 3 sin th + th cos th) / (2 th^5), relative error
// ~100 eps / th^4) and their Jet derivatives cancel even worse; seven series terms in th^2 are
// exact to double precision up to th = 0.5, where the closed forms are already accurate.
inline constexpr double kSeriesThetaSq = 0.25;

// Taylor coefficients (of th^0, th^2, ..., th^12) of the function in the comment above each.
// clang-format off
// cos(th/2)
inline constexpr double kCosHalfSeries[] = {
    1.0, -1.0 / 8.0, 1.0 / 384.0, -1.0 / 46080.0, 1.0 / 10321920.0, -1.0 / 3715891200.0,
    1.0 / 1961990553600.0};
// sin(th/2) / th
inline constexpr double kSinHalfOverThetaSeries[] = {
    1.0 / 2.0, -1.0 / 48.0, 1.0 / 3840.0, -1.0 / 645120.0, 1.0 / 185794560.0,
    -1.0 / 81749606400.0, 1.0 / 51011754393600.0};
// (1 - cos th) / th^2
inline constexpr double kOneMinusCosSeries[] = {
    1.0 / 2.0, -1.0 / 24.0, 1.0 / 720.0, -1.0 / 40320.0, 1.0 / 3628800.0, -1.0 / 479001600.0,
    1.0 / 87178291200.0};
// (th - sin th) / th^3
inline constexpr double kThetaMinusSinSeries[] = {
    1.0 / 6.0, -1.0 / 120.0, 1.0 / 5040.0, -1.0 / 362880.0, 1.0 / 39916800.0,
    -1.0 / 6227020800.0, 1.0 / 1307674368000.0};
// 1/th^2 - cot(th/2) / (2 th)
inline constexpr double kInverseJacobianSeries[] = {
    1.0 / 12.0, 1.0 / 720.0, 1.0 / 30240.0, 1.0 / 1209600.0, 1.0 / 47900160.0,
    691.0 / 1307674368000.0, 1.0 / 74724249600.0};
// clang-format on

// log() divides by |v| = sin(th/2) of the quaternion; 2 atan2(n, w) / n is accurate in floating
// point for any n > 0, the series only avoids 0/0 and the cancelling Jet derivative near n = 0.
inline constexpr double kLogSeriesSinSq = 1e-4;
// atan(sqrt(x)) / sqrt(x), x = n^2 / w^2 <= ~1e-4: four terms are exact to double precision.
inline constexpr double kAtanSeries[] = {1.0, -1.0 / 3.0, 1.0 / 5.0, -1.0 / 7.0};

// Horner evaluation of sum_k c[k] x^k; written with S-only arithmetic so Jets work.
template <typename S, std::size_t N>
S series(const S& x, const double (&c)[N]) {
  S r(c[N - 1]);
  for (std::size_t k = N - 1; k-- > 0;) r = r * x + S(c[k]);
  return r;
}

}  // namespace detail

/// Rotation R_a_b (p_a = R_a_b * p_b) stored as a unit Hamilton quaternion q = [w, v].
/// With th = |x|, X = hat(x), tangent x in R^3:
///   Exp(x)      = q[cos(th/2), sin(th/2)/th * x]          (Taylor series for th < 0.5)
///   Log(q)      = 2 atan2(|v|, w) / |v| * v, after q := -q if w < 0, so the angle is in [0, pi]
///   hat(x)      = [[0, -x3, x2], [x3, 0, -x1], [-x2, x1, 0]],  vee = hat^-1
///   Ad(R)       = R                                         (R Exp(x) R^-1 = Exp(R x))
///   J_l(x)      = I + (1 - cos th)/th^2 X + (th - sin th)/th^3 X^2  (Exp(x+d) ~ Exp(J_l d) Exp(x))
///   J_l^-1(x)   = I - X/2 + (1/th^2 - cot(th/2)/(2 th)) X^2   (no 1/sin th: stable up to 2 pi)
///   J_r(x)      = J_l(-x),  J_r^-1(x) = J_l^-1(-x)          (Exp(x+d) ~ Exp(x) Exp(J_r d))
///   interpolate = a Exp(t Log(a^-1 b))
template <typename S>
class SO3 {
 public:
  using Scalar = S;
  using Vec3 = Eigen::Matrix<S, 3, 1>;
  using Mat3 = Eigen::Matrix<S, 3, 3>;
  using Quat = Eigen::Quaternion<S>;
  using Tangent = Vec3;
  static constexpr int kDoF = 3;

  SO3() : q_(Quat::Identity()) {}
  explicit SO3(const Quat& q) : q_(q.normalized()) {}

  /// Nearest rotation for an almost-orthonormal R (Eigen's quaternion extraction, normalized).
  static SO3 fromMatrix(const Mat3& R) { return SO3(Quat(R)); }

  static SO3 exp(const Vec3& omega) {
    using std::cos;
    using std::sin;
    using std::sqrt;
    const S theta_sq = omega.squaredNorm();
    S real;
    S imag_factor;
    if (theta_sq < S(detail::kSeriesThetaSq)) {
      real = detail::series(theta_sq, detail::kCosHalfSeries);
      imag_factor = detail::series(theta_sq, detail::kSinHalfOverThetaSeries);
    } else {
      const S theta = sqrt(theta_sq);
      const S half = theta / S(2);
      real = cos(half);
      imag_factor = sin(half) / theta;
    }
    // Unit to rounding by construction; skipping normalization keeps Jet derivatives exact.
    return SO3(
        Quat(real, imag_factor * omega.x(), imag_factor * omega.y(), imag_factor * omega.z()),
        Unit{});
  }

  Vec3 log() const {
    using std::atan2;
    using std::sqrt;
    // q and -q are the same rotation; w >= 0 gives atan2 in [0, pi/2], i.e. angle in [0, pi],
    // and atan2 (unlike acos of the trace) keeps full precision both near 0 and near pi.
    const S sign = q_.w() < S(0) ? S(-1) : S(1);
    const S w = sign * q_.w();
    const Vec3 v = sign * q_.vec();
    const S n_sq = v.squaredNorm();
    S angle_over_n;
    if (n_sq < S(detail::kLogSeriesSinSq)) {
      angle_over_n = S(2) / w * detail::series(n_sq / (w * w), detail::kAtanSeries);
    } else {
      const S n = sqrt(n_sq);
      angle_over_n = S(2) * atan2(n, w) / n;
    }
    return angle_over_n * v;
  }

  SO3 inverse() const { return SO3(q_.conjugate(), Unit{}); }

  // Renormalizing each product stops the norm drifting over long chains (e.g. IMU integration).
  SO3 operator*(const SO3& other) const { return SO3(q_ * other.q_); }
  Vec3 operator*(const Vec3& p) const { return q_ * p; }

  Mat3 matrix() const { return q_.toRotationMatrix(); }
  const Quat& quaternion() const { return q_; }
  Mat3 adjoint() const { return matrix(); }

  static Mat3 hat(const Vec3& w) {
    Mat3 m;
    m << S(0), -w.z(), w.y(),  //
        w.z(), S(0), -w.x(),   //
        -w.y(), w.x(), S(0);
    return m;
  }
  static Vec3 vee(const Mat3& m) { return Vec3(m(2, 1), m(0, 2), m(1, 0)); }

  static Mat3 leftJacobian(const Vec3& omega) {
    using std::cos;
    using std::sin;
    using std::sqrt;
    const S theta_sq = omega.squaredNorm();
    S a;
    S b;
    if (theta_sq < S(detail::kSeriesThetaSq)) {
      a = detail::series(theta_sq, detail::kOneMinusCosSeries);
      b = detail::series(theta_sq, detail::kThetaMinusSinSeries);
    } else {
      const S theta = sqrt(theta_sq);
      a = (S(1) - cos(theta)) / theta_sq;
      b = (theta - sin(theta)) / (theta_sq * theta);
    }
    const Mat3 W = hat(omega);
    return Mat3::Identity() + a * W + b * (W * W);
  }

  static Mat3 leftJacobianInverse(const Vec3& omega) {
    using std::cos;
    using std::sin;
    using std::sqrt;
    const S theta_sq = omega.squaredNorm();
    S c;
    if (theta_sq < S(detail::kSeriesThetaSq)) {
      c = detail::series(theta_sq, detail::kInverseJacobianSeries);
    } else {
      // cot(th/2) instead of (1 + cos th) / sin th: no 0/0 at th = pi.
      const S theta = sqrt(theta_sq);
      const S half = theta / S(2);
      c = S(1) / theta_sq - cos(half) / (S(2) * theta * sin(half));
    }
    const Mat3 W = hat(omega);
    return Mat3::Identity() - S(0.5) * W + c * (W * W);
  }

  static Mat3 rightJacobian(const Vec3& omega) { return leftJacobian(-omega); }
  static Mat3 rightJacobianInverse(const Vec3& omega) { return leftJacobianInverse(-omega); }

  static SO3 interpolate(const SO3& a, const SO3& b, S t) {
    return a * exp(t * (a.inverse() * b).log());
  }

  template <typename T>
  SO3<T> cast() const {
    return SO3<T>(q_.template cast<T>());
  }

 private:
  struct Unit {};  // tag: q is already unit norm
  SO3(const Quat& q, Unit) : q_(q) {}

  Quat q_;
};

/// Tangent from a to b: log(a^-1 b), so b = a * Exp(ominus(a, b)).
template <typename S>
Eigen::Matrix<S, 3, 1> ominus(const SO3<S>& a, const SO3<S>& b) {
  return (a.inverse() * b).log();
}

using SO3d = SO3<double>;
using SO3f = SO3<float>;

}  // namespace trocar
