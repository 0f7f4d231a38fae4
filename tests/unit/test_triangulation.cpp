// Two-view triangulation and the epipolar error on synthetic stereo geometry: a 4.5 mm baseline
// and tissue at 3-20 cm, as in a stereo laparoscope.
#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <random>
#include <vector>

#include "core/frontend/triangulation.h"
#include "core/models/camera.h"

namespace trocar {
namespace {

constexpr double kBaseline = 0.0045;

// A random rig: c1 4.5 mm from c0 in a mostly lateral direction, rotated by up to ~3 deg.
SE3d randomRig(std::mt19937& rng) {
  std::normal_distribution<double> n(0, 1);
  const Eigen::Vector3d w = 0.03 * Eigen::Vector3d(n(rng), n(rng), n(rng));
  const Eigen::Vector3d t =
      kBaseline * Eigen::Vector3d(1.0, 0.2 * n(rng), 0.1 * n(rng)).normalized();
  return SE3d(SO3d::exp(w), t);
}

// A point in c0's ~75 deg field of view at depth z in [3, 20] cm.
Eigen::Vector3d randomPoint(std::mt19937& rng) {
  std::uniform_real_distribution<double> xy(-0.75, 0.75), z(0.03, 0.20);
  const double d = z(rng);
  return Eigen::Vector3d(xy(rng) * d, 0.55 * xy(rng) * d, d);
}

double median(std::vector<double> v) {
  std::nth_element(v.begin(), v.begin() + v.size() / 2, v.end());
  return v[v.size() / 2];
}

TEST(Triangulation, RecoversExactPoints) {
  std::mt19937 rng(1);
  for (int trial = 0; trial < 2000; ++trial) {
    const SE3d T_c0_c1 = randomRig(rng);
    const Eigen::Vector3d p = randomPoint(rng);
    const Eigen::Vector3d b0 = p.normalized(), b1 = (T_c0_c1.inverse() * p).normalized();
    Eigen::Vector3d est;
    double parallax = -1;
    ASSERT_TRUE(triangulate(b0, b1, T_c0_c1, &est, &parallax));
    EXPECT_LT((est - p).norm(), 1e-10 * p.norm()) << trial;
    // The angle at p between the two centres.
    const Eigen::Vector3d c1 = T_c0_c1.translation();
    const double expected = std::acos(p.normalized().dot((p - c1).normalized()));
    EXPECT_NEAR(parallax, expected, 1e-9);
  }
  // Bearings need not be unit length.
  const SE3d T(SO3d(), Eigen::Vector3d(kBaseline, 0, 0));
  const Eigen::Vector3d p(0.01, -0.02, 0.1);
  Eigen::Vector3d est;
  ASSERT_TRUE(triangulate(p / p.z(), T.inverse() * p * 3.0, T, &est));
  EXPECT_LT((est - p).norm(), 1e-12);
}

TEST(Triangulation, NoiseSensitivityMatchesTheDisparityModel) {
  // Bearing noise of sigma rad per view gives disparity noise sqrt(2) sigma and a relative depth
  // error of z sqrt(2) sigma / b (first order, lateral rig).
  std::mt19937 rng(2);
  std::normal_distribution<double> n(0, 1);
  const double sigma = 0.1 / 1250.0;  // 0.1 px at 1080p
  const SE3d T(SO3d(), Eigen::Vector3d(kBaseline, 0, 0));
  for (const double z : {0.05, 0.10, 0.20}) {
    std::vector<double> rel;
    for (int i = 0; i < 4000; ++i) {
      Eigen::Vector3d p = randomPoint(rng);
      p *= z / p.z();
      const auto noisy = [&](const Eigen::Vector3d& b) {
        const Eigen::Vector3d u = b.normalized();
        Eigen::Vector3d e(n(rng), n(rng), n(rng));
        e -= e.dot(u) * u;
        return (u + sigma * e).eval();
      };
      Eigen::Vector3d est;
      ASSERT_TRUE(triangulate(noisy(p), noisy(T.inverse() * p), T, &est));
      rel.push_back(std::abs(est.norm() - p.norm()) / p.norm());
    }
    // Median of |N(0, s)| is 0.674 s; obliquity spreads it a little, so allow +-35%.
    const double predicted = 0.674 * z * std::sqrt(2.0) * sigma / kBaseline;
    EXPECT_GT(median(rel), 0.65 * predicted) << "z = " << z;
    EXPECT_LT(median(rel), 1.35 * predicted) << "z = " << z;
  }
}

TEST(Triangulation, RejectsPointsBehindACameraAndParallelRays) {
  const SE3d T(SO3d(), Eigen::Vector3d(kBaseline, 0, 0));
  const Eigen::Vector3d p(0.01, 0.005, 0.08);
  Eigen::Vector3d est(7, 7, 7);
  const Eigen::Vector3d b0 = p.normalized(), b1 = (T.inverse() * p).normalized();
  // Rays that meet behind c0 (and c1): both reversed.
  EXPECT_FALSE(triangulate(-b0, -b1, T, &est));
  // Rays converging on the wrong side: c0's ray swapped for c1's gives crossing behind.
  EXPECT_FALSE(triangulate(b1, b0, T, &est));
  // Lines meeting at q, in front of c0 but behind c1 (c1's ray reversed).
  const Eigen::Vector3d q(-0.2, 0, 0.01);
  EXPECT_FALSE(triangulate(q.normalized(), -(T.inverse() * q).normalized(), T, &est));
  EXPECT_TRUE(triangulate(q.normalized(), (T.inverse() * q).normalized(), T, &est));
  est = Eigen::Vector3d(7, 7, 7);
  // Parallel rays (a point at infinity): depth undetermined.
  double parallax = -1;
  EXPECT_FALSE(triangulate(b0, b0, T, &est, &parallax));
  EXPECT_LT(parallax, 1e-12);
  // Rays along the baseline: parallel as well.
  EXPECT_FALSE(triangulate(Eigen::Vector3d::UnitX(), Eigen::Vector3d::UnitX(), T, &est));
  EXPECT_EQ(est, Eigen::Vector3d(7, 7, 7));  // untouched on failure
}

TEST(Triangulation, EpipolarErrorSeparatesTrueAndWrongPairs) {
  std::mt19937 rng(3);
  int wrong_small = 0;
  for (int trial = 0; trial < 1000; ++trial) {
    StereoRig rig;
    rig.T_c0_c1 = randomRig(rng);
    const Eigen::Matrix3d E = rig.essential() / kBaseline;  // unit baseline: normalized-plane units
    const Eigen::Vector3d p = randomPoint(rng), q = randomPoint(rng);
    const Eigen::Vector3d x0 = p / p.z();
    const Eigen::Vector3d p1 = rig.T_c0_c1.inverse() * p, q1 = rig.T_c0_c1.inverse() * q;
    EXPECT_LT(epipolarError(x0, p1 / p1.z(), E), 1e-12);
    // Metric E: the same, scaled by the baseline.
    EXPECT_NEAR(epipolarError(x0, p1 / p1.z(), rig.essential()), 0.0, 1e-14);
    if (epipolarError(x0, q1 / q1.z(), E) < 2e-3) ++wrong_small;
  }
  // A random other point lies within 2e-3 of the epipolar line (the band of ~1-2 px the matcher
  // searches) only by chance: ~ band / field height.
  EXPECT_LT(wrong_small, 20);
  // One pixel off the epipolar line (rectified rig, f = 1250 px) is 1/f in unit-baseline units.
  StereoRig rect;
  rect.T_c0_c1 = SE3d(SO3d(), Eigen::Vector3d(kBaseline, 0, 0));
  const Eigen::Vector3d x0(0.1, 0.2, 1), x1(0.05, 0.2 + 1.0 / 1250, 1);
  EXPECT_NEAR(epipolarError(x0, x1, rect.essential() / kBaseline), 1.0 / 1250, 1e-12);
}

}  // namespace
}  // namespace trocar
