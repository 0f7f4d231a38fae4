// The odometry's stages on their own: gyro integration against the exact trajectory, the
// trocar from shaft lines, and the pose refinement with its priors.
#include <gtest/gtest.h>

#include <random>

#include "core/odometry/gyro_integrator.h"
#include "core/odometry/ir_alignment.h"
#include "core/odometry/known_rotation_pnp.h"
#include "core/odometry/pose_refiner.h"
#include "core/odometry/rate_pieces.h"
#include "core/odometry/trocar_estimator.h"
#include "core/sim/export.h"
#include "core/sim/simulator.h"

using namespace trocar;

namespace {
std::vector<ImuCalibration> imusOf(const Simulator& sim) { return calibrationOf(sim).imus; }
}  // namespace

TEST(GyroIntegrator, MatchesTheExactRelativeRotationBetweenFrames) {
  for (const char* name : {"sweep", "fast-lateral"}) {
    Simulator sim(loadScenario(
        name, {"duration_s=6", "camera.width=64", "camera.height=48", "scene.texture_size=64"}));
    GyroIntegrator g(imusOf(sim));
    std::vector<ImuCalibration> no_offset = imusOf(sim);
    for (auto& c : no_offset) c.time_offset_ns = 0;
    GyroIntegrator wrong(no_offset);
    SimEvent e;
    while (sim.next(e))
      if (e.kind == SimEvent::Kind::kImu) g.add(e.imu), wrong.add(e.imu);
    double se = 0, se_wrong = 0, sig = 0;
    int n = 0;
    for (int64_t k = 10; k + 1 < sim.frameCount() - 20; ++k) {
      const int64_t t1 = sim.frameTime(k), t2 = sim.frameTime(k + 1);
      SO3d dR, dRw;
      ASSERT_TRUE(g.integrate(t1, t2, &dR));
      const SO3d truth = sim.T_w_c(t1).so3().inverse() * sim.T_w_c(t2).so3();
      se += ominus(truth, dR).squaredNorm();
      sig += truth.log().squaredNorm();
      if (wrong.integrate(t1, t2, &dRw)) se_wrong += ominus(truth, dRw).squaredNorm();
      ++n;
    }
    const double rms = std::sqrt(se / n), rms_wrong = std::sqrt(se_wrong / n);
    // Gyro noise over 1/60 s: 1.2e-4 · sqrt(1/60) / sqrt(2 boards) ≈ 1e-5 rad per axis.
    EXPECT_LT(rms, 4e-5) << name << " signal " << std::sqrt(sig / n);
    EXPECT_GT(rms_wrong, 2 * rms) << name;  // the 166 ms offset matters
  }
  GyroIntegrator empty({});
  SO3d R;
  EXPECT_FALSE(empty.integrate(0, 10, &R));
}

TEST(GyroIntegrator, RejectsGapsAndBadSamples) {
  ImuCalibration c;
  GyroIntegrator g({c});
  for (int k = 0; k < 100; ++k) {
    ImuSample s;
    s.t_ns = k * 5'000'000 + (k >= 50 ? 200'000'000 : 0);  // a 200 ms gap after sample 49
    s.gyro_i = Eigen::Vector3d(0, 0, 1);
    g.add(s);
  }
  ImuSample bad;
  bad.t_ns = 900'000'000;
  bad.gyro_i = Eigen::Vector3d(NAN, 0, 0);
  g.add(bad);
  EXPECT_EQ(g.dropped(), 1);
  SO3d R;
  ASSERT_TRUE(g.integrate(10'000'000, 110'000'000, &R));
  EXPECT_NEAR(R.log().z(), 0.1, 1e-12);                     // 1 rad/s for 100 ms
  EXPECT_FALSE(g.integrate(200'000'000, 500'000'000, &R));  // across the gap
}

