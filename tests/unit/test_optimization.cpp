// The windowed optimisation (core/optimization): every residual's Jacobian against numeric
// differentiation on the pose manifold, the manifold's invariants, the gyro preintegration's
// bias Jacobian, each residual zero at the truth, and a synthetic window with exact ground
// truth whose poses, landmarks and gyro bias are perturbed and recovered.
#include <ceres/ceres.h>
#include <ceres/manifold_test_utils.h>
#include <gtest/gtest.h>

#include <random>

#include "core/models/trocar_constraint.h"
#include "core/optimization/bias_residual.h"
#include "core/optimization/field_residual.h"
#include "core/optimization/gravity_residual.h"
#include "core/optimization/gyro_residual.h"
#include "core/optimization/pivot_residual.h"
#include "core/optimization/pose_manifold.h"
#include "core/optimization/reprojection_cost.h"
#include "core/optimization/window_optimizer.h"
#include "tests/support/synthetic_window.h"

namespace trocar {
namespace {

using testing_support::kDeg;
using testing_support::SyntheticWindow;
using testing_support::testRig;

SE3d somePose(double a, double s) {
  const TrocarConstraint c = TrocarConstraint::zeroDegree();
  return c.pose(SO3d::exp(Eigen::Vector3d(0.3 + a, -0.2 + 0.5 * a, 0.1 - a)), s);
}

// The cost function's Jacobians (autodiff), taken to each block's tangent space through its
// manifold's PlusJacobian, against central differences of the residual along Plus(x, ±h e_j).
void expectJacobiansMatch(ceres::CostFunction* cost, std::vector<const ceres::Manifold*> manifolds,
                          std::vector<double*> params, const char* what) {
  const int m = cost->num_residuals();
  const std::vector<int32_t>& sizes = cost->parameter_block_sizes();
  std::vector<Eigen::Matrix<double, Eigen::Dynamic, Eigen::Dynamic, Eigen::RowMajor>> J;
  std::vector<double*> jac;
  for (int32_t n : sizes) J.emplace_back(m, n);
  for (auto& j : J) jac.push_back(j.data());
  Eigen::VectorXd r(m);
  ASSERT_TRUE(cost->Evaluate(params.data(), r.data(), jac.data())) << what;
  for (size_t b = 0; b < params.size(); ++b) {
    const ceres::Manifold* mf = manifolds[b];
    const int n = sizes[b], t = mf ? mf->TangentSize() : n;
    Eigen::MatrixXd plus = Eigen::MatrixXd::Identity(n, t);
    if (mf) {
      Eigen::Matrix<double, Eigen::Dynamic, Eigen::Dynamic, Eigen::RowMajor> pj(n, t);
      mf->PlusJacobian(params[b], pj.data());
      plus = pj;
    }
    const Eigen::MatrixXd analytic = J[b] * plus;
    Eigen::MatrixXd numeric(m, t);
    const std::vector<double> x0(params[b], params[b] + n);
    for (int j = 0; j < t; ++j) {
      Eigen::VectorXd rp(m), rm(m), d = Eigen::VectorXd::Zero(t);
      const double h = 1e-6;
      for (const double sign : {1.0, -1.0}) {
        d[j] = sign * h;
        std::vector<double> x(n);
        if (mf)
          mf->Plus(x0.data(), d.data(), x.data());
        else
          for (int k = 0; k < n; ++k) x[k] = x0[k] + d[k];
        std::copy(x.begin(), x.end(), params[b]);
        ASSERT_TRUE(cost->Evaluate(params.data(), sign > 0 ? rp.data() : rm.data(), nullptr))
            << what;
      }
      std::copy(x0.begin(), x0.end(), params[b]);
      numeric.col(j) = (rp - rm) / (2 * h);
    }
    const double scale = std::max(1.0, analytic.cwiseAbs().maxCoeff());
    EXPECT_LT((analytic - numeric).cwiseAbs().maxCoeff(), 1e-6 * scale)
        << what << ", block " << b << ":\n"
        << analytic << "\nnumeric:\n"
        << numeric;
  }
  delete cost;
}

TEST(PoseManifold, InvariantsHold) {
  using namespace ceres;  // the macro names Ceres' helpers unqualified
  PoseManifold manifold;
  double x[7], y[7];
  toPoseBlock(somePose(0.1, 0.07), x);
  toPoseBlock(somePose(-0.2, 0.09), y);
  const Eigen::Map<const Eigen::VectorXd> xv(x, 7), yv(y, 7);
  const Eigen::VectorXd delta =
      (Eigen::VectorXd(6) << 0.01, -0.02, 0.03, 1e-3, 2e-3, -1e-3).finished();
  EXPECT_THAT_MANIFOLD_INVARIANTS_HOLD(manifold, xv, delta, yv, 1e-9);
}

TEST(Residuals, JacobiansMatchNumericDifferentiation) {
  const StereoRig rig = testRig();
  const TrocarConstraint c = TrocarConstraint::zeroDegree(Eigen::Vector3d(0.0025, 0, 0));
  PoseManifold pm;
  double p1[7], p2[7];
  toPoseBlock(somePose(0.02, 0.08), p1);
  toPoseBlock(somePose(0.05, 0.083), p2);
  double x[3] = {0.004, -0.003, 0.07};
  double b[3] = {0.003, -0.002, 0.001}, b2[3] = {0.0031, -0.0021, 0.0012};

  expectJacobiansMatch(new ceres::AutoDiffCostFunction<PivotResidual, 2, 7>(new PivotResidual{
                           c.pivotBasis(), c.o_c(), Eigen::Vector3d(0.001, -0.002, 0.0005), 0.7}),
                       {&pm}, {p1}, "pivot");
  expectJacobiansMatch(new ceres::AutoDiffCostFunction<GravityResidual, 3, 7>(new GravityResidual{
                           Eigen::Vector3d(0.3, -9.7, 1.1), Eigen::Vector3d(0, 0, -9.81), 2.0}),
                       {&pm}, {p1}, "accelerometer");
  expectJacobiansMatch(new ceres::AutoDiffCostFunction<FieldResidual, 3, 7>(new FieldResidual{
                           Eigen::Vector3d(20, -30, 25), Eigen::Vector3d(48.6, 0, 0), 0.5}),
                       {&pm}, {p1}, "magnetometer");
  GyroPreintegration pre(SO3d::exp(Eigen::Vector3d(0.1, 0.2, -0.3)), Eigen::Vector3d(0.001, 0, 0),
                         1.2e-4);
  for (int k = 0; k < 40; ++k) pre.add(Eigen::Vector3d(0.3, -0.1 * k / 40.0, 0.2), 0.005);
  expectJacobiansMatch(new ceres::AutoDiffCostFunction<GyroResidual, 3, 7, 7, 3>(
                           new GyroResidual{pre.dR(), pre.J_bias(), pre.bias0(), 3.0}),
                       {&pm, &pm, nullptr}, {p1, p2, b}, "gyroscope");
  for (int eye = 0; eye < 2; ++eye) {
    const ReprojectionResidual base{eye ? &rig.cam1 : &rig.cam0,
                                    eye ? rig.T_c0_c1.inverse() : SE3d(),
                                    Eigen::Vector2d(1000, 500), 0.3};
    expectJacobiansMatch(new ceres::AutoDiffCostFunction<ReprojectionResidual, 2, 7, 7, 3>(
                             new ReprojectionResidual(base)),
                         {&pm, &pm, nullptr}, {p2, p1, x}, "reprojection");
    expectJacobiansMatch(new ceres::AutoDiffCostFunction<AnchorReprojectionResidual, 2, 3>(
                             new AnchorReprojectionResidual{base}),
                         {nullptr}, {x}, "anchor reprojection");
  }
  expectJacobiansMatch(
      new ceres::AutoDiffCostFunction<BiasWalkResidual, 3, 3, 3>(new BiasWalkResidual{100.0}),
      {nullptr, nullptr}, {b, b2}, "bias walk");
}

// The analytic reprojection Jacobians against the functor's automatic differentiation, in the
// ambient pose coordinates, for both eyes and poses far from the identity.
TEST(Residuals, AnalyticReprojectionMatchesAutodiff) {
  const StereoRig rig = testRig();
  double p1[7], p2[7], x[3] = {0.006, -0.004, 0.065};
  for (int trial = 0; trial < 4; ++trial) {
    toPoseBlock(somePose(0.1 * trial, 0.08), p1);
    toPoseBlock(somePose(0.1 * trial + 0.03, 0.082), p2);
    for (int eye = 0; eye < 2; ++eye) {
      const ReprojectionResidual base{eye ? &rig.cam1 : &rig.cam0,
                                      eye ? rig.T_c0_c1.inverse() : SE3d(),
                                      Eigen::Vector2d(900, 600), 0.7};
      ceres::AutoDiffCostFunction<ReprojectionResidual, 2, 7, 7, 3> autodiff(
          new ReprojectionResidual(base));
      ReprojectionCost analytic(base);
      const double* params[3] = {p2, p1, x};
      double ra[2], rb[2], ja[3][21], jb[3][21];
      double* Ja[3] = {ja[0], ja[1], ja[2]};
      double* Jb[3] = {jb[0], jb[1], jb[2]};
      ASSERT_TRUE(autodiff.Evaluate(params, ra, Ja));
      ASSERT_TRUE(analytic.Evaluate(params, rb, Jb));
      EXPECT_NEAR(ra[0], rb[0], 1e-9);
      EXPECT_NEAR(ra[1], rb[1], 1e-9);
      for (int b = 0; b < 3; ++b)
        for (int k = 0; k < (b == 2 ? 6 : 14); ++k)
          EXPECT_NEAR(ja[b][k], jb[b][k], 1e-6 * std::max(1.0, std::abs(ja[b][k])))
              << "eye " << eye << " block " << b << " entry " << k;
    }
  }
}

// J_b of the preintegration against re-integrating with a perturbed bias.
TEST(GyroPreintegration, BiasJacobianMatchesReintegration) {
  const SO3d R_c_i = SO3d::exp(Eigen::Vector3d(0.4, -0.3, 0.2));
  const Eigen::Vector3d b0(0.002, -0.001, 0.003);
  auto integrate = [&](const Eigen::Vector3d& b) {
    GyroPreintegration p(R_c_i, b, 1.2e-4);
    for (int k = 0; k < 44; ++k)
      p.add(Eigen::Vector3d(0.5 * std::sin(0.1 * k), 0.3, -0.2 * std::cos(0.2 * k)), 1.0 / 220);
    return p;
  };
  const GyroPreintegration p0 = integrate(b0);
  Eigen::Matrix3d numeric;
  const double h = 1e-6;
  for (int j = 0; j < 3; ++j) {
    Eigen::Vector3d db = Eigen::Vector3d::Zero();
    db[j] = h;
    numeric.col(j) = (p0.dR().inverse() * integrate(b0 + db).dR()).log() / h;
  }
  EXPECT_LT((numeric - p0.J_bias()).norm(), 1e-5) << numeric << "\n" << p0.J_bias();
  // First order over a realistic bias error: ΔR(b) from J_b within 1e-6 rad of re-integrating.
  const Eigen::Vector3d db(0.005, -0.004, 0.003);
  EXPECT_LT(ominus(p0.dR(b0 + db), integrate(b0 + db).dR()).norm(), 1e-6);
  EXPECT_NEAR(p0.duration_s(), 44.0 / 220, 1e-12);
  EXPECT_GT(p0.covariance().trace(), 0);
}

double rotationErrorDeg(const SE3d& a, const SE3d& b) {
  return ominus(a.so3(), b.so3()).norm() / kDeg;
}

TEST(Residuals, AreZeroAtTheTruth) {
  SyntheticWindow s(0.0);
  WindowOptions o;
  o.max_iterations = 0;
  s.w.bias_prior = s.bias_true;
  const WindowResult r = WindowOptimizer(s.rig, s.constraint, o).process(s.w);
  for (int t = 0; t < kResidualTypeCount; ++t)
    EXPECT_LT(r.cost[t].before, 1e-12) << toString(ResidualType(t));
  EXPECT_GT(r.cost[int(ResidualType::kReprojection)].count, 1000);
  EXPECT_EQ(r.cost[int(ResidualType::kGyro)].count, 18);
  EXPECT_EQ(r.cost[int(ResidualType::kPivot)].count, 9);  // not for the fixed keyframe
}

// Under the paper's weights and with every residual whitened alone (normalise_counts false).
class WindowOptimizerWeights : public testing::TestWithParam<bool> {};
INSTANTIATE_TEST_SUITE_P(NormaliseCounts, WindowOptimizerWeights, testing::Bool());

TEST_P(WindowOptimizerWeights, RecoversPerturbedPosesLandmarksAndTheGyroBias) {
  SyntheticWindow s;
  s.perturb();
  WindowOptions o;
  o.normalise_counts = GetParam();
  o.max_iterations = 100;
  // Table II's gyro variance (0.0051 rad², real data: σ ≈ 4°, mostly tracking error) makes a
  // 0.3 °/s bias (0.06° per 0.2 s) invisible; this gyro is exact up to its bias, so say so.
  o.var_gyro = 1e-6;
  // No idea of the bias. With the paper's α (1/N on reprojection) vision weighs little against
  // any whitened term: a prior of even 3 °/s held the estimate 7 % short of the truth.
  s.w.bias_prior_sigma = {1.0, 1.0};
  const WindowResult r = WindowOptimizer(s.rig, s.constraint, o).process(s.w);
  ASSERT_TRUE(r.ok) << r.why;
  double worst_rot = 0, worst_t = 0;
  for (size_t k = 0; k < s.truth.size(); ++k) {
    worst_rot = std::max(worst_rot, rotationErrorDeg(r.T_c_w[k], s.truth[k]));
    worst_t = std::max(worst_t, (r.T_c_w[k].translation() - s.truth[k].translation()).norm());
  }
  EXPECT_LT(worst_rot, 0.02) << r.iterations << " iterations";
  EXPECT_LT(worst_t, 2e-4);
  for (int b = 0; b < 2; ++b)
    EXPECT_LT((r.bias[8][b] - s.bias_true[b]).norm() / kDeg, 0.03)
        << "board " << b << ": " << r.bias[8][b].transpose() / kDeg << " deg/s";
  for (int t = 0; t < kResidualTypeCount; ++t)
    EXPECT_LE(r.cost[t].after, r.cost[t].before + 1e-12) << toString(ResidualType(t));
}

// The window's biases are tied keyframe to keyframe by the random walk and pulled together
// only by the gyro terms, a direction ~1e-8 as stiff as the rest: under Ceres' default first
// trust region (1e4) ten iterations moved them 3 % of the way (0.47 °/s off stayed 0.46) and
// the solver stopped on a cost that barely fell. Within the default iteration budget, under
// Table II's gyro weight and a stronger one, with no idea of the bias (the builder's prior).
TEST(WindowOptimizer, RecoversTheGyroBiasWithinTheIterationBudget) {
  for (double var_gyro : {WindowOptions{}.var_gyro, 1e-4}) {
    SyntheticWindow s;
    s.perturb();
    s.w.bias_prior_sigma = {100.0, 100.0};
    WindowOptions o;
    o.var_gyro = var_gyro;
    const auto worst = [&](const WindowOptions& opt, int* iterations) {
      const WindowResult r = WindowOptimizer(s.rig, s.constraint, opt).process(s.w);
      EXPECT_TRUE(r.ok) << r.why;
      *iterations = r.iterations;
      double e = 0;
      for (int b = 0; b < 2; ++b) e = std::max(e, (r.bias[8][b] - s.bias_true[b]).norm() / kDeg);
      return e;
    };
    int iterations = 0, ceres_iterations = 0;
    const double e = worst(o, &iterations);
    WindowOptions ceres_default = o;
    ceres_default.initial_trust_region_radius = 1e4;
    const double e_ceres = worst(ceres_default, &ceres_iterations);
    std::printf(
        "var_gyro %g rad^2: bias off by %.5f deg/s after %d iterations (first trust "
        "region 1e4: %.5f deg/s after %d)\n",
        var_gyro, e, iterations, e_ceres, ceres_iterations);
    EXPECT_LT(e, 0.005);
    EXPECT_LT(iterations, o.max_iterations);
  }
}

// The adaptive weights' input: the robust variance of each type's residuals at the solution,
// in Table II's units. Pixels with σ = 0.5 px noise give 0.25 px² (less what the landmarks
// absorb); the exact IMU terms give next to nothing.
TEST(WindowOptimizer, ReportsEachTypesRobustVariance) {
  for (double sigma : {0.25, 0.5, 1.0}) {
    SyntheticWindow s(sigma);
    s.w.bias_prior = s.bias_true;
    WindowOptions o;
    o.var_gyro = 1e-6;
    o.max_iterations = 50;
    const WindowResult r = WindowOptimizer(s.rig, s.constraint, o).process(s.w);
    ASSERT_TRUE(r.ok) << r.why;
    const double v = r.cost[int(ResidualType::kReprojection)].variance;
    std::printf("pixel noise %.2f px: reprojection robust variance %.4f px^2 (sigma %.3f px)\n",
                sigma, v, std::sqrt(v));
    EXPECT_GT(std::sqrt(v), 0.7 * sigma);
    EXPECT_LT(std::sqrt(v), 1.1 * sigma);
    EXPECT_LT(r.cost[int(ResidualType::kGyro)].variance, 1e-6);
  }
}

// The studies' inputs (trocar study residuals | gamma): per type, the moments of r in Table
// II's units and the cost with β taken out. Without a loss that cost is the Ceres cost over
// β²; every component is counted once (pivot 2, the others 3, reprojection 2 per block).
TEST(WindowOptimizer, ReportsEachTypesMomentsAndItsCostWithoutBeta) {
  for (double gamma : {0.25, 0.7}) {
    SyntheticWindow s(0.5);
    s.perturb();
    WindowOptions o;
    o.gamma = gamma;
    o.keep_residuals = true;
    const WindowResult r = WindowOptimizer(s.rig, s.constraint, o).process(s.w);
    ASSERT_TRUE(r.ok) << r.why;
    const WindowTypeCost& g = r.cost[int(ResidualType::kGyro)];
    EXPECT_NEAR(g.normalised_before, g.before / (gamma * gamma), 1e-9 * g.before);
    EXPECT_NEAR(g.normalised_after, g.after / (gamma * gamma), 1e-9 * g.before);
    const WindowTypeCost& p = r.cost[int(ResidualType::kPivot)];
    EXPECT_NEAR(p.normalised_before, p.before, 1e-12 + 1e-9 * p.before);
    EXPECT_EQ(p.moments_before.n, 2.0 * p.count);
    EXPECT_EQ(g.moments_after.n, 3.0 * g.count);
    const WindowTypeCost& v = r.cost[int(ResidualType::kReprojection)];
    EXPECT_EQ(v.moments_before.n, 2.0 * v.count);
    ASSERT_EQ(v.samples_after.size(), static_cast<size_t>(v.moments_after.n));
    double sum = 0, sq = 0;
    for (float x : v.samples_after) sum += x, sq += double(x) * x;
    const double n = static_cast<double>(v.samples_after.size());
    EXPECT_NEAR(v.moments_after.mean(), sum / n, 1e-6);
    EXPECT_NEAR(v.moments_after.variance(), sq / n - (sum / n) * (sum / n), 1e-5);
    // The perturbed input fits worse than the solution, in pixels as in cost.
    EXPECT_GT(v.moments_before.variance(), v.moments_after.variance());
    EXPECT_LT(v.normalised_after, v.normalised_before);
    EXPECT_GT(std::sqrt(v.moments_after.variance()), 0.3);  // the 0.5 px noise, less the fit
    EXPECT_LT(std::sqrt(v.moments_after.variance()), 0.6);
  }
  WindowOptions off;
  off.keep_residuals = false;
  SyntheticWindow s;
  const WindowResult r = WindowOptimizer(s.rig, s.constraint, off).process(s.w);
  EXPECT_TRUE(r.cost[int(ResidualType::kReprojection)].samples_after.empty());
}

TEST(WindowOptimizer, BadInputsAreSkippedAndCounted) {
  SyntheticWindow s;
  s.w.observations[5].u.x() = NAN;
  s.w.observations[6].landmark = 100000;
  s.w.keyframes[4].imu[0].m_c.y() = NAN;
  const WindowResult r = WindowOptimizer(s.rig, s.constraint, WindowOptions{}).process(s.w);
  EXPECT_TRUE(r.ok) << r.why;
  EXPECT_EQ(r.skipped, 3);
  Window tiny;
  tiny.keyframes.resize(1);
  const WindowResult t = WindowOptimizer(s.rig, s.constraint, WindowOptions{}).process(tiny);
  EXPECT_FALSE(t.ok);
  EXPECT_EQ(t.why, "too few keyframes");
}

// An instrument's motor near keyframe 5: its field is 30 % stronger and tilted; gated out.
TEST(WindowOptimizer, DisturbedFieldIsDropped) {
  SyntheticWindow s;
  for (WindowImuMean& m : s.w.keyframes[5].imu)
    m.m_c = 1.3 * (SO3d::exp(Eigen::Vector3d(0.3, 0, 0)) * m.m_c);
  const WindowResult r = WindowOptimizer(s.rig, s.constraint, WindowOptions{}).process(s.w);
  EXPECT_EQ(r.gated_field, 2);
  EXPECT_EQ(r.cost[int(ResidualType::kField)].count, 16);
}

}  // namespace
// `trocar replay --variant full` is deterministic only if a window's solution does not depend
// on where the heap put the problem's arrays (Ceres orders a group's blocks by address): the
// same window solved with the heap moved in between gives the same bits.
TEST(WindowOptimizer, SolvesAWindowToTheSameBitsWhereverTheHeapPutsIt) {
  SyntheticWindow s(0.5);
  s.perturb();
  const WindowResult first = WindowOptimizer(s.rig, s.constraint, WindowOptions{}).process(s.w);
  ASSERT_TRUE(first.ok) << first.why;
  for (int rep = 1; rep < 4; ++rep) {
    const std::vector<double> moved(static_cast<size_t>(rep * 1237 + 3), 1.0);
    const WindowResult r = WindowOptimizer(s.rig, s.constraint, WindowOptions{}).process(s.w);
    ASSERT_TRUE(r.ok) << r.why;
    for (size_t k = 0; k < r.T_c_w.size(); ++k) {
      EXPECT_EQ(r.T_c_w[k].translation(), first.T_c_w[k].translation()) << rep << " " << k;
      EXPECT_EQ(r.T_c_w[k].so3().matrix(), first.T_c_w[k].so3().matrix());
    }
    for (size_t b = 0; b < r.bias.back().size(); ++b)
      EXPECT_EQ(r.bias.back()[b], first.bias.back()[b]);
    EXPECT_EQ(r.cost[int(ResidualType::kReprojection)].after,
              first.cost[int(ResidualType::kReprojection)].after);
    EXPECT_GT(moved.size(), 0u);
  }
}

}  // namespace trocar
