#pragma once

#include <Eigen/Core>
#include <cmath>

#include "core/geometry/so3.h"

namespace trocar {
namespace detail {

// Taylor coefficients (of th^0, ..., th^12) for Barfoot's Q; same threshold as in so3.h.
// clang-format off
// (th^2 + 2 cos th - 2) / (2 th^4)
inline constexpr double kQ2Series[] = {
    1.0 / 24.0, -1.0 / 720.0, 1.0 / 40320.0, -1.0 / 3628800.0, 1.0 / 479001600.0,
    -1.0 / 87178291200.0, 1.0 / 20922789888000.0};
// (2 th - 3 sin th + th cos th) / (2 th^5)
inline constexpr double kQ3Series[] = {
    1.0 / 120.0, -1.0 / 2520.0, 1.0 / 120960.0, -1.0 / 9979200.0, 1.0 / 1245404160.0,
    -1.0 / 217945728000.0, 1.0 / 50812489728000.0};
// clang-format on

}  // namespace detail

/// Rigid transform T_a_b = (R_a_b, t_a_b), p_a = T_a_b * p_b = R p_b + t. Tangent xi = [w, v]
/// (ROTATION FIRST), W = hat(w), V = hat(v), th = |w|:
///   Exp(xi)     = (Exp(w), J_l(w) v),   Log(T) = [Log(R), J_l^-1(Log(R)) t]
///   hat(xi)     = [[W, v], [0, 0]],  vee = hat^-1
///   Ad(T)       = [[R, 0], [hat(t) R, R]]                   (T Exp(xi) T^-1 = Exp(Ad(T) xi))
///   J_l(xi)     = [[J_l(w), 0], [Q(w, v), J_l(w)]]          (Exp(xi+d) ~ Exp(J_l d) Exp(xi))
///   J_l^-1(xi)  = [[J_l^-1(w), 0], [-J_l^-1(w) Q J_l^-1(w), J_l^-1(w)]]
///   Q(w, v)     = V/2 + c1 (WV + VW + WVW) + c2 (WWV + VWW - 3 WVW) + c3 (WVWW + WWVW)
///   c1..c3      = (th-sin th)/th^3, (th^2+2cos th-2)/(2th^4), (2th-3sin th+th cos th)/(2th^5)
///   J_r(xi)     = J_l(-xi),  J_r^-1(xi) = J_l^-1(-xi)          (Exp(xi+d) ~ Exp(xi) Exp(J_r d))
///   interpolate = a Exp(t Log(a^-1 b))
template <typename S>
class SE3 {
 public:
  using Scalar = S;
  using Vec3 = Eigen::Matrix<S, 3, 1>;
  using Mat3 = Eigen::Matrix<S, 3, 3>;
  using Mat4 = Eigen::Matrix<S, 4, 4>;
  using Mat6 = Eigen::Matrix<S, 6, 6>;
  using Tangent = Eigen::Matrix<S, 6, 1>;  // [omega, upsilon]
  static constexpr int kDoF = 6;

  SE3() : t_(Vec3::Zero()) {}
  SE3(const SO3<S>& R, const Vec3& t) : R_(R), t_(t) {}

  static SE3 fromMatrix(const Mat4& M) {
    return SE3(SO3<S>::fromMatrix(M.template topLeftCorner<3, 3>()),
               M.template topRightCorner<3, 1>());
  }

  static SE3 exp(const Tangent& xi) {
    const Vec3 w = xi.template head<3>();
    return SE3(SO3<S>::exp(w), SO3<S>::leftJacobian(w) * xi.template tail<3>());
  }

  Tangent log() const {
    const Vec3 w = R_.log();
    Tangent xi;
    xi << w, SO3<S>::leftJacobianInverse(w) * t_;
    return xi;
  }

  SE3 inverse() const {
    const SO3<S> R_inv = R_.inverse();
    return SE3(R_inv, -(R_inv * t_));
  }

  SE3 operator*(const SE3& other) const { return SE3(R_ * other.R_, R_ * other.t_ + t_); }
  Vec3 operator*(const Vec3& p) const { return R_ * p + t_; }