// A rate that ramps (a swing speeding up) integrates exactly over intervals that start and end
// between samples: the rate is linear between samples. Held from each sample to the next it
// is half a sample period late: 7.6e-4 rad over this frame at 20 rad/s^2.
TEST(GyroIntegrator, ARampOfRateIntegratesExactlyBetweenSamples) {
  ImuCalibration c;
  GyroIntegrator g({c});
  const double a = 0.5, b = 20.0;         // rad/s, rad/s^2 about z
  constexpr int64_t kPeriod = 4'545'454;  // 220 Hz
  for (int k = 0; k < 100; ++k) {
    ImuSample s;
    s.t_ns = k * kPeriod;
    s.gyro_i = Eigen::Vector3d(0, 0, a + b * s.t_ns * 1e-9);
    g.add(s);
  }
  auto exact = [&](double t1, double t2) { return a * (t2 - t1) + 0.5 * b * (t2 * t2 - t1 * t1); };
  for (const auto& [t1, t2] : {std::pair<int64_t, int64_t>{10'000'000, 26'666'667},
                               {101'000'000, 117'666'667},
                               {kPeriod * 7, kPeriod * 9 + 1}}) {
    SO3d R;
    ASSERT_TRUE(g.integrate(t1, t2, &R));
    EXPECT_NEAR(R.log().z(), exact(t1 * 1e-9, t2 * 1e-9), 1e-12) << t1 << ".." << t2;
    EXPECT_NEAR(R.log().head<2>().norm(), 0, 1e-15);
  }
}

// The pieces themselves: they tile [t1, t2], and past the last sample the rate is held.
TEST(RatePieces, TileTheIntervalAndHoldTheLastRate) {
  struct S {
    int64_t t;
    Eigen::Vector3d w;
  };
  const std::vector<S> q = {{0, {0, 0, 1}}, {10, {0, 0, 3}}, {20, {0, 0, 5}}};
  auto rate = [](const S& s) { return s.w; };
  double sum_dt = 0, angle = 0;
  ASSERT_TRUE(forEachRatePiece(q, 5, 30, 10, 100, rate, [&](const Eigen::Vector3d& w, double dt) {
    sum_dt += dt, angle += w.z() * dt;
  }));
  EXPECT_NEAR(sum_dt, 25e-9, 1e-21);
  // 5..10: mean of the line from 2 to 3 = 2.5; 10..20: 4; 20..30: held at 5.
  EXPECT_NEAR(angle, (2.5 * 5 + 4 * 10 + 5 * 10) * 1e-9, 1e-21);
  EXPECT_FALSE(forEachRatePiece(q, 5, 31, 10, 100, rate, [](const Eigen::Vector3d&, double) {}));
  EXPECT_FALSE(forEachRatePiece(q, -1, 10, 10, 100, rate, [](const Eigen::Vector3d&, double) {}));
  EXPECT_FALSE(forEachRatePiece(q, 5, 15, 10, 9, rate, [](const Eigen::Vector3d&, double) {}));
}

namespace {
// Scope poses pivoting about a trocar at p_true: random tilts of `spread` rad, any roll.
struct PivotingScope {
  explicit PivotingScope(uint64_t seed) : rng(seed) {}
  SO3d tilt(double spread) {
    return SO3d::exp(Eigen::Vector3d(n(rng) * spread, n(rng) * spread, n(rng)));
  }
  const TrocarConstraint shaft = TrocarConstraint::zeroDegree(Eigen::Vector3d(0.00225, 0, 0));
  const Eigen::Vector3d p_true = Eigen::Vector3d(0.01, -0.02, 0.005);
  std::mt19937_64 rng;
  std::normal_distribution<double> n{0, 1};
};
}  // namespace

