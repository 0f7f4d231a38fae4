// The trocar constraint and the IMU measurement model.
#include <gtest/gtest.h>

#include <cmath>
#include <random>

#include "core/models/imu_model.h"
#include "core/models/trocar_constraint.h"

using namespace trocar;

namespace {
SO3d randomRotation(std::mt19937_64& rng) {
  std::normal_distribution<double> n(0, 1);
  return SO3d::exp(Eigen::Vector3d(n(rng), n(rng), n(rng)));
}
}  // namespace

TEST(TrocarConstraint, PoseDepthAndResidualAreConsistent) {
  std::mt19937_64 rng(3);
  const TrocarConstraint cs[] = {
      TrocarConstraint::paperXAxis(), TrocarConstraint::zeroDegree(Eigen::Vector3d(0.00225, 0, 0)),
      TrocarConstraint::oblique(M_PI / 6, Eigen::Vector3d(0.00225, 0.001, 0))};
  for (const TrocarConstraint& c : cs) {
    EXPECT_NEAR(c.d_c().norm(), 1.0, 1e-15);
    EXPECT_NEAR(c.o_c().dot(c.d_c()), 0.0, 1e-15);
    const Eigen::Matrix<double, 2, 3> B = c.pivotBasis();
    EXPECT_LT((B * B.transpose() - Eigen::Matrix2d::Identity()).norm(), 1e-12);
    EXPECT_LT((B * c.d_c()).norm(), 1e-12);
    for (int k = 0; k < 50; ++k) {
      const SO3d R = randomRotation(rng);
      const double s = 0.05 + 0.1 * (k / 50.0);
      const SE3d T_c_w = c.pose(R, s);
      // The trocar (world origin) lies on the shaft line, s along it.
      EXPECT_NEAR(c.depth(T_c_w), s, 1e-14);
      EXPECT_LT(c.pivotResidual(T_c_w).norm(), 1e-14);
      // The camera is |o_c + s d_c| from the trocar.
      EXPECT_NEAR(T_c_w.inverse().translation().norm(), (c.o_c() + s * c.d_c()).norm(), 1e-14);
      // An offset orthogonal to the shaft shows up in the residual, one along it does not.
      const Eigen::Vector3d e = B.transpose() * Eigen::Vector2d(0.003, -0.001);
      const SE3d off(R, T_c_w.translation() + e + 0.01 * c.d_c());
      EXPECT_LT((c.pivotResidual(off) - Eigen::Vector2d(0.003, -0.001)).norm(), 1e-14);
      EXPECT_LT((c.project(off).translation() - (T_c_w.translation() + 0.01 * c.d_c())).norm(),
                1e-14);
      // Gyro update (paper eq. update_imu): the camera rotates on the sphere about the trocar.
      const SO3d dR = SO3d::exp(Eigen::Vector3d(0.02, -0.01, 0.03));
      const SE3d T2 = c.propagate(T_c_w, dR);
      EXPECT_NEAR(c.depth(T2), s, 1e-14);
      EXPECT_LT(ominus(T2.inverse().so3(), T_c_w.inverse().so3() * dR).norm(), 1e-14);
    }
    // R_s_c takes the shaft direction to -z of the shaft frame.
    EXPECT_LT((c.R_s_c() * c.d_c() + Eigen::Vector3d::UnitZ()).norm(), 1e-12);
  }
  EXPECT_LT(TrocarConstraint::zeroDegree().R_s_c().log().norm(), 1e-12);
  EXPECT_NEAR(std::acos(-TrocarConstraint::oblique(M_PI / 6).d_c().z()), M_PI / 6, 1e-12);
}