  Mat4 matrix() const {
    Mat4 m = Mat4::Identity();
    m.template topLeftCorner<3, 3>() = R_.matrix();
    m.template topRightCorner<3, 1>() = t_;
    return m;
  }
  Eigen::Matrix<S, 3, 4> matrix3x4() const {
    Eigen::Matrix<S, 3, 4> m;
    m << R_.matrix(), t_;
    return m;
  }

  const SO3<S>& so3() const { return R_; }
  SO3<S>& so3() { return R_; }
  const Vec3& translation() const { return t_; }
  Vec3& translation() { return t_; }

  Mat6 adjoint() const {
    const Mat3 R = R_.matrix();
    Mat6 ad;
    ad << R, Mat3::Zero(), SO3<S>::hat(t_) * R, R;
    return ad;
  }

  static Mat4 hat(const Tangent& xi) {
    Mat4 m = Mat4::Zero();
    m.template topLeftCorner<3, 3>() = SO3<S>::hat(xi.template head<3>());
    m.template topRightCorner<3, 1>() = xi.template tail<3>();
    return m;
  }
  static Tangent vee(const Mat4& m) {
    Tangent xi;
    xi << SO3<S>::vee(m.template topLeftCorner<3, 3>()), m.template topRightCorner<3, 1>();
    return xi;
  }

  /// Barfoot's Q(w, v): the lower-left block of the SE3 left Jacobian.
  static Mat3 leftJacobianQ(const Vec3& omega, const Vec3& upsilon) {
    using std::cos;
    using std::sin;
    using std::sqrt;
    const S theta_sq = omega.squaredNorm();
    S c1;
    S c2;
    S c3;
    if (theta_sq < S(detail::kSeriesThetaSq)) {
      c1 = detail::series(theta_sq, detail::kThetaMinusSinSeries);
      c2 = detail::series(theta_sq, detail::kQ2Series);
      c3 = detail::series(theta_sq, detail::kQ3Series);
    } else {
      const S theta = sqrt(theta_sq);
      const S s = sin(theta);
      const S c = cos(theta);
      c1 = (theta - s) / (theta_sq * theta);
      c2 = (theta_sq + S(2) * c - S(2)) / (S(2) * theta_sq * theta_sq);
      c3 = (S(2) * theta - S(3) * s + theta * c) / (S(2) * theta_sq * theta_sq * theta);
    }
    const Mat3 W = SO3<S>::hat(omega);
    const Mat3 V = SO3<S>::hat(upsilon);
    const Mat3 WV = W * V;
    const Mat3 VW = V * W;
    const Mat3 WW = W * W;
    const Mat3 WVW = WV * W;
    return S(0.5) * V + c1 * (WV + VW + WVW) + c2 * (WW * V + VW * W - S(3) * WVW) +
           c3 * (WVW * W + W * WVW);
  }

  static Mat6 leftJacobian(const Tangent& xi) {
    const Vec3 w = xi.template head<3>();
    const Mat3 J = SO3<S>::leftJacobian(w);
    Mat6 jac;
    jac << J, Mat3::Zero(), leftJacobianQ(w, xi.template tail<3>()), J;
    return jac;
  }

  static Mat6 leftJacobianInverse(const Tangent& xi) {
    const Vec3 w = xi.template head<3>();
    const Mat3 J_inv = SO3<S>::leftJacobianInverse(w);
    Mat6 jac;
    jac << J_inv, Mat3::Zero(), -J_inv * leftJacobianQ(w, xi.template tail<3>()) * J_inv, J_inv;
    return jac;
  }

  static Mat6 rightJacobian(const Tangent& xi) { return leftJacobian(-xi); }
  static Mat6 rightJacobianInverse(const Tangent& xi) { return leftJacobianInverse(-xi); }

  static SE3 interpolate(const SE3& a, const SE3& b, S t) {
    return a * exp(t * (a.inverse() * b).log());
  }

  template <typename T>
  SE3<T> cast() const {
    return SE3<T>(R_.template cast<T>(), t_.template cast<T>());
  }

 private:
  SO3<S> R_;
  Vec3 t_;
};

/// Tangent from a to b: log(a^-1 b), so b = a * Exp(ominus(a, b)).
template <typename S>
Eigen::Matrix<S, 6, 1> ominus(const SE3<S>& a, const SE3<S>& b) {
  return (a.inverse() * b).log();
}

using SE3d = SE3<double>;
using SE3f = SE3<float>;

}  // namespace trocar