TEST(TrocarEstimator, IntersectsShaftLinesAndNoticesAMove) {
  PivotingScope scope(4);
  const TrocarConstraint& shaft = scope.shaft;
  TrocarEstimator est(shaft);
  std::mt19937_64& rng = scope.rng;
  std::normal_distribution<double>& n = scope.n;
  const Eigen::Vector3d p_true = scope.p_true;
  auto pose = [&](double spread, double noise) {
    const SO3d R = scope.tilt(spread);
    SE3d T_c_t = shaft.pose(R, 0.06 + 0.02 * std::abs(n(rng)));
    SE3d T_w_c = SE3d(SO3d(), p_true) * T_c_t.inverse();
    T_w_c.translation() += noise * Eigen::Vector3d(n(rng), n(rng), n(rng));
    return T_w_c;
  };
  // Nearly parallel lines: not trusted however many.
  for (int k = 0; k < 30; ++k) est.add(pose(0.01, 0.0));
  EXPECT_FALSE(est.trusted());
  for (int k = 0; k < 40; ++k) est.add(pose(0.3, 0.0005));
  ASSERT_TRUE(est.trusted());
  EXPECT_LT((est.p_w_trocar() - p_true).norm(), 0.001);
  // The covariance describes the error (within a factor).
  EXPECT_LT(std::sqrt(est.covariance().trace()), 0.003);
  EXPECT_GT(std::sqrt(est.covariance().trace()), 1e-5);
  // The scope goes through another port 3 cm away: the estimator starts over and converges.
  const Eigen::Vector3d moved = p_true + Eigen::Vector3d(0.03, 0, 0);
  for (int k = 0; k < 40; ++k) {
    const SO3d R = scope.tilt(0.3);
    est.add(SE3d(SO3d(), moved) * shaft.pose(R, 0.07).inverse());
  }
  EXPECT_EQ(est.restarts(), 1) << est.lines() << " rms " << est.rms();
  EXPECT_TRUE(est.trusted()) << est.lines() << " rms " << est.rms();
  EXPECT_LT((est.p_w_trocar() - moved).norm(), 0.001);
}

// A world move (a window's correction, the IR alignment) carries the lines with it: the
// estimate moves by the same map, and new lines from the moved world agree with the old ones.
TEST(TrocarEstimator, MovesWithTheWorld) {
  PivotingScope scope(9);
  TrocarEstimator est(scope.shaft);
  const Eigen::Vector3d p_true = scope.p_true;
  auto pose = [&] {
    return SE3d(SO3d(), p_true) * scope.shaft.pose(scope.tilt(0.3), 0.07).inverse();
  };
  std::vector<SE3d> poses;
  for (int k = 0; k < 30; ++k) poses.push_back(pose()), est.add(poses.back());
  ASSERT_TRUE(est.trusted());
  const SE3d D(SO3d::exp(Eigen::Vector3d(0.01, -0.02, 0.03)), Eigen::Vector3d(0.002, 0, -0.001));
  const Eigen::Matrix3d cov = est.covariance();
  est.transform(D);
  EXPECT_LT((est.p_w_trocar() - D * p_true).norm(), 1e-9);
  const Eigen::Matrix3d R = D.so3().matrix();
  EXPECT_LT((est.covariance() - R * cov * R.transpose()).norm(), 1e-15);
  for (int k = 0; k < 10; ++k) est.add(D * pose());
  EXPECT_EQ(est.restarts(), 0);
  EXPECT_LT((est.p_w_trocar() - D * p_true).norm(), 1e-9);
}

