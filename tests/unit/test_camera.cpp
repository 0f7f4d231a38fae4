// Camera model tests: OpenCV is the reference for the radtan model (projection and
// undistortion), numeric differences and Ceres Jets for the Jacobians.

#include <ceres/jet.h>
#include <gtest/gtest.h>

#include <Eigen/SVD>
#include <cmath>
#include <numbers>
#include <opencv2/calib3d.hpp>
#include <random>
#include <stdexcept>
#include <vector>

#include "core/models/camera.h"

namespace trocar {
namespace {

constexpr double kDeg = std::numbers::pi / 180;
constexpr int kWidth = 1920, kHeight = 1080;

// A realistic 1080p laparoscope: ~75 deg hfov, strong barrel distortion, slightly non-square
// pixels and an off-centre principal point so that mixing up fx/fy or cx/cy is detectable.
PinholeRadtan laparoscope(double k3) {
  PinholeRadtan cam = PinholeRadtan::fromHorizontalFov(kWidth, kHeight, 75 * kDeg);
  cam.fy = cam.fx * 1.003;
  cam.cx += 7.3;
  cam.cy -= 4.6;
  cam.k1 = -0.3;
  cam.k2 = 0.1;
  cam.p1 = 6e-4;
  cam.p2 = -9e-4;
  cam.k3 = k3;
  cam.finalize();
  return cam;
}

cv::Matx33d cameraMatrix(const PinholeRadtan& c) {
  return cv::Matx33d(c.fx, 0, c.cx, 0, c.fy, c.cy, 0, 0, 1);
}
std::vector<double> distCoeffs(const PinholeRadtan& c) { return {c.k1, c.k2, c.p1, c.p2, c.k3}; }

// Pixels covering the whole sensor [-0.5, w-0.5] x [-0.5, h-0.5]: its corners and edge midpoints
// (where distortion is strongest) plus uniform random samples.
std::vector<Eigen::Vector2d> pixelsCoveringImage(int n, std::mt19937& rng) {
  const double x0 = -0.5, x1 = kWidth - 0.5, y0 = -0.5, y1 = kHeight - 0.5;
  std::vector<Eigen::Vector2d> px = {{x0, y0},
                                     {x1, y0},
                                     {x0, y1},
                                     {x1, y1},
                                     {x0, kHeight / 2.0},
                                     {x1, kHeight / 2.0},
                                     {kWidth / 2.0, y0},
                                     {kWidth / 2.0, y1}};
  std::uniform_real_distribution<double> ux(x0, x1), uy(y0, y1);
  for (int i = 0; i < n; ++i) px.emplace_back(ux(rng), uy(rng));
  return px;
}

class LaparoscopeTest : public ::testing::TestWithParam<double> {
 protected:
  void SetUp() override {
    cam = laparoscope(GetParam());
    // 3-D points whose projections cover the whole image, at laparoscopic depths (m).
    std::uniform_real_distribution<double> depth(0.02, 0.2);
    for (const Eigen::Vector2d& u : pixelsCoveringImage(2000, rng)) {
      Eigen::Vector3d bearing;
      ASSERT_TRUE(cam.unproject(u, &bearing)) << "u = " << u.transpose();
      pixels.push_back(u);
      points.push_back(bearing / bearing.z() * depth(rng));
    }
  }
  std::mt19937 rng{42};
  PinholeRadtan cam;
  std::vector<Eigen::Vector2d> pixels;
  std::vector<Eigen::Vector3d> points;
};

INSTANTIATE_TEST_SUITE_P(K3, LaparoscopeTest, ::testing::Values(-0.02, 0.0),
                         [](const auto& info) { return info.param == 0 ? "k3_zero" : "k3_neg"; });

TEST_P(LaparoscopeTest, ProjectMatchesOpenCV) {
  std::vector<cv::Point3d> obj;
  for (const auto& p : points) obj.emplace_back(p.x(), p.y(), p.z());
  std::vector<cv::Point2d> ref;
  cv::projectPoints(obj, cv::Vec3d::zeros(), cv::Vec3d::zeros(), cameraMatrix(cam), distCoeffs(cam),
                    ref);
  Eigen::Vector2d lo = Eigen::Vector2d::Constant(1e9), hi = -lo;
  for (size_t i = 0; i < points.size(); ++i) {
    Eigen::Vector2d u, u_t;
    ASSERT_TRUE(cam.project(points[i], &u, nullptr));
    ASSERT_TRUE(cam.project<double>(points[i], &u_t));
    EXPECT_EQ(u, u_t);
    EXPECT_LT((u - Eigen::Vector2d(ref[i].x, ref[i].y)).norm(), 1e-9) << "p = " << points[i];
    lo = lo.cwiseMin(u);
    hi = hi.cwiseMax(u);
  }
  // The comparison really covered the whole image, corners included.
  EXPECT_LT((lo - Eigen::Vector2d(-0.5, -0.5)).norm(), 1e-6);
  EXPECT_LT((hi - Eigen::Vector2d(kWidth - 0.5, kHeight - 0.5)).norm(), 1e-6);
}

TEST_P(LaparoscopeTest, ProjectionJacobianMatchesNumericAndAutodiff) {
  using Jet = ceres::Jet<double, 3>;
  for (const auto& p : points) {
    Eigen::Vector2d u;
    Eigen::Matrix<double, 2, 3> J;
    ASSERT_TRUE(cam.project(p, &u, &J));

    // Central differences; h relative to |p| keeps truncation and rounding errors ~1e-8 relative.
    const double h = 1e-6 * p.norm();
    Eigen::Matrix<double, 2, 3> J_num;
    for (int k = 0; k < 3; ++k) {
      Eigen::Vector2d up, um;
      ASSERT_TRUE(cam.project(p + h * Eigen::Vector3d::Unit(k), &up, nullptr));
      ASSERT_TRUE(cam.project(p - h * Eigen::Vector3d::Unit(k), &um, nullptr));
      J_num.col(k) = (up - um) / (2 * h);
    }
    EXPECT_LT((J - J_num).norm(), 1e-6 * J.norm()) << "J\n" << J << "\nnumeric\n" << J_num;

    // The templated path with Jets gives exact derivatives (and must compile for Jets).
    Eigen::Matrix<Jet, 3, 1> pj;
    for (int k = 0; k < 3; ++k) pj(k) = Jet(p(k), k);
    Eigen::Matrix<Jet, 2, 1> uj;
    ASSERT_TRUE(cam.project(pj, &uj));
    Eigen::Matrix<double, 2, 3> J_ad;
    J_ad << uj(0).v.transpose(), uj(1).v.transpose();
    EXPECT_LT((J - J_ad).norm(), 1e-10 * J.norm());
    EXPECT_NEAR(uj(0).a, u.x(), 1e-12);
    EXPECT_NEAR(uj(1).a, u.y(), 1e-12);
  }
}

TEST_P(LaparoscopeTest, DistortJacobianMatchesNumeric) {
  for (const auto& p : points) {
    const Eigen::Vector2d xn = p.head<2>() / p.z();
    const Eigen::Matrix2d J = cam.distortJacobian(xn);
    const double h = 1e-6;
    Eigen::Matrix2d J_num;
    for (int k = 0; k < 2; ++k) {
      const Eigen::Vector2d dx = h * Eigen::Vector2d::Unit(k);
      J_num.col(k) = (cam.distort<double>(xn + dx) - cam.distort<double>(xn - dx)) / (2 * h);
    }
    EXPECT_LT((J - J_num).norm(), 1e-8) << "xn = " << xn.transpose();
  }
}

TEST_P(LaparoscopeTest, UndistortMatchesOpenCVAndRoundTrips) {
  std::vector<cv::Point2d> src;
  for (const auto& u : pixels) src.emplace_back(u.x(), u.y());
  // OpenCV's fixed-point iteration is approximate: with its default 5 iterations it is off by up to
  // 2e-2 in the image corners here; with raised criteria it converges to ~2e-12.
  std::vector<cv::Point2d> ref;
  cv::undistortPoints(
      src, ref, cameraMatrix(cam), distCoeffs(cam), cv::noArray(), cv::noArray(),
      cv::TermCriteria(cv::TermCriteria::COUNT + cv::TermCriteria::EPS, 500, 1e-12));
  for (size_t i = 0; i < pixels.size(); ++i) {
    Eigen::Vector2d xn;
    ASSERT_TRUE(cam.undistort(pixels[i], &xn));
    EXPECT_LT((xn - Eigen::Vector2d(ref[i].x, ref[i].y)).norm(), 1e-9)
        << "u = " << pixels[i].transpose();
    // Our own inverse must be exact: project(unproject(u)) == u.
    Eigen::Vector3d bearing;
    ASSERT_TRUE(cam.unproject(pixels[i], &bearing));
    EXPECT_NEAR(bearing.norm(), 1.0, 1e-14);
    EXPECT_GT(bearing.z(), 0);
    EXPECT_LT((bearing.head<2>() / bearing.z() - xn).norm(), 1e-14);
    Eigen::Vector2d u;
    ASSERT_TRUE(cam.project(bearing, &u, nullptr));
    EXPECT_LT((u - pixels[i]).norm(), 1e-8) << "u = " << pixels[i].transpose();
  }
}

TEST_P(LaparoscopeTest, RejectsPointsBehindOrTooCloseToThePlane) {
  Eigen::Vector2d u(-7, -7);
  Eigen::Matrix<double, 2, 3> J;
  for (const Eigen::Vector3d& p :
       {Eigen::Vector3d(0.01, 0.02, -0.05), Eigen::Vector3d(0, 0, 0), Eigen::Vector3d(0, 0, 1e-10),
        Eigen::Vector3d(1e-12, 1e-12, 1e-10), Eigen::Vector3d(0, 0, -1),
        Eigen::Vector3d(0, 0, std::nan(""))}) {
    EXPECT_FALSE(cam.project(p, &u, &J)) << p.transpose();
    EXPECT_FALSE(cam.project<double>(p, &u)) << p.transpose();
  }
  EXPECT_EQ(u, Eigen::Vector2d(-7, -7));  // untouched on failure
  EXPECT_TRUE(cam.project(Eigen::Vector3d(0, 0, 2e-9), &u, &J));
  EXPECT_TRUE(cam.project(Eigen::Vector3d(1e-3, -1e-3, 0.05), &u, nullptr));
}

// The fold-over limit, checked against the distorted radius r f(r^2) itself.
double distortedRadius(const PinholeRadtan& c, double r) {
  const double s = r * r;
  return r * (1 + s * (c.k1 + s * (c.k2 + s * c.k3)));
}

TEST(PinholeRadtan, FoldOverRadiusOfLaparoscope) {
  const PinholeRadtan cam = laparoscope(-0.02);
  const double s = cam.maxNormalizedRadius2();
  ASSERT_TRUE(std::isfinite(s));
  // The whole image lies inside the limit (corner at r ~ 1.27), but not by a huge margin.
  EXPECT_GT(s, 1.3 * 1.3);
  EXPECT_LT(s, 2.5);
  // r f(r^2) increases up to sqrt(s) and has its maximum there.
  const double r = std::sqrt(s);
  for (double q = 0; q < r; q += r / 1000) {
    EXPECT_LT(distortedRadius(cam, q), distortedRadius(cam, q + r / 1000)) << q;
  }
  EXPECT_LT(distortedRadius(cam, r * 1.001), distortedRadius(cam, r));
  EXPECT_LT(distortedRadius(cam, r * 0.999), distortedRadius(cam, r));

  // k1 = -0.3, k2 = 0.1 alone never turns: 1 - 0.9 s + 0.5 s^2 has no real root.
  EXPECT_EQ(laparoscope(0).maxNormalizedRadius2(), std::numeric_limits<double>::infinity());
  EXPECT_EQ(PinholeRadtan{}.maxNormalizedRadius2(), std::numeric_limits<double>::infinity());
}

TEST(PinholeRadtan, FoldOverRadiusClosedFormsAndBruteForce) {
  PinholeRadtan cam = PinholeRadtan::fromHorizontalFov(640, 480, 60 * kDeg);
  cam.k1 = -0.3;
  cam.finalize();
  EXPECT_NEAR(cam.maxNormalizedRadius2(), 1 / 0.9, 1e-13);  // 1 + 3 k1 s = 0
  cam.k1 = 0;
  cam.k2 = -0.1;
  cam.finalize();
  EXPECT_NEAR(cam.maxNormalizedRadius2(), std::sqrt(2.0), 1e-13);  // 1 + 5 k2 s^2 = 0
  cam.k2 = 0;
  cam.k3 = -0.05;
  cam.finalize();
  EXPECT_NEAR(cam.maxNormalizedRadius2(), std::cbrt(1 / 0.35), 1e-13);  // 1 + 7 k3 s^3 = 0

  // Random coefficients vs the first sign change of g(s) = 1 + 3k1 s + 5k2 s^2 + 7k3 s^3 on a grid.
  std::mt19937 rng(7);
  std::uniform_real_distribution<double> u1(-0.6, 0.6), u2(-0.4, 0.4), u3(-0.15, 0.15);
  int finite = 0;
  for (int trial = 0; trial < 300; ++trial) {
    cam.k1 = u1(rng);
    cam.k2 = u2(rng);
    cam.k3 = u3(rng);
    cam.finalize();
    const double step = 1e-4, s_max = 20;
    double s_first = std::numeric_limits<double>::infinity();
    for (double s = step; s <= s_max; s += step) {
      if (1 + s * (3 * cam.k1 + s * (5 * cam.k2 + s * 7 * cam.k3)) <= 0) {
        s_first = s;
        break;
      }
    }
    const double s = cam.maxNormalizedRadius2();
    if (std::isfinite(s_first)) {
      ++finite;
      EXPECT_GT(s, s_first - step - 1e-12) << cam.k1 << " " << cam.k2 << " " << cam.k3;
      EXPECT_LE(s, s_first + 1e-12) << cam.k1 << " " << cam.k2 << " " << cam.k3;
    } else {
      EXPECT_GT(s, s_max) << cam.k1 << " " << cam.k2 << " " << cam.k3;
    }
  }
  EXPECT_GT(finite, 100);  // the sample exercises both outcomes
  EXPECT_LT(finite, 290);
}

TEST(PinholeRadtan, StaleCacheIsNotUsed) {
  PinholeRadtan cam = laparoscope(-0.02);
  const double s = cam.maxNormalizedRadius2();
  cam.k1 = -0.4;  // no finalize(): the limit must follow the coefficients anyway
  const double stale = cam.maxNormalizedRadius2();
  cam.finalize();
  EXPECT_EQ(stale, cam.maxNormalizedRadius2());
  EXPECT_LT(stale, s);
}

TEST(PinholeRadtan, RejectsPointsBeyondFoldOver) {
  const PinholeRadtan cam = laparoscope(-0.02);
  const double r = std::sqrt(cam.maxNormalizedRadius2());
  Eigen::Vector2d u;
  for (double angle = 0; angle < 2 * std::numbers::pi; angle += 0.3) {
    const Eigen::Vector2d dir(std::cos(angle), std::sin(angle));
    const double z = 0.07;
    EXPECT_TRUE(cam.project(Eigen::Vector3d(0.999 * r * dir.x() * z, 0.999 * r * dir.y() * z, z),
                            &u, nullptr));
    const Eigen::Vector3d beyond(1.001 * r * dir.x() * z, 1.001 * r * dir.y() * z, z);
    EXPECT_FALSE(cam.project(beyond, &u, nullptr));
    EXPECT_FALSE(cam.project<double>(beyond, &u));
    // Far beyond, the polynomial maps the point back into the image: still rejected.
    const Eigen::Vector3d far(1.4 * r * dir.x() * z, 1.4 * r * dir.y() * z, z);
    EXPECT_FALSE(cam.project(far, &u, nullptr));
  }
  // A point that folds back into the image really would project inside it without the check.
  const Eigen::Vector2d xd = cam.distort<double>(Eigen::Vector2d(1.4 * r, 0));
  EXPECT_TRUE(cam.inImage(Eigen::Vector2d(cam.fx * xd.x() + cam.cx, cam.fy * xd.y() + cam.cy)));
}

TEST(PinholeRadtan, UnprojectRejectsPixelsWithoutPreimage) {
  // So much barrel distortion that the image corners lie beyond the maximal distorted radius.
  PinholeRadtan cam = PinholeRadtan::fromHorizontalFov(kWidth, kHeight, 75 * kDeg);
  cam.k1 = -0.5;
  cam.finalize();
  const double r = std::sqrt(cam.maxNormalizedRadius2());  // sqrt(2/3)
  const double rd_max = r * (1 + cam.k1 * r * r);          // ~0.544
  Eigen::Vector3d bearing;
  Eigen::Vector2d xn;
  EXPECT_FALSE(cam.unproject(Eigen::Vector2d(-0.5, -0.5), &bearing));
  EXPECT_FALSE(cam.undistort(Eigen::Vector2d(cam.cx + 1.01 * rd_max * cam.fx, cam.cy), &xn));
  // Just inside the maximal distorted radius there is a (unique) preimage within the limit.
  const Eigen::Vector2d u(cam.cx + 0.999 * rd_max * cam.fx, cam.cy);
  ASSERT_TRUE(cam.undistort(u, &xn));
  EXPECT_LE(xn.squaredNorm(), cam.maxNormalizedRadius2());
  Eigen::Vector2d u2;
  ASSERT_TRUE(cam.project(Eigen::Vector3d(xn.x(), xn.y(), 1), &u2, nullptr));
  EXPECT_LT((u2 - u).norm(), 1e-8);
}

// undistort(project(xn)) == xn for xn sampled up to near the fold-over radius (capped at r = 2,
// ~63 deg off-axis) of each lens.
void expectUndistortRoundTrips(const PinholeRadtan& cam, int n, std::mt19937& rng) {
  const double r_max = std::min(std::sqrt(cam.maxNormalizedRadius2()) * 0.97, 2.0);
  std::uniform_real_distribution<double> radius2(0, r_max * r_max), angle(0, 2 * std::numbers::pi);
  for (int i = 0; i < n; ++i) {
    const double r = std::sqrt(radius2(rng)), a = angle(rng);
    const Eigen::Vector2d xn(r * std::cos(a), r * std::sin(a));
    Eigen::Vector2d u, xn2;
    ASSERT_TRUE(cam.project(Eigen::Vector3d(xn.x(), xn.y(), 1), &u, nullptr));
    ASSERT_TRUE(cam.undistort(u, &xn2))
        << "k " << cam.k1 << " " << cam.k2 << " " << cam.k3 << " xn " << xn.transpose();
    EXPECT_LT((xn2 - xn).norm(), 1e-10)
        << "k " << cam.k1 << " " << cam.k2 << " " << cam.k3 << " xn " << xn.transpose();
  }
}

TEST(PinholeRadtan, UndistortRoundTripsOverMonotonicDomain) {
  struct K {
    double k1, k2, p1, p2, k3;
  };
  std::mt19937 rng(3);
  // Barrel; pincushion whose distorted radius exceeds the fold-over radius (so starting at xd
  // would start on the folded branch); strong pincushion (|xd| up to ~23); a lens whose radial
  // slope nearly vanishes before the fold (plain Newton bounces there).
  for (const K& k : {K{-0.3, 0.1, 6e-4, -9e-4, -0.02}, K{-0.45, 0.2, -1e-3, 1e-3, 0},
                     K{0.3, -0.05, 2e-4, 3e-4, 0}, K{0.0065, 0.33, 1e-3, -5e-4, 0.087},
                     K{0.039, 0.328, 1.7e-4, -3.5e-4, -0.104}}) {
    PinholeRadtan cam = PinholeRadtan::fromHorizontalFov(kWidth, kHeight, 75 * kDeg);
    cam.k1 = k.k1;
    cam.k2 = k.k2;
    cam.p1 = k.p1;
    cam.p2 = k.p2;
    cam.k3 = k.k3;
    cam.finalize();
    expectUndistortRoundTrips(cam, 2000, rng);
  }
  // Points where plain Newton fails: it bounces between the bracket ends in the radial solve, or
  // its 2-D step leaves the monotonic branch near the fold-over.
  struct Case {
    K k;
    Eigen::Vector2d xn;
  };
  for (const Case& c : {Case{{0.038772156806976765, 0.32847988448975973, 1.6665452114423152e-4,
                              -3.5065964210073035e-4, -0.1036964733500248},
                             {-0.21575012116998063, -1.1147719632039494}},
                        Case{{-0.37449177305341091, 0.35462010848254621, -0.00175088748407548,
                              0.0016876656011290733, -0.090052319031159248},
                             {1.3047812560520053, -0.69354227635302612}}}) {
    PinholeRadtan cam = PinholeRadtan::fromHorizontalFov(kWidth, kHeight, 75 * kDeg);
    cam.k1 = c.k.k1;
    cam.k2 = c.k.k2;
    cam.p1 = c.k.p1;
    cam.p2 = c.k.p2;
    cam.k3 = c.k.k3;
    cam.finalize();
    Eigen::Vector2d u, xn;
    ASSERT_TRUE(cam.project(Eigen::Vector3d(c.xn.x(), c.xn.y(), 1), &u, nullptr));
    ASSERT_TRUE(cam.undistort(u, &xn)) << "k1 " << cam.k1;
    EXPECT_LT((xn - c.xn).norm(), 1e-10) << "k1 " << cam.k1;
  }
  // Random lenses, well beyond what a calibration would produce.
  std::uniform_real_distribution<double> u1(-0.6, 0.6), u2(-0.4, 0.4), u3(-0.15, 0.15),
      up(-2e-3, 2e-3);
  for (int lens = 0; lens < 300; ++lens) {
    PinholeRadtan cam = PinholeRadtan::fromHorizontalFov(kWidth, kHeight, 75 * kDeg);
    cam.k1 = u1(rng);
    cam.k2 = u2(rng);
    cam.k3 = u3(rng);
    cam.p1 = up(rng);
    cam.p2 = up(rng);
    cam.finalize();
    expectUndistortRoundTrips(cam, 100, rng);
  }
}

TEST(PinholeRadtan, FromHorizontalFov) {
  for (double fov_deg : {30.0, 75.0, 120.0, 170.0}) {
    const PinholeRadtan cam = PinholeRadtan::fromHorizontalFov(kWidth, kHeight, fov_deg * kDeg);
    EXPECT_EQ(cam.width, kWidth);
    EXPECT_EQ(cam.height, kHeight);
    EXPECT_EQ(cam.fx, cam.fy);
    EXPECT_EQ(cam.cx, 959.5);
    EXPECT_EQ(cam.cy, 539.5);
    EXPECT_EQ(cam.k1, 0);
    EXPECT_EQ(cam.p1, 0);
    // The angle between the rays through the left and right sensor edges is the fov.
    Eigen::Vector3d left, right;
    ASSERT_TRUE(cam.unproject(Eigen::Vector2d(-0.5, cam.cy), &left));
    ASSERT_TRUE(cam.unproject(Eigen::Vector2d(kWidth - 0.5, cam.cy), &right));
    EXPECT_NEAR(std::acos(left.dot(right)), fov_deg * kDeg, 1e-12) << fov_deg;
    EXPECT_NEAR(left.y(), 0, 1e-15);
    EXPECT_NEAR(std::atan2(-left.x(), left.z()), fov_deg * kDeg / 2, 1e-12) << fov_deg;
  }
  EXPECT_THROW(PinholeRadtan::fromHorizontalFov(0, kHeight, 1.0), std::invalid_argument);
  EXPECT_THROW(PinholeRadtan::fromHorizontalFov(kWidth, kHeight, 0.0), std::invalid_argument);
  EXPECT_THROW(PinholeRadtan::fromHorizontalFov(kWidth, kHeight, std::numbers::pi),
               std::invalid_argument);
}

TEST_P(LaparoscopeTest, DownsampledModelMatchesTheHalvedImage) {
  for (int h : {1, 2}) {
    const PinholeRadtan half = cam.downsampled(h);
    EXPECT_EQ(half.width, cam.width >> h);
    EXPECT_EQ(half.height, cam.height >> h);
    const double s = 1.0 / (1 << h);
    for (size_t i = 0; i < points.size(); ++i) {
      Eigen::Vector2d u, v;
      ASSERT_TRUE(cam.project(points[i], &u, nullptr));
      ASSERT_TRUE(half.project(points[i], &v, nullptr));
      // A 2x2 box's output pixel x covers input pixels 2x and 2x+1: centre 2x + 0.5.
      EXPECT_LT((v - ((u.array() + 0.5) * s - 0.5).matrix()).norm(), 1e-9);
      Eigen::Vector2d x0, x1;
      ASSERT_TRUE(cam.undistort(u, &x0));
      ASSERT_TRUE(half.undistort(v, &x1));
      EXPECT_LT((x0 - x1).norm(), 1e-9);
    }
  }
}

TEST(PinholeRadtan, InImage) {
  const PinholeRadtan cam = laparoscope(-0.02);
  EXPECT_TRUE(cam.inImage({-0.5, -0.5}));
  EXPECT_TRUE(cam.inImage({kWidth - 0.5 - 1e-9, kHeight - 0.5 - 1e-9}));
  EXPECT_FALSE(cam.inImage({kWidth - 0.5, 100}));
  EXPECT_FALSE(cam.inImage({100, kHeight - 0.5}));
  EXPECT_FALSE(cam.inImage({-0.5 - 1e-9, 100}));
  EXPECT_FALSE(cam.inImage({100, -0.5 - 1e-9}));
  EXPECT_TRUE(cam.inImage({10, 10}, 10.5));
  EXPECT_FALSE(cam.inImage({10, 10}, 10.6));
  EXPECT_FALSE(cam.inImage({kWidth - 10, 500}, 10));
  EXPECT_TRUE(cam.inImage({kWidth - 11, 500}, 10));
}

// A ~4.5 mm stereo laparoscope with slightly toed-in cameras of slightly different intrinsics.
StereoRig laparoscopeRig() {
  StereoRig rig;
  rig.cam0 = laparoscope(-0.02);
  rig.cam1 = laparoscope(-0.02);
  rig.cam1.fx *= 0.997;
  rig.cam1.fy *= 0.998;
  rig.cam1.cx -= 11.0;
  rig.cam1.cy += 3.0;
  rig.cam1.k1 = -0.29;
  rig.cam1.finalize();
  rig.T_c0_c1 = SE3d(SO3d::exp(Eigen::Vector3d(0.004, -0.03, 0.006)),
                     Eigen::Vector3d(4.5e-3, 0.08e-3, -0.05e-3));
  return rig;
}

TEST(StereoRig, EssentialSatisfiesEpipolarConstraint) {
  const StereoRig rig = laparoscopeRig();
  const Eigen::Matrix3d E = rig.essential();
  const Eigen::Vector3d t = rig.T_c0_c1.translation();
  const SE3d T_c1_c0 = rig.T_c0_c1.inverse();
  std::mt19937 rng(11);
  std::uniform_real_distribution<double> depth(0.03, 0.15);
  std::vector<Eigen::Vector3d> b0s, b1s;
  for (const Eigen::Vector2d& u0 : pixelsCoveringImage(3000, rng)) {
    Eigen::Vector3d b0;
    ASSERT_TRUE(rig.cam0.unproject(u0, &b0));
    const Eigen::Vector3d p0 = b0 / b0.z() * depth(rng);
    const Eigen::Vector3d p1 = T_c1_c0 * p0;
    Eigen::Vector2d u1;
    if (!rig.cam1.project(p1, &u1, nullptr) || !rig.cam1.inImage(u1)) continue;
    // Scale and sign of E: E p1 = t x R p1 = t x (p0 - t) = t x p0.
    EXPECT_LT((E * p1 - t.cross(p0)).norm(), 1e-14);
    // The constraint on the bearings recovered from the distorted pixels of both cameras.
    Eigen::Vector3d b1;
    ASSERT_TRUE(rig.cam1.unproject(u1, &b1));
    EXPECT_LT(std::abs(b0.dot(E * b1)), 1e-12) << "u0 " << u0.transpose();
    // Normalized homogeneous points (x/z, y/z, 1), as documented.
    EXPECT_LT(std::abs((b0 / b0.z()).dot(E * (b1 / b1.z()))), 1e-11);
    b0s.push_back(b0);
    b1s.push_back(b1);
  }
  ASSERT_GT(b0s.size(), 2000u);  // most of the left image is seen by the right camera
  // Mismatched pairs violate it by ~|t| x angle: E is not a trivially satisfied matrix.
  int violated = 0;
  for (size_t i = 0; i + 1 < b0s.size(); ++i) {
    violated += std::abs(b0s[i].dot(E * b1s[i + 1])) > 1e-6;
  }
  EXPECT_GT(violated, 0.95 * b0s.size());
  // An essential matrix has singular values (|t|, |t|, 0).
  const Eigen::Vector3d sv = Eigen::JacobiSVD<Eigen::Matrix3d>(E).singularValues();
  EXPECT_NEAR(sv(0), t.norm(), 1e-15);
  EXPECT_NEAR(sv(1), t.norm(), 1e-15);
  EXPECT_NEAR(sv(2), 0, 1e-15);
}

}  // namespace
}  // namespace trocar