TEST(ImuModel, CorrectionInvertsTheMeasurementModel) {
  ImuIntrinsics x;
  x.b_g = Eigen::Vector3d(0.01, -0.02, 0.005);
  x.b_a = Eigen::Vector3d(0.1, -0.05, 0.2);
  x.b_m = Eigen::Vector3d(3, -2, 1);
  x.d_a = 1.02;
  x.d_m = 0.95;
  ImuNoise quiet{0, 0, 0, 0, 0};
  ImuSampler s(x, quiet, 220, 2.0, 1);
  const Eigen::Vector3d w(0.3, -0.1, 0.2), f(0.5, 9.7, -0.4), m(20, -30, 10);
  const ImuSample smp = s.sample(0.5, 0, 0, w, f);
  EXPECT_LT((x.correctGyro(smp.gyro_i) - w).norm(), 1e-12);
  EXPECT_LT((x.correctAccel(smp.accel_i) - f).norm(), 1e-12);
  EXPECT_LT((x.correctMag(s.sampleMag(0, 0, m).mag_i) - m).norm(), 1e-12);
  // At rest the corrected accelerometer measures |g| (the calibration's sphere, paper §V-B).
  const Eigen::Vector3d f_rest =
      SO3d::exp(Eigen::Vector3d(0.3, 1.0, -2.0)).inverse() * -gravityWorld();
  EXPECT_NEAR(x.correctAccel(s.sample(1.0, 0, 0, Eigen::Vector3d::Zero(), f_rest).accel_i).norm(),
              kGravityNorm, 1e-12);
}

TEST(ImuModel, NoiseAndBiasWalkFollowTheDensities) {
  ImuNoise n;
  n.gyro_noise_density = 2e-3;
  n.accel_noise_density = 3e-2;
  n.gyro_random_walk = 1e-3;
  n.accel_random_walk = 0;
  const double rate = 200;
  ImuSampler s(ImuIntrinsics{}, n, rate, 200.0, 9);
  double sg = 0, sa = 0;
  const int N = 20000;
  for (int k = 0; k < N; ++k) {
    const double t = k / rate;
    const ImuSample m = s.sample(t, 0, 0, Eigen::Vector3d::Zero(), Eigen::Vector3d::Zero());
    const ImuIntrinsics x = s.intrinsicsAt(t);
    sg += (m.gyro_i - x.b_g).squaredNorm();
    sa += (m.accel_i - x.b_a).squaredNorm();
  }
  // σ_discrete = density · sqrt(rate) per axis.
  EXPECT_NEAR(std::sqrt(sg / (3 * N)), 2e-3 * std::sqrt(rate), 2e-3 * std::sqrt(rate) * 0.03);
  EXPECT_NEAR(std::sqrt(sa / (3 * N)), 3e-2 * std::sqrt(rate), 3e-2 * std::sqrt(rate) * 0.03);
  // Bias after 100 s: σ = walk · sqrt(T) per axis; check over many independent walks.
  double sb = 0;
  const int W = 200;
  for (int w = 0; w < W; ++w) {
    ImuSampler sw(ImuIntrinsics{}, n, rate, 101.0, 1000 + w);
    sb += sw.intrinsicsAt(100.0).b_g.squaredNorm();
  }
  EXPECT_NEAR(std::sqrt(sb / (3 * W)), 1e-3 * 10.0, 1e-3 * 10.0 * 0.12);
}

TEST(MagneticField, EarthFieldAndDipole) {
  const MagneticField f = MagneticField::earth(48.6, 64 * M_PI / 180);
  EXPECT_NEAR(f.m_w.norm(), 48.6, 1e-12);
  EXPECT_LT(f.m_w.z(), 0);  // points down in the northern hemisphere
  EXPECT_NEAR(f.m_w.y(), 0, 1e-15);
  MagneticField d = f;
  d.dipole_moment_w = Eigen::Vector3d(0, 0, 1);
  d.dipole_p_w = Eigen::Vector3d::Zero();
  // On the axis at 0.5 m: B = µ0/4π · 2m/r³ = 1e-7 · 2 / 0.125 T = 1.6 µT along +z.
  EXPECT_NEAR((d.at(Eigen::Vector3d(0, 0, 0.5)) - f.m_w).z(), 1.6, 1e-9);
}