TEST(PoseRefiner, ConvergesRejectsOutliersAndHonoursTheConstraint) {
  StereoRig rig;
  rig.cam0 = PinholeRadtan::fromHorizontalFov(640, 360, 75 * M_PI / 180);
  rig.cam0.k1 = -0.28, rig.cam0.k2 = 0.09;
  rig.cam0.finalize();
  rig.cam1 = rig.cam0;
  rig.T_c0_c1 = SE3d(SO3d(), Eigen::Vector3d(0.0045, 0, 0));
  const TrocarConstraint cs = TrocarConstraint::zeroDegree(Eigen::Vector3d(0.00225, 0, 0));
  std::mt19937_64 rng(2);
  std::normal_distribution<double> n(0, 1);
  std::uniform_real_distribution<double> u(-1, 1);
  const SE3d T_true = cs.pose(SO3d::exp(Eigen::Vector3d(2.5, 0.3, -0.2)), 0.08);
  std::vector<Observation> obs;
  for (int k = 0; k < 150; ++k) {
    const Eigen::Vector3d p_c(u(rng) * 0.06, u(rng) * 0.04, 0.06 + 0.08 * (u(rng) + 1) / 2);
    const Eigen::Vector3d p_w = T_true.inverse() * p_c;
    for (int cam = 0; cam < 2; ++cam) {
      Eigen::Vector2d px;
      const Eigen::Vector3d pk = cam == 0 ? p_c : rig.T_c0_c1.inverse() * p_c;
      if (!(cam == 0 ? rig.cam0 : rig.cam1).project(pk, &px, nullptr)) continue;
      px += 0.3 * Eigen::Vector2d(n(rng), n(rng));
      if (k % 10 == 0) px += Eigen::Vector2d(25, -14);  // 10% outliers (an instrument)
      obs.push_back({p_w, px, cam});
    }
  }
  PoseRefiner refiner(rig);
  SE3d T =
      SE3d::exp(
          (Eigen::Matrix<double, 6, 1>() << 0.02, -0.01, 0.015, 0.003, -0.002, 0.004).finished()) *
      T_true;
  std::vector<uint8_t> inl;
  const double rms_free = refiner.refine(obs, nullptr, Eigen::Vector3d::Zero(), nullptr, &T, &inl);
  EXPECT_LT(ominus(T, T_true).tail<3>().norm(), 0.0005);
  EXPECT_LT(ominus(T, T_true).head<3>().norm(), 0.002);
  int outliers_flagged = 0;
  for (size_t j = 0; j < obs.size(); ++j) outliers_flagged += !inl[j];
  EXPECT_GE(outliers_flagged, 20);
  EXPECT_GT(rms_free, 1.0);  // the outliers are in the RMS
  // With the constraint as a prior the pose lies on the shaft line.
  SE3d Tc = T;
  Tc.translation() += Eigen::Vector3d(0.002, 0, 0);
  refiner.refine(obs, &cs, Eigen::Vector3d::Zero(), nullptr, &Tc, &inl);
  EXPECT_LT(cs.pivotResidual(Tc).norm(), 0.0002);
  EXPECT_LT((Tc.translation() - T_true.translation()).norm(), 0.0005);
}

TEST(KnownRotationPnp, RecoversTheTranslationDespiteOutliers) {
  std::mt19937 rng(7);
  std::uniform_real_distribution<double> xy(-0.05, 0.05), z(0.04, 0.2), px(-0.3, 0.3);
  std::normal_distribution<double> noise(0, 0.5 / 1000);  // 0.5 px at f = 1000 px
  const SE3d T_c_w(SO3d::exp(Eigen::Vector3d(0.3, -0.2, 0.1)), Eigen::Vector3d(0.01, -0.02, 0.09));
  for (const bool noisy : {false, true}) {
    std::vector<Eigen::Vector3d> p_w;
    std::vector<Eigen::Vector2d> x_n;
    std::vector<uint8_t> outlier;
    for (int j = 0; j < 150; ++j) {
      const Eigen::Vector3d p_c(xy(rng), xy(rng), z(rng));
      p_w.push_back(T_c_w.inverse() * p_c);
      Eigen::Vector2d x = p_c.head<2>() / p_c.z();
      const bool bad = j % 5 < 2;  // 40% outliers: anywhere in the view
      if (bad) x = Eigen::Vector2d(px(rng), px(rng));
      if (noisy) x += Eigen::Vector2d(noise(rng), noise(rng));
      x_n.push_back(x);
      outlier.push_back(bad);
    }
    KnownRotationPnp pnp({.iterations = 40, .threshold = 2.5e-3, .min_depth = 1e-3});
    SE3d T;
    std::vector<uint8_t> in;
    const int n = pnp.solve(p_w, x_n, T_c_w.so3(), &T, &in);
    int wrong = 0;
    for (size_t j = 0; j < in.size(); ++j) wrong += in[j] && outlier[j];
    const double err = (T.translation() - T_c_w.translation()).norm();
    std::printf("known-rotation PnP (%s): %d inliers, %d outliers accepted, |dt| %.2e m\n",
                noisy ? "0.5 px noise" : "exact", n, wrong, err);
    EXPECT_LE(wrong, 1);  // an outlier may land by chance within the threshold
    EXPECT_GE(n, noisy ? 85 : 90);
    EXPECT_LT(err, noisy ? 2e-4 : 1e-9);
    // The rotation is the given one, untouched.
    EXPECT_LT((T.so3() * T_c_w.so3().inverse()).log().norm(), 1e-12);
  }
}

