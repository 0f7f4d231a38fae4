// Tests for core/geometry/{so3,se3}.h. A typed harness checks the Lie-group properties shared by
// SO3 and SE3 (float and double) on random elements and at the singular angles 0, pi and 2 pi;
// group-specific tests compare against independent oracles: cv::Rodrigues for SO3, Eigen's
// matrix exponential for both.
#include <gtest/gtest.h>

#include <Eigen/Core>
#include <algorithm>
#include <array>
#include <cmath>
#include <numbers>
#include <opencv2/calib3d.hpp>
#include <opencv2/core.hpp>
#include <random>
#include <sstream>
#include <string>
#include <type_traits>
#include <unsupported/Eigen/MatrixFunctions>
#include <vector>

#include "core/geometry/se3.h"
#include "core/geometry/so3.h"

namespace trocar {
namespace {

constexpr double kPi = std::numbers::pi;

// Tolerances per scalar type. Central differences err by O(step^2) + eps |f| / step.
template <typename S>
struct Tol;
template <>
struct Tol<double> {
  static constexpr double kEq = 1e-11;      // identities that hold exactly up to rounding
  static constexpr double kOracle = 1e-9;   // against cv::Rodrigues / the matrix exponential
  static constexpr double kStep = 1e-5;     // central-difference step
  static constexpr double kNumDiff = 1e-8;  // Jacobians against central differences
  static constexpr double kNearPi = 1e-9;   // pi - kNearPi: the closest angle to pi tested for log
};
template <>
struct Tol<float> {
  static constexpr double kEq = 5e-5;
  static constexpr double kOracle = 5e-5;
  static constexpr double kStep = 1e-2;
  static constexpr double kNumDiff = 1e-3;
  static constexpr double kNearPi = 1e-6;  // pi - 1e-9 would round to float pi, which is > pi
};

// |a - b|_inf <= tol * max(1, |b|_inf), compared in double, with both matrices on failure.
template <typename A, typename B>
::testing::AssertionResult isNear(const Eigen::MatrixBase<A>& a, const Eigen::MatrixBase<B>& b,
                                  double tol) {
  const auto ad = a.template cast<double>().eval();
  const auto bd = b.template cast<double>().eval();
  const double err = (ad - bd).template lpNorm<Eigen::Infinity>();
  const double bound = tol * std::max(1.0, bd.template lpNorm<Eigen::Infinity>());
  if (err <= bound) return ::testing::AssertionSuccess();
  return ::testing::AssertionFailure() << "|a - b|_inf = " << err << " > " << bound << "\na =\n"
                                       << ad << "\nb =\n"
                                       << bd;
}

template <typename V>
std::string str(const Eigen::MatrixBase<V>& v) {
  std::ostringstream os;
  os.precision(17);
  os << "x = [" << v.transpose() << "]";
  return os.str();
}

// Rotation vectors (in double): each special angle along a few axes, then random ones, kept if
// keep(angle). Angles hit the series switch (0.5), 0, pi and 2 pi from both sides.
template <typename S, typename Pred>
std::vector<Eigen::Vector3d> rotationVectors(Pred keep) {
  const double near_pi = kPi - Tol<S>::kNearPi;
  const std::vector<double> angles = {
      0.0,        1e-9,    1e-5, 1e-3,      0.3,       0.5 - 1e-7, 0.5 + 1e-7,      1.0, 2.0, 3.0,
      kPi - 1e-3, near_pi, kPi,  kPi + 0.5, 1.5 * kPi, 2.0 * kPi,  2.0 * kPi + 0.3, 10.0};
  const std::vector<Eigen::Vector3d> axes = {
      Eigen::Vector3d::UnitX(), Eigen::Vector3d::UnitY(), Eigen::Vector3d::UnitZ(),
      Eigen::Vector3d(1.0, -2.0, 3.0).normalized(), Eigen::Vector3d(-0.3, 0.2, 0.9).normalized()};
  std::vector<Eigen::Vector3d> out;
  for (double angle : angles) {
    if (!keep(angle)) continue;
    for (const auto& axis : axes) out.push_back(angle * axis);
  }
  std::mt19937 rng(20240611);
  std::normal_distribution<double> normal;
  std::uniform_real_distribution<double> uniform(0.0, kPi);
  for (int i = 0; i < 30; ++i) {
    const Eigen::Vector3d axis =
        Eigen::Vector3d(normal(rng), normal(rng), normal(rng)).normalized();
    const double angle = uniform(rng);
    if (keep(angle)) out.push_back(angle * axis);
  }
  return out;
}

// Tangent samples of group G: rotation vectors (see above); for SE3 paired with translations of
// zero, unit and large (~5) size.
template <typename G, typename Pred>
std::vector<typename G::Tangent> tangents(Pred keep) {
  using S = typename G::Scalar;
  std::vector<typename G::Tangent> out;
  std::mt19937 rng(7);
  std::normal_distribution<double> normal;
  int k = 0;
  for (const auto& w : rotationVectors<S>(keep)) {
    if constexpr (G::kDoF == 3) {
      out.push_back(w.template cast<S>());
    } else {
      const double scale = std::array<double, 4>{0.0, 1.0, 0.2, 5.0}[k++ % 4];
      Eigen::Matrix<double, 6, 1> xi;
      xi << w, scale * Eigen::Vector3d(normal(rng), normal(rng), normal(rng));
      out.push_back(xi.cast<S>());
    }
  }
  return out;
}

template <typename G>
std::vector<typename G::Tangent> allTangents() {
  return tangents<G>([](double) { return true; });
}
// Where Log(Exp(x)) = x.
template <typename G>
std::vector<typename G::Tangent> tangentsBelowPi() {
  return tangents<G>([](double angle) { return angle < kPi; });
}
// Where J^-1 exists and is well conditioned: away from 2 pi k, k >= 1.
template <typename G>
std::vector<typename G::Tangent> tangentsAwayFrom2Pi() {
  return tangents<G>([](double angle) {
    const double k = std::round(angle / (2.0 * kPi));
    return k == 0.0 || std::abs(angle - 2.0 * kPi * k) > 0.25;
  });
}

template <typename G>
std::vector<G> randomElements(int n, unsigned seed) {
  using S = typename G::Scalar;
  std::mt19937 rng(seed);
  std::normal_distribution<double> normal;
  std::vector<G> out;
  for (int i = 0; i < n; ++i) {
    Eigen::Matrix<double, G::kDoF, 1> x;
    for (int j = 0; j < G::kDoF; ++j) x[j] = 2.0 * normal(rng);
    out.push_back(G::exp(x.template cast<S>()));
  }
  return out;
}

// Group elements: Exp of every sample tangent plus random ones.
template <typename G>
std::vector<G> elements() {
  std::vector<G> out = randomElements<G>(20, 11);
  for (const auto& x : allTangents<G>()) out.push_back(G::exp(x));
  out.push_back(G());
  return out;
}

// Action of a group matrix (3x3 rotation or 4x4 homogeneous) on a point.
template <typename M, typename V>
V applyMatrix(const M& m, const V& p) {
  if constexpr (M::RowsAtCompileTime == 4) {
    return (m * p.homogeneous()).template head<3>();
  } else {
    return m * p;
  }
}

template <typename G>
auto identityMatrix() {
  return decltype(G().matrix())::Identity();
}

// Central differences of f: Tangent -> Tangent at 0.
template <typename G, typename F>
Eigen::Matrix<typename G::Scalar, G::kDoF, G::kDoF> numericJacobian(F f) {
  using S = typename G::Scalar;
  const S h(Tol<S>::kStep);
  Eigen::Matrix<S, G::kDoF, G::kDoF> jac;
  for (int i = 0; i < G::kDoF; ++i) {
    typename G::Tangent d = G::Tangent::Zero();
    d[i] = h;
    jac.col(i) = (f(d) - f(-d)) / (S(2) * h);
  }
  return jac;
}

// ---------------------------------------------------------------------------------------------
// Shared Lie-group properties.

template <typename G>
class LieGroupTest : public ::testing::Test {
 protected:
  using S = typename G::Scalar;
  using Tangent = typename G::Tangent;
  static constexpr double kEq = Tol<S>::kEq;
  static constexpr double kOracle = Tol<S>::kOracle;
  static constexpr double kNumDiff = Tol<S>::kNumDiff;
};

using Groups = ::testing::Types<SO3<float>, SO3<double>, SE3<float>, SE3<double>>;
struct GroupNames {
  template <typename G>
  static std::string GetName(int) {
    const std::string scalar = std::is_same_v<typename G::Scalar, float> ? "f" : "d";
    return (G::kDoF == 3 ? "SO3" : "SE3") + scalar;
  }
};
TYPED_TEST_SUITE(LieGroupTest, Groups, GroupNames);

TYPED_TEST(LieGroupTest, ExpMatchesMatrixExponential) {
  using G = TypeParam;
  for (const auto& x : allTangents<G>()) {
    const auto expected = G::hat(x).template cast<double>().exp().eval();
    EXPECT_TRUE(isNear(G::exp(x).matrix(), expected, this->kOracle)) << str(x);
  }
}

TYPED_TEST(LieGroupTest, ExpOfLogRecoversElement) {
  using G = TypeParam;
  for (const G& g : elements<G>()) {
    EXPECT_TRUE(isNear(G::exp(g.log()).matrix(), g.matrix(), this->kEq)) << str(g.log());
  }
}

TYPED_TEST(LieGroupTest, LogOfExpRecoversTangentBelowPi) {
  using G = TypeParam;
  for (const auto& x : tangentsBelowPi<G>()) {
    EXPECT_TRUE(isNear(G::exp(x).log(), x, this->kEq)) << str(x);
  }
}

TYPED_TEST(LieGroupTest, LogAngleIsInZeroPi) {
  using G = TypeParam;
  for (const auto& x : allTangents<G>()) {
    const double angle = G::exp(x).log().template head<3>().template cast<double>().norm();
    EXPECT_LE(angle, kPi * (1.0 + this->kEq)) << str(x);
  }
}

TYPED_TEST(LieGroupTest, Inverse) {
  using G = TypeParam;
  const auto I = identityMatrix<G>();
  for (const G& g : elements<G>()) {
    EXPECT_TRUE(isNear((g * g.inverse()).matrix(), I, this->kEq));
    EXPECT_TRUE(isNear((g.inverse() * g).matrix(), I, this->kEq));
    EXPECT_TRUE(isNear(g.inverse().matrix(), g.matrix().inverse(), this->kEq));
  }
}

TYPED_TEST(LieGroupTest, Associativity) {
  using G = TypeParam;
  const auto a = randomElements<G>(20, 1), b = randomElements<G>(20, 2),
             c = randomElements<G>(20, 3);
  for (std::size_t i = 0; i < a.size(); ++i) {
    EXPECT_TRUE(
        isNear(((a[i] * b[i]) * c[i]).matrix(), (a[i] * (b[i] * c[i])).matrix(), this->kEq));
  }
}

TYPED_TEST(LieGroupTest, ActionAndProductMatchMatrices) {
  using G = TypeParam;
  using S = typename G::Scalar;
  const auto a = randomElements<G>(20, 4), b = randomElements<G>(20, 5);
  const Eigen::Matrix<S, 3, 1> p(S(0.5), S(-2), S(3));
  for (std::size_t i = 0; i < a.size(); ++i) {
    EXPECT_TRUE(isNear(a[i] * p, applyMatrix(a[i].matrix(), p), this->kEq));
    EXPECT_TRUE(isNear((a[i] * b[i]).matrix(), a[i].matrix() * b[i].matrix(), this->kEq));
  }
}

TYPED_TEST(LieGroupTest, AdjointConjugatesExp) {
  using G = TypeParam;
  const auto gs = randomElements<G>(20, 6), hs = randomElements<G>(20, 7);
  const auto xs = allTangents<G>();
  for (std::size_t i = 0; i < gs.size(); ++i) {
    const G& g = gs[i];
    const auto& x = xs[(7 * i) % xs.size()];
    // Defining relation, in the group and in the Lie algebra.
    EXPECT_TRUE(
        isNear((g * G::exp(x) * g.inverse()).matrix(), G::exp(g.adjoint() * x).matrix(), this->kEq))
        << str(x);
    EXPECT_TRUE(
        isNear(G::hat(g.adjoint() * x), g.matrix() * G::hat(x) * g.inverse().matrix(), this->kEq));
    // Ad is a homomorphism.
    EXPECT_TRUE(isNear((g * hs[i]).adjoint(), g.adjoint() * hs[i].adjoint(), this->kEq));
    EXPECT_TRUE(isNear(g.inverse().adjoint(), g.adjoint().inverse(), this->kEq));
  }
}

TYPED_TEST(LieGroupTest, HatVee) {
  using G = TypeParam;
  for (const auto& x : allTangents<G>()) {
    EXPECT_TRUE(isNear(G::vee(G::hat(x)), x, 0.0)) << str(x);
    const auto X = G::hat(x);
    EXPECT_TRUE(isNear(X.template topLeftCorner<3, 3>().transpose(),
                       -X.template topLeftCorner<3, 3>(), 0.0));
  }
}

// Exp(x + d) ~= Exp(J_l(x) d) Exp(x)  =>  J_l = d/dd Log(Exp(x + d) Exp(x)^-1).
TYPED_TEST(LieGroupTest, LeftJacobianMatchesNumeric) {
  using G = TypeParam;
  for (const auto& x : allTangents<G>()) {
    const G inv = G::exp(x).inverse();
    const auto numeric = numericJacobian<G>(
        [&](const typename G::Tangent& d) { return (G::exp(x + d) * inv).log(); });
    EXPECT_TRUE(isNear(G::leftJacobian(x), numeric, this->kNumDiff)) << str(x);
  }
}

// Exp(x + d) ~= Exp(x) Exp(J_r(x) d)  =>  J_r = d/dd Log(Exp(x)^-1 Exp(x + d)).
TYPED_TEST(LieGroupTest, RightJacobianMatchesNumeric) {
  using G = TypeParam;
  for (const auto& x : allTangents<G>()) {
    const G inv = G::exp(x).inverse();
    const auto numeric = numericJacobian<G>(
        [&](const typename G::Tangent& d) { return (inv * G::exp(x + d)).log(); });
    EXPECT_TRUE(isNear(G::rightJacobian(x), numeric, this->kNumDiff)) << str(x);
  }
}

// Log(Exp(d) Exp(x)) ~= x + J_l^-1(x) d; needs |x| + step < pi so that Log does not wrap.
TYPED_TEST(LieGroupTest, LeftJacobianInverseMatchesNumeric) {
  using G = TypeParam;
  using S = typename G::Scalar;
  const double max_angle = kPi - 10.0 * Tol<S>::kStep;
  for (const auto& x : tangents<G>([&](double angle) { return angle < max_angle; })) {
    const G g = G::exp(x);
    const auto numeric =
        numericJacobian<G>([&](const typename G::Tangent& d) { return (G::exp(d) * g).log(); });
    EXPECT_TRUE(isNear(G::leftJacobianInverse(x), numeric, this->kNumDiff)) << str(x);
  }
}

// Log(Exp(x) Exp(d)) ~= x + J_r^-1(x) d.
TYPED_TEST(LieGroupTest, RightJacobianInverseMatchesNumeric) {
  using G = TypeParam;
  using S = typename G::Scalar;
  const double max_angle = kPi - 10.0 * Tol<S>::kStep;
  for (const auto& x : tangents<G>([&](double angle) { return angle < max_angle; })) {
    const G g = G::exp(x);
    const auto numeric =
        numericJacobian<G>([&](const typename G::Tangent& d) { return (g * G::exp(d)).log(); });
    EXPECT_TRUE(isNear(G::rightJacobianInverse(x), numeric, this->kNumDiff)) << str(x);
  }
}

TYPED_TEST(LieGroupTest, JacobianTimesInverseIsIdentity) {
  using G = TypeParam;
  using Jac = Eigen::Matrix<typename G::Scalar, G::kDoF, G::kDoF>;
  for (const auto& x : tangentsAwayFrom2Pi<G>()) {
    EXPECT_TRUE(isNear(G::leftJacobian(x) * G::leftJacobianInverse(x), Jac::Identity(), this->kEq))
        << str(x);
    EXPECT_TRUE(
        isNear(G::rightJacobianInverse(x) * G::rightJacobian(x), Jac::Identity(), this->kEq))
        << str(x);
  }
}

TYPED_TEST(LieGroupTest, LeftAndRightJacobiansAreRelated) {
  using G = TypeParam;
  for (const auto& x : allTangents<G>()) {
    EXPECT_TRUE(isNear(G::rightJacobian(x), G::leftJacobian(-x), 0.0)) << str(x);
    // J_l(x) = Ad(Exp(x)) J_r(x).
    EXPECT_TRUE(isNear(G::leftJacobian(x), G::exp(x).adjoint() * G::rightJacobian(x), this->kEq))
        << str(x);
  }
}

TYPED_TEST(LieGroupTest, Interpolate) {
  using G = TypeParam;
  using S = typename G::Scalar;
  const auto as = randomElements<G>(20, 8), bs = randomElements<G>(20, 9);
  for (std::size_t i = 0; i < as.size(); ++i) {
    const G &a = as[i], &b = bs[i];
    EXPECT_TRUE(isNear(G::interpolate(a, b, S(0)).matrix(), a.matrix(), this->kEq));
    EXPECT_TRUE(isNear(G::interpolate(a, b, S(1)).matrix(), b.matrix(), this->kEq));
    // The midpoint halves the geodesic.
    const G mid = G::interpolate(a, b, S(0.5));
    EXPECT_TRUE(isNear(ominus(a, mid), S(0.5) * ominus(a, b), this->kEq));
    EXPECT_TRUE(isNear(ominus(mid, b), S(0.5) * ominus(a, b), this->kEq));
  }
  for (const auto& x : tangentsBelowPi<G>()) {
    EXPECT_TRUE(isNear(G::interpolate(G(), G::exp(x), S(0.3)).matrix(), G::exp(S(0.3) * x).matrix(),
                       this->kEq))
        << str(x);
  }
}

TYPED_TEST(LieGroupTest, Ominus) {
  using G = TypeParam;
  const auto as = randomElements<G>(20, 10), bs = randomElements<G>(20, 12);
  for (std::size_t i = 0; i < as.size(); ++i) {
    EXPECT_TRUE(isNear((as[i] * G::exp(ominus(as[i], bs[i]))).matrix(), bs[i].matrix(), this->kEq));
    EXPECT_TRUE(isNear(ominus(as[i], as[i]), G::Tangent::Zero(), this->kEq));
  }
  const auto xs = tangentsBelowPi<G>();
  for (std::size_t i = 0; i < xs.size(); ++i) {
    const G& a = as[i % as.size()];
    EXPECT_TRUE(isNear(ominus(a, a * G::exp(xs[i])), xs[i], this->kEq)) << str(xs[i]);
  }
}

TYPED_TEST(LieGroupTest, Cast) {
  using G = TypeParam;
  for (const G& g : elements<G>()) {
    EXPECT_TRUE(isNear(g.template cast<double>().matrix(), g.matrix(), this->kEq));
    EXPECT_TRUE(isNear(g.template cast<float>().matrix(), g.matrix(), Tol<float>::kEq));
    EXPECT_TRUE(isNear(g.template cast<double>().template cast<typename G::Scalar>().matrix(),
                       g.matrix(), this->kEq));
  }
}

// ---------------------------------------------------------------------------------------------
// SO3.

template <typename S>
class SO3Test : public ::testing::Test {};
using Scalars = ::testing::Types<float, double>;
struct ScalarNames {
  template <typename S>
  static std::string GetName(int) {
    return std::is_same_v<S, float> ? "float" : "double";
  }
};
TYPED_TEST_SUITE(SO3Test, Scalars, ScalarNames);

Eigen::Matrix3d rodriguesExp(const Eigen::Vector3d& w) {
  cv::Mat R;
  cv::Rodrigues(cv::Vec3d(w.x(), w.y(), w.z()), R);
  Eigen::Matrix3d out;
  for (int r = 0; r < 3; ++r)
    for (int c = 0; c < 3; ++c) out(r, c) = R.at<double>(r, c);
  return out;
}

Eigen::Vector3d rodriguesLog(const Eigen::Matrix3d& R) {
  cv::Matx33d m;
  for (int r = 0; r < 3; ++r)
    for (int c = 0; c < 3; ++c) m(r, c) = R(r, c);
  cv::Vec3d w;
  cv::Rodrigues(m, w);
  return Eigen::Vector3d(w[0], w[1], w[2]);
}

TYPED_TEST(SO3Test, ExpMatchesRodrigues) {
  using S = TypeParam;
  for (const auto& w : tangents<SO3<S>>([](double) { return true; })) {
    EXPECT_TRUE(
        isNear(SO3<S>::exp(w).matrix(), rodriguesExp(w.template cast<double>()), Tol<S>::kOracle))
        << str(w);
  }
}

// The oracle is the double rotation of our (float or double) quaternion. OpenCV rounds angles
// below ~1e-5 to 0 and picks an arbitrary axis sign near pi, so those are compared separately.
TYPED_TEST(SO3Test, LogMatchesRodrigues) {
  using S = TypeParam;
  for (const auto& w : tangents<SO3<S>>([](double a) { return a > 1e-4 && a < kPi - 1e-4; })) {
    const SO3<S> R = SO3<S>::exp(w);
    EXPECT_TRUE(isNear(R.log(), rodriguesLog(R.template cast<double>().matrix()), Tol<S>::kOracle))
        << str(w);
  }
  for (const auto& w : tangents<SO3<S>>([](double a) { return a >= kPi - 1e-4 && a <= kPi; })) {
    const SO3<S> R = SO3<S>::exp(w);
    const Eigen::Vector3d ours = R.log().template cast<double>();
    const Eigen::Vector3d cv = rodriguesLog(R.template cast<double>().matrix());
    const double tol = std::max(1e-6, Tol<S>::kOracle);
    EXPECT_NEAR(ours.norm(), cv.norm(), tol) << str(w);
    EXPECT_NEAR(std::abs(ours.normalized().dot(cv.normalized())), 1.0, tol) << str(w);
  }
}

TYPED_TEST(SO3Test, LogAtAndBeyondPi) {
  using S = TypeParam;
  using Vec3 = typename SO3<S>::Vec3;
  const Vec3 axis = Vec3(S(1), S(-2), S(3)).normalized();
  // Exactly pi: either sign of the axis is valid.
  const Vec3 at_pi = SO3<S>::exp(S(kPi) * axis).log();
  EXPECT_NEAR(double(at_pi.norm()), kPi, Tol<S>::kEq);
  EXPECT_NEAR(double(std::abs(at_pi.normalized().dot(axis))), 1.0, Tol<S>::kEq);
  // A half turn about x given as a matrix (quaternion w = 0).
  const Vec3 half_turn = SO3<S>::fromMatrix(Vec3(S(1), S(-1), S(-1)).asDiagonal()).log();
  EXPECT_TRUE(isNear(half_turn.cwiseAbs(), Vec3(S(kPi), S(0), S(0)), Tol<S>::kEq));
  // Just past pi (quaternion w < 0) the log flips to the short way round.
  const S beyond = S(0.01);
  EXPECT_TRUE(
      isNear(SO3<S>::exp((S(kPi) + beyond) * axis).log(), -(S(kPi) - beyond) * axis, Tol<S>::kEq));
  // A full turn is the identity (q = -1).
  EXPECT_TRUE(isNear(SO3<S>::exp(S(2 * kPi) * axis).log(), Vec3::Zero(), Tol<S>::kEq));
}

TYPED_TEST(SO3Test, HatIsCrossProduct) {
  using S = TypeParam;
  using Vec3 = typename SO3<S>::Vec3;
  const Vec3 p(S(0.3), S(-1.5), S(2));
  for (const auto& w : tangents<SO3<S>>([](double) { return true; })) {
    EXPECT_TRUE(isNear(SO3<S>::hat(w) * p, w.cross(p), Tol<S>::kEq));
  }
}

TYPED_TEST(SO3Test, AdjointIsMatrix) {
  using S = TypeParam;
  for (const auto& R : randomElements<SO3<S>>(10, 13)) {
    EXPECT_TRUE(isNear(R.adjoint(), R.matrix(), 0.0));
  }
}

TYPED_TEST(SO3Test, FromMatrix) {
  using S = TypeParam;
  using Mat3 = typename SO3<S>::Mat3;
  std::mt19937 rng(14);
  std::normal_distribution<double> noise(0.0, 1e-4);
  for (const auto& R : elements<SO3<S>>()) {
    EXPECT_TRUE(isNear(SO3<S>::fromMatrix(R.matrix()).matrix(), R.matrix(), Tol<S>::kEq));
    // A slightly non-orthonormal matrix maps to a proper rotation close to it.
    Mat3 M = R.matrix();
    for (int i = 0; i < 9; ++i) M.data()[i] += S(noise(rng));
    const Mat3 P = SO3<S>::fromMatrix(M).matrix();
    EXPECT_TRUE(isNear(P * P.transpose(), Mat3::Identity(), Tol<S>::kEq));
    EXPECT_NEAR(double(P.determinant()), 1.0, Tol<S>::kEq);
    EXPECT_TRUE(isNear(P, R.matrix(), 1e-3));
  }
}

TYPED_TEST(SO3Test, ConstructorNormalizesQuaternion) {
  using S = TypeParam;
  const SO3<S> R(typename SO3<S>::Quat(S(2), S(0), S(0), S(2)));
  EXPECT_NEAR(double(R.quaternion().norm()), 1.0, Tol<S>::kEq);
  EXPECT_TRUE(isNear(R.log(), typename SO3<S>::Vec3(S(0), S(0), S(kPi / 2)), Tol<S>::kEq));
}

TYPED_TEST(SO3Test, QuaternionStaysUnitOverLongProducts) {
  using S = TypeParam;
  const SO3<S> step = SO3<S>::exp(typename SO3<S>::Vec3(S(0.01), S(-0.02), S(0.03)));
  SO3<S> R;
  for (int i = 0; i < 100000; ++i) R = R * step;
  EXPECT_NEAR(double(R.quaternion().norm()), 1.0, Tol<S>::kEq);
}

// The series and closed forms must agree where they switch (th^2 = 0.25): the two sides are
// 2e-14 apart, so a larger jump is an error in a series coefficient or a closed form.
TEST(SO3Series, ContinuousAtSwitch) {
  const Eigen::Vector3d axis = Eigen::Vector3d(1.0, -2.0, 3.0).normalized();
  const Eigen::Vector3d below = (0.5 - 1e-14) * axis, above = (0.5 + 1e-14) * axis;
  ASSERT_LT(below.squaredNorm(), detail::kSeriesThetaSq);
  ASSERT_GE(above.squaredNorm(), detail::kSeriesThetaSq);
  EXPECT_TRUE(isNear(SO3d::exp(below).matrix(), SO3d::exp(above).matrix(), 5e-14));
  EXPECT_TRUE(isNear(SO3d::leftJacobian(below), SO3d::leftJacobian(above), 5e-14));
  EXPECT_TRUE(isNear(SO3d::leftJacobianInverse(below), SO3d::leftJacobianInverse(above), 5e-14));
  // log switches on |v|^2 = sin^2(th/2) = 1e-4.
  const double th = 2.0 * std::asin(1e-2);
  EXPECT_TRUE(
      isNear(SO3d::exp((th - 1e-14) * axis).log(), SO3d::exp((th + 1e-14) * axis).log(), 5e-14));
}

// ---------------------------------------------------------------------------------------------
// SE3.

template <typename S>
class SE3Test : public ::testing::Test {};
TYPED_TEST_SUITE(SE3Test, Scalars, ScalarNames);

TYPED_TEST(SE3Test, ExpIsRotationAndLeftJacobianTimesUpsilon) {
  using S = TypeParam;
  for (const auto& xi : tangents<SE3<S>>([](double) { return true; })) {
    const SE3<S> T = SE3<S>::exp(xi);
    const typename SO3<S>::Vec3 w = xi.template head<3>(), v = xi.template tail<3>();
    EXPECT_TRUE(isNear(T.so3().matrix(), SO3<S>::exp(w).matrix(), Tol<S>::kEq)) << str(xi);
    EXPECT_TRUE(isNear(T.translation(), SO3<S>::leftJacobian(w) * v, Tol<S>::kEq)) << str(xi);
  }
  // Pure translation.
  typename SE3<S>::Tangent xi;
  xi << S(0), S(0), S(0), S(1), S(-2), S(3);
  EXPECT_TRUE(isNear(SE3<S>::exp(xi).translation(), xi.template tail<3>(), 0.0));
}

TYPED_TEST(SE3Test, MatricesAndAccessors) {
  using S = TypeParam;
  using Vec3 = typename SE3<S>::Vec3;
  const Vec3 p(S(1), S(2), S(-0.5));
  for (const auto& T : elements<SE3<S>>()) {
    const auto M = T.matrix();
    EXPECT_TRUE(isNear(M.template topLeftCorner<3, 3>(), T.so3().matrix(), 0.0));
    EXPECT_TRUE(isNear(M.template topRightCorner<3, 1>(), T.translation(), 0.0));
    EXPECT_TRUE(isNear(M.template bottomRows<1>(), Eigen::Matrix<S, 1, 4>(0, 0, 0, 1), 0.0));
    EXPECT_TRUE(isNear(T.matrix3x4(), M.template topRows<3>(), 0.0));
    EXPECT_TRUE(isNear(T.matrix3x4() * p.homogeneous(), T * p, Tol<S>::kEq));
    EXPECT_TRUE(isNear(SE3<S>::fromMatrix(M).matrix(), M, Tol<S>::kEq));
  }
  SE3<S> T;
  T.translation() = p;
  T.so3() = SO3<S>::exp(Vec3(S(0), S(0), S(kPi / 2)));
  EXPECT_TRUE(isNear(T * Vec3(S(1), S(0), S(0)), Vec3(S(1), S(3), S(-0.5)), Tol<S>::kEq));
}

TYPED_TEST(SE3Test, AdjointBlocks) {
  using S = TypeParam;
  using Mat3 = typename SO3<S>::Mat3;
  for (const auto& T : randomElements<SE3<S>>(10, 15)) {
    const auto Ad = T.adjoint();
    const Mat3 R = T.so3().matrix();
    EXPECT_TRUE(isNear(Ad.template topLeftCorner<3, 3>(), R, 0.0));
    EXPECT_TRUE(isNear(Ad.template topRightCorner<3, 3>(), Mat3::Zero(), 0.0));
    EXPECT_TRUE(isNear(Ad.template bottomLeftCorner<3, 3>(), SO3<S>::hat(T.translation()) * R,
                       Tol<S>::kEq));
    EXPECT_TRUE(isNear(Ad.template bottomRightCorner<3, 3>(), R, 0.0));
  }
}

TYPED_TEST(SE3Test, JacobianBlocks) {
  using S = TypeParam;
  using Mat3 = typename SO3<S>::Mat3;
  for (const auto& xi : tangents<SE3<S>>([](double a) { return a < 5.0; })) {
    const typename SO3<S>::Vec3 w = xi.template head<3>(), v = xi.template tail<3>();
    const auto J = SE3<S>::leftJacobian(xi), J_inv = SE3<S>::leftJacobianInverse(xi);
    const Mat3 Q = SE3<S>::leftJacobianQ(w, v);
    EXPECT_TRUE(isNear(J.template topLeftCorner<3, 3>(), SO3<S>::leftJacobian(w), 0.0));
    EXPECT_TRUE(isNear(J.template topRightCorner<3, 3>(), Mat3::Zero(), 0.0));
    EXPECT_TRUE(isNear(J.template bottomLeftCorner<3, 3>(), Q, 0.0));
    EXPECT_TRUE(isNear(J_inv.template topLeftCorner<3, 3>(), SO3<S>::leftJacobianInverse(w), 0.0));
    EXPECT_TRUE(isNear(J_inv.template topRightCorner<3, 3>(), Mat3::Zero(), 0.0));
  }
}

TEST(SE3Series, ContinuousAtSwitch) {
  const Eigen::Vector3d axis = Eigen::Vector3d(-0.3, 0.2, 0.9).normalized();
  const Eigen::Vector3d v(1.0, -2.0, 0.5);
  const Eigen::Vector3d below = (0.5 - 1e-14) * axis, above = (0.5 + 1e-14) * axis;
  ASSERT_LT(below.squaredNorm(), detail::kSeriesThetaSq);
  ASSERT_GE(above.squaredNorm(), detail::kSeriesThetaSq);
  EXPECT_TRUE(isNear(SE3d::leftJacobianQ(below, v), SE3d::leftJacobianQ(above, v), 1e-13));
}

}  // namespace
}  // namespace trocar
