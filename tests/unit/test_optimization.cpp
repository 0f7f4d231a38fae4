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
#include "core/optimization/reprojection_residual.h"
#include "core/optimization/window_optimizer.h"

namespace trocar {
namespace {

constexpr double kDeg = M_PI / 180.0;

StereoRig testRig() {
  StereoRig rig;
  rig.cam0 = PinholeRadtan::fromHorizontalFov(1920, 1080, 75 * kDeg);
  rig.cam0.k1 = -0.12;
  rig.cam0.k2 = 0.03;
  rig.cam0.p1 = 1e-4;
  rig.cam0.finalize();
  rig.cam1 = rig.cam0;
  rig.T_c0_c1 = SE3d(SO3d::exp(Eigen::Vector3d(0.002, -0.01, 0.001)), Eigen::Vector3d(0.005, 0, 0));
  return rig;
}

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
        if (mf) mf->Plus(x0.data(), d.data(), x.data());
        else for (int k = 0; k < n; ++k) x[k] = x0[k] + d[k];
        std::copy(x.begin(), x.end(), params[b]);
        ASSERT_TRUE(cost->Evaluate(params.data(), sign > 0 ? rp.data() : rm.data(), nullptr)) << what;
      }
      std::copy(x0.begin(), x0.end(), params[b]);
      numeric.col(j) = (rp - rm) / (2 * h);
    }
    const double scale = std::max(1.0, analytic.cwiseAbs().maxCoeff());
    EXPECT_LT((analytic - numeric).cwiseAbs().maxCoeff(), 1e-6 * scale)
        << what << ", block " << b << ":\n" << analytic << "\nnumeric:\n" << numeric;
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
  const Eigen::VectorXd delta = (Eigen::VectorXd(6) << 0.01, -0.02, 0.03, 1e-3, 2e-3, -1e-3).finished();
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
  expectJacobiansMatch(new ceres::AutoDiffCostFunction<GyroResidual, 3, 7, 7, 3>(new GyroResidual{
                           pre.dR(), pre.J_bias(), pre.bias0(), 3.0}),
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
  expectJacobiansMatch(new ceres::AutoDiffCostFunction<BiasWalkResidual, 3, 3, 3>(
                           new BiasWalkResidual{100.0}),
                       {nullptr, nullptr}, {b, b2}, "bias walk");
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

// A window with exact ground truth: 10 keyframes 0.2 s apart pivoting about the trocar, the
// first one fixed (an older anchor), landmarks anchored in keyframes 0, 3 and 6, two boards with
// a gyro bias the calibration does not know, gravity and field exact.
struct SyntheticWindow {
  StereoRig rig = testRig();
  TrocarConstraint constraint = TrocarConstraint::zeroDegree(Eigen::Vector3d(0.0025, 0, 0));
  std::vector<SE3d> truth;
  std::vector<Eigen::Vector3d> x_true;
  std::vector<SO3d> R_c_i = {SO3d::exp(Eigen::Vector3d(0.1, 0.2, -0.3)),
                             SO3d::exp(Eigen::Vector3d(-1.2, 0.4, 0.2))};
  std::vector<Eigen::Vector3d> bias_true = {Eigen::Vector3d(0.3, -0.3, 0.2) * kDeg,
                                            Eigen::Vector3d(-0.2, 0.1, 0.25) * kDeg};
  Window w;

  explicit SyntheticWindow(double pixel_noise = 0.3, unsigned seed = 7) {
    std::mt19937 rng(seed);
    std::normal_distribution<double> px(0, pixel_noise);
    const int n = 10;
    for (int k = 0; k < n; ++k) {
      const double a = 0.02 * k;
      truth.push_back(constraint.pose(
          SO3d::exp(Eigen::Vector3d(2.6 + 0.5 * a, 0.2 - a, 0.1 + 0.7 * a)), 0.08 + 0.0005 * k));
      WindowKeyframe kf;
      kf.t_ns = int64_t(k) * 200'000'000;
      kf.T_c_w = truth[k];
      kf.fixed = k == 0;
      for (int b = 0; b < 2; ++b) {
        WindowImuMean m;
        m.board = b;
        m.has_gravity = m.has_field = true;
        m.g_c = truth[k].so3() * w.g_w;
        m.m_c = truth[k].so3() * w.m_w;
        kf.imu.push_back(m);
      }
      w.keyframes.push_back(kf);
    }
    addLandmarks(rng, px);
    addGyro();
    w.bias_prior = {Eigen::Vector3d::Zero(), Eigen::Vector3d::Zero()};
    w.bias_prior_sigma = {0.01, 0.01};
  }

  void addLandmarks(std::mt19937& rng, std::normal_distribution<double>& px) {
    std::uniform_real_distribution<double> xy(-0.03, 0.03), z(0.05, 0.09);
    for (int anchor : {0, 3, 6}) {
      for (int i = 0; i < 60; ++i) {
        const Eigen::Vector3d x(xy(rng), xy(rng), z(rng));  // in the anchor's c0
        const Eigen::Vector3d p_w = truth[anchor].inverse() * x;
        const int id = static_cast<int>(w.landmarks.size());
        bool seen = false;
        for (int k = 0; k < static_cast<int>(truth.size()); ++k)
          for (int eye = 0; eye < 2; ++eye) {
            const SE3d T_e_c0 = eye ? rig.T_c0_c1.inverse() : SE3d();
            Eigen::Vector2d u;
            const PinholeRadtan& cam = eye ? rig.cam1 : rig.cam0;
            if (!cam.project(Eigen::Vector3d(T_e_c0 * (truth[k] * p_w)), &u) || !cam.inImage(u))
              continue;
            w.observations.push_back({k, id, eye, u + Eigen::Vector2d(px(rng), px(rng))});
            seen = true;
          }
        if (!seen) continue;
        w.landmarks.push_back({anchor, x});
        x_true.push_back(x);
      }
    }
  }

  // Rate constant in c0 over each interval, sampled at 200 Hz, plus the unknown bias.
  void addGyro() {
    for (int k = 0; k + 1 < static_cast<int>(truth.size()); ++k) {
      const double dt = 0.2;
      const Eigen::Vector3d w_c = ominus(truth[k].so3().inverse(), truth[k + 1].so3().inverse()) / dt;
      for (int b = 0; b < 2; ++b) {
        GyroPreintegration p(R_c_i[b], Eigen::Vector3d::Zero(), 1.2e-4);
        for (int s = 0; s < 40; ++s) p.add(R_c_i[b].inverse() * w_c + bias_true[b], dt / 40);
        w.gyro.push_back({k, b, p});
      }
    }
  }
};

double rotationErrorDeg(const SE3d& a, const SE3d& b) { return ominus(a.so3(), b.so3()).norm() / kDeg; }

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

TEST(WindowOptimizer, RecoversPerturbedPosesLandmarksAndTheGyroBias) {
  SyntheticWindow s;
  std::mt19937 rng(3);
  std::normal_distribution<double> n(0, 1);
  auto noise = [&](double sd) -> Eigen::Vector3d { return Eigen::Vector3d(n(rng), n(rng), n(rng)) * sd; };
  for (size_t k = 1; k < s.w.keyframes.size(); ++k) {
    SE3d& T = s.w.keyframes[k].T_c_w;
    T = SE3d(SO3d::exp(noise(0.3 * kDeg)) * T.so3(), T.translation() + noise(0.001));
  }
  for (WindowLandmark& l : s.w.landmarks)
    if (l.anchor != 0) l.x_c += noise(0.0003);
  WindowOptions o;
  o.max_iterations = 100;
  // Table II's gyro variance (0.0051 rad², real data: σ ≈ 4°, mostly tracking error) makes a
  // 0.3 °/s bias (0.06° per 0.2 s) invisible; this gyro is exact up to its bias, so say so.
  o.var_gyro = 1e-6;
  // No idea of the bias. With the paper's α (1/N on reprojection) vision weighs little against
  // any whitened term: a prior of even 3 °/s held the estimate 10 % short of the truth.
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
  for (WindowImuMean& m : s.w.keyframes[5].imu) m.m_c = 1.3 * (SO3d::exp(Eigen::Vector3d(0.3, 0, 0)) * m.m_c);
  const WindowResult r = WindowOptimizer(s.rig, s.constraint, WindowOptions{}).process(s.w);
  EXPECT_EQ(r.gated_field, 2);
  EXPECT_EQ(r.cost[int(ResidualType::kField)].count, 16);
}

}  // namespace
}  // namespace trocar