TEST(KnownRotationPnp, RefusesTooFewMatchesAndPointsBehindTheCamera) {
  KnownRotationPnp pnp;
  SE3d T;
  std::vector<uint8_t> in;
  EXPECT_EQ(pnp.solve({Eigen::Vector3d(0, 0, 1)}, {Eigen::Vector2d(0, 0)}, SO3d(), &T, &in), 0);
  // Two points whose only consistent translation puts them behind the camera.
  const std::vector<Eigen::Vector3d> p{{0.01, 0, -0.1}, {-0.01, 0, -0.1}};
  const std::vector<Eigen::Vector2d> x{{-0.1, 0}, {0.1, 0}};
  EXPECT_EQ(pnp.solve(p, x, SO3d(), &T, &in), 0);
}

TEST(GyroIntegrator, ExtrapolatesOnlyAsFarAsAllowed) {
  ImuCalibration c;
  GyroIntegrator g({c});
  const Eigen::Vector3d w(0, 0, 1.0);  // rad/s about z
  for (int k = 0; k <= 10; ++k) g.add({k * 4'000'000, 0, w, Eigen::Vector3d(0, 0, 9.81)});
  SO3d dR;
  EXPECT_FALSE(g.integrate(0, 43'000'000, &dR));  // 3 ms past the last sample at 40 ms
  g.setMaxExtrapolation(5'000'000);
  ASSERT_TRUE(g.integrate(0, 43'000'000, &dR));
  EXPECT_NEAR(dR.log().z(), 0.043, 1e-12);  // the last rate held to 43 ms
  EXPECT_FALSE(g.integrate(0, 46'000'000, &dR));
}

// Two boards; one goes quiet (its link stalled or dropped): frames are not held back for it,
// the other board carries the rotation, and the quiet one counts again once it catches up.
TEST(GyroIntegrator, CarriesOnWithTheBoardsThatDeliver) {
  ImuCalibration c;
  GyroIntegrator g({c, c});
  const Eigen::Vector3d w(0, 0, 1.0), f(0, 0, 9.81);
  for (int k = 0; k <= 10; ++k) g.add({k * 5'000'000, 0, w, f});
  EXPECT_EQ(g.coveredUntil(), 50'000'000) << "board 1 has never delivered: not waited for";
  for (int k = 0; k <= 10; ++k) g.add({k * 5'000'000, 1, w, f});
  for (int k = 11; k <= 40; ++k) g.add({k * 5'000'000, 0, w, f});  // board 1 stalls at 50 ms
  EXPECT_EQ(g.coveredUntil(), 200'000'000);
  SO3d dR;
  ASSERT_TRUE(g.integrate(100'000'000, 200'000'000, &dR));  // from board 0 alone
  EXPECT_NEAR(dR.log().z(), 0.1, 1e-12);
  // Within the lag, a board is waited for: the slower one bounds what is covered.
  for (int k = 11; k <= 35; ++k) g.add({k * 5'000'000, 1, w, f});
  EXPECT_EQ(g.coveredUntil(), 175'000'000);
  g.setBoardLag(10'000'000);
  EXPECT_EQ(g.coveredUntil(), 200'000'000);
}

// IrAlignment: pairs of an IR pose (0.25 mm, 0.03 deg noise, the simulator's tracker) and the
// odometry's pose in a world moved by a known D, at 20 Hz while the scope sweeps.
namespace {
struct IrTrial {
  SE3d D;
  IrAlignment fit;
  std::vector<SE3d> truth, odo;
};
// `lift_m(tau)`: how far the odometry's world has moved along z since the first pair (tissue).
template <class Lift>
IrTrial irTrial(std::mt19937* rng, double seconds, Lift&& lift_m) {
  std::normal_distribution<double> n01;
  auto noise = [&](double s) {
    return Eigen::Vector3d(s * n01(*rng), s * n01(*rng), s * n01(*rng));
  };
  IrTrial r;
  r.D = SE3d(SO3d::exp(noise(0.01)), noise(0.003));
  for (double tau = 0; tau < seconds - 1e-9; tau += 0.05) {
    const SE3d T_w_c(SO3d::exp(Eigen::Vector3d(0.3 * tau, 0.1, 0.2 - 0.2 * tau)),
                     Eigen::Vector3d(0.05 + 0.01 * tau, -0.01, -0.06 + 0.004 * tau));
    const SE3d T_w_c_ir(SO3d::exp(noise(0.03 * M_PI / 180)) * T_w_c.so3(),
                        T_w_c.translation() + noise(0.00025));
    r.truth.push_back(T_w_c);
    r.odo.push_back(r.D.inverse() * SE3d(SO3d(), Eigen::Vector3d(0, 0, -lift_m(tau))) * T_w_c);
    r.fit.add(T_w_c_ir, r.odo.back());
  }
  return r;
}
double rmsCentreErrorMm(const IrTrial& r, const SE3d& D) {
  double se = 0;
  for (size_t i = 0; i < r.truth.size(); ++i)
    se += ((D * r.odo[i]).translation() - r.truth[i].translation()).squaredNorm();
  return 1e3 * std::sqrt(se / static_cast<double>(r.truth.size()));
}
}  // namespace

TEST(IrAlignment, AveragesTheTrackersNoiseAndABreathWhereverItStarted) {
  std::mt19937 rng(5);
  EXPECT_EQ(IrAlignment().solve().log().norm(), 0.0);
  // A still world: 20 pairs take the first pose's sqrt(3) 0.25 = 0.43 mm to 0.097 mm.
  double se = 0, se_rot = 0;
  const int kTrials = 500;
  for (int k = 0; k < kTrials; ++k) {
    const IrTrial still = irTrial(&rng, 1.0, [](double) { return 0.0; });
    const SE3d D = still.fit.solve();
    se += (D.translation() - still.D.translation()).squaredNorm();
    se_rot += ominus(D.so3(), still.D.so3()).squaredNorm();
  }
  const double mm = 1e3 * std::sqrt(se / kTrials), deg = std::sqrt(se_rot / kTrials) * 180 / M_PI;
  EXPECT_LT(mm, 0.12);
  EXPECT_LT(deg, 0.015);
  // A 4 mm breath at 0.25 Hz aligned over one breath: the same error at every phase of the
  // start (the tissue's lift about its mean height, 4/sqrt(2) = 2.83 mm RMS). Aligned on the
  // first pair, the error depends on the phase: 2.83 mm starting at the mean, 4.9 at a peak.
  for (double phase : {0.0, M_PI / 2, M_PI, 3 * M_PI / 2}) {
    auto lift = [phase](double tau) {
      return 0.004 * (std::sin(2 * M_PI * 0.25 * tau + phase) - std::sin(phase));
    };
    const IrTrial breath = irTrial(&rng, 4.0, lift);
    const double aligned = rmsCentreErrorMm(breath, breath.fit.solve());
    const double first = rmsCentreErrorMm(breath, breath.D);
    std::printf("breath from phase %.2f: %.2f mm aligned over it, %.2f on the first pose\n", phase,
                aligned, first);
    EXPECT_NEAR(aligned, 2.83, 0.05);
    if (std::abs(std::sin(phase)) > 0.5) {
      EXPECT_GT(first, 4.5);
    }
  }
}
