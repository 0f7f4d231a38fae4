// calibrate imu | mag: the sphere fits on readings with known errors, the rest finder on a
// series with known rests, and the whole tool on a simulated recording against the
// simulator's truth (the targets: b_a within 0.01 m/s², d_a within 0.1 %, b_g within
// 0.01 °/s, b_m within 0.5 µT).
#include <gtest/gtest.h>

#include <Eigen/Eigenvalues>
#include <cmath>
#include <filesystem>
#include <fstream>
#include <random>
#include <sstream>
#include <string>
#include <vector>

#include "core/calib/rest_intervals.h"
#include "core/calib/sphere_fit.h"
#include "core/io/calibration.h"
#include "core/sim/scenario.h"
#include "core/sim/simulator.h"
#include "core/util/error.h"
#include "tests/unit/run_command.h"

namespace trocar {
namespace {

constexpr double kPi = 3.14159265358979323846;

// Unit directions spread over the sphere (a Fibonacci lattice).
std::vector<Eigen::Vector3d> sphereDirections(int n) {
  std::vector<Eigen::Vector3d> u;
  for (int k = 0; k < n; ++k) {
    const double z = 1 - (2 * k + 1.0) / n, r = std::sqrt(1 - z * z), phi = k * 2.399963;
    u.emplace_back(r * std::cos(phi), r * std::sin(phi), z);
  }
  return u;
}

// Readings of the paper's model r = R u / d + b + noise.
std::vector<Eigen::Vector3d> readings(const std::vector<Eigen::Vector3d>& u, double R,
                                      const Eigen::Matrix3d& W, const Eigen::Vector3d& b,
                                      double sigma, uint64_t seed) {
  std::mt19937_64 rng(seed);
  std::normal_distribution<double> n(0, sigma);
  std::vector<Eigen::Vector3d> r;
  for (const Eigen::Vector3d& d : u)
    r.push_back(W.inverse() * (R * d) + b + Eigen::Vector3d(n(rng), n(rng), n(rng)));
  return r;
}

TEST(SphereFit, RecoversThePapersBiasAndScaleWithinItsOwnSigma) {
  const Eigen::Vector3d b(0.05, -0.03, 0.08);
  const double d = 1.01, sigma = 0.002;
  const auto r =
      readings(sphereDirections(200), 9.81, d * Eigen::Matrix3d::Identity(), b, sigma, 3);
  const SphereFitResult f = fitSphere(r, std::vector<double>(r.size(), sigma), 9.81, "test");
  for (int i = 0; i < 3; ++i) {
    EXPECT_GT(f.b_sigma(i), 1e-4);
    EXPECT_LT(std::abs(f.b(i) - b(i)), 4 * f.b_sigma(i)) << i;
  }
  EXPECT_LT(std::abs(f.d - d), 4 * f.d_sigma);
  EXPECT_NEAR(f.chi2_dof, 1.0, 0.35);  // the noise along the radius: σ² per point
  EXPECT_GT(f.spread, 0.3);
  // Exact readings: exact answers.
  const auto exact = readings(sphereDirections(12), 48.6, 0.97 * Eigen::Matrix3d::Identity(),
                              Eigen::Vector3d(4, -2.5, 1.5), 0, 1);
  const SphereFitResult e = fitSphere(exact, std::vector<double>(12, 0.4), 48.6, "test");
  EXPECT_LT((e.b - Eigen::Vector3d(4, -2.5, 1.5)).norm(), 1e-9);
  EXPECT_NEAR(e.d, 0.97, 1e-12);
}

TEST(SphereFit, RefusesReadingsThatCannotTellBiasFromScale) {
  // Gravity about one horizontal axis only (the scope rolled, never tipped): a great circle.
  std::vector<Eigen::Vector3d> ring;
  for (int k = 0; k < 12; ++k) ring.emplace_back(std::cos(k * kPi / 6), std::sin(k * kPi / 6), 0);
  const auto r =
      readings(ring, 9.81, Eigen::Matrix3d::Identity(), Eigen::Vector3d(0.1, 0, 0), 0.001, 2);
  try {
    fitSphere(r, std::vector<double>(r.size(), 0.001), 9.81, "board 0's accelerometer");
    FAIL() << "a ring of readings was fitted";
  } catch (const InputError& e) {
    EXPECT_NE(std::string(e.what()).find("board 0's accelerometer"), std::string::npos);
    EXPECT_NE(std::string(e.what()).find("too few directions"), std::string::npos) << e.what();
  }
  EXPECT_THROW(fitSphere(std::vector<Eigen::Vector3d>(4, Eigen::Vector3d::UnitX()),
                         std::vector<double>(4, 1.0), 1.0, "x"),
               InputError);
  EXPECT_THROW(fitSphere(r, std::vector<double>(3, 1.0), 1.0, "x"), InputError);
}

TEST(SphereFit, TheEllipsoidRecoversSoftIronTheSphereCannotFit) {
  // A soft-iron matrix of determinant 1, axes 0.9..1.1, turned off the sensor's axes.
  const Eigen::Matrix3d Q = Eigen::AngleAxisd(0.5, Eigen::Vector3d(1, 2, 3).normalized()).matrix();
  Eigen::Vector3d ax(0.9, 1.0, 1.1);
  ax /= std::cbrt(ax.prod());
  const Eigen::Matrix3d S = Q * ax.asDiagonal() * Q.transpose();
  const Eigen::Vector3d b(4, -2.5, 1.5);
  const double d = 0.97, sigma = 0.4;
  const auto r = readings(sphereDirections(600), 48.6, d * S, b, sigma, 4);
  const std::vector<double> s(r.size(), sigma);
  const SphereFitResult sphere = fitSphere(r, s, 48.6, "test");
  EXPECT_GT(sphere.chi2_dof, 20);  // the paper's model does not fit this board
  const SphereFitResult e = fitEllipsoid(r, s, 48.6, sphere);
  EXPECT_NEAR(e.chi2_dof, 1.0, 0.3);
  EXPECT_LT((e.b - b).norm(), 0.15);
  EXPECT_NEAR(e.d, d, 2e-3);
  EXPECT_LT((e.W / e.d - S).cwiseAbs().maxCoeff(), 3e-3);
  EXPECT_NEAR((e.W / e.d).determinant(), 1.0, 1e-9);
}

// Still for 2 s, turning for 1 s, five times; white noise as a BMI160's.
ImuSeries restsAndTurns(int rests) {
  ImuSeries s;
  std::mt19937_64 rng(7);
  std::normal_distribution<double> na(0, 0.027), ng(0, 0.0018);
  const double dt = 1 / 220.0;
  double angle = 0;
  for (int k = 0; k < static_cast<int>(rests * 3 / dt); ++k) {
    const double t = k * dt, phase = std::fmod(t, 3.0);
    const double rate = phase < 2.0 ? 0.0 : 1.5 * std::sin(kPi * (phase - 2.0));  // rad/s
    angle += rate * dt;
    s.t_ns.push_back(static_cast<int64_t>(t * 1e9));
    s.gyro.push_back(Eigen::Vector3d(rate, 0, 0) + Eigen::Vector3d(0.001, -0.002, 0.0005) +
                     Eigen::Vector3d(ng(rng), ng(rng), ng(rng)));
    s.accel.push_back(9.81 * Eigen::Vector3d(0, std::sin(angle), std::cos(angle)) +
                      Eigen::Vector3d(na(rng), na(rng), na(rng)));
  }
  return s;
}

TEST(Rests, FindsEachRestAndNoneWhileTurning) {
  const ImuSeries s = restsAndTurns(5);
  const std::vector<RestInterval> r = findRests(s);
  ASSERT_EQ(r.size(), 5u);
  for (size_t k = 0; k < r.size(); ++k) {
    const double t0 = r[k].t0_ns * 1e-9, t1 = r[k].t1_ns * 1e-9;
    EXPECT_GE(t0, 3.0 * k - 1e-9) << k;
    EXPECT_LE(t1, 3.0 * k + 2.0) << k;
    EXPECT_GT(t1 - t0, 1.2) << k;  // 2 s, less the window's half and the trims
    EXPECT_NEAR(r[k].accel.norm(), 9.81, 0.01);
    EXPECT_LT((r[k].gyro - Eigen::Vector3d(0.001, -0.002, 0.0005)).norm(), 4e-4);
  }
  ImuSeries bad = s;
  bad.t_ns[10] = bad.t_ns[9];
  EXPECT_THROW(findRests(bad), InputError);
  bad = s;
  bad.accel.pop_back();
  EXPECT_THROW(findRests(bad), InputError);
}

// The recording's truth: each board's errors averaged over the recording (they walk).
ImuIntrinsics meanTruth(const Simulator& sim, int b) {
  ImuIntrinsics m = sim.imuIntrinsicsAt(b, sim.frameTime(0));
  m.b_g.setZero(), m.b_a.setZero();
  const int n = 200;
  const int64_t t0 = sim.frameTime(0), t1 = sim.frameTime(sim.frameCount() - 1);
  for (int k = 0; k < n; ++k) {
    const ImuIntrinsics x = sim.imuIntrinsicsAt(b, t0 + (t1 - t0) * k / (n - 1));
    m.b_g += x.b_g / n, m.b_a += x.b_a / n;
  }
  return m;
}

CommandResult trocar(const std::string& args) {
  return runCommand(std::string(TROCAR_BIN_DIR) + "/trocar " + args);
}

const char* kSmall = " --resolution 320x180 --set camera.rate_hz=10 --seed 12";

TEST(CalibrateImu, MeetsTheTargetsOnASimulatedRecordingAndRefusesOneOrientation) {
  const std::string d = ::testing::TempDir() + "/calib_imu";
  std::filesystem::remove_all(d);
  ASSERT_EQ(trocar("simulate --scenario imu-calibration --out " + d + "/rec" + kSmall).code, 0);
  const CommandResult imu = trocar("calibrate imu " + d + "/rec --out " + d + "/cal/imu.yaml");
  ASSERT_EQ(imu.code, 0) << imu.out;
  EXPECT_EQ(imu.out.find("warning"), std::string::npos) << imu.out;
  const CommandResult mag = trocar("calibrate mag " + d + "/rec --calibration " + d +
                                   "/cal/imu.yaml --out " + d + "/cal/rig.yaml");
  ASSERT_EQ(mag.code, 0) << mag.out;
  EXPECT_EQ(mag.out.find("warning"), std::string::npos) << mag.out;
  EXPECT_TRUE(std::filesystem::is_regular_file(d + "/cal/imu.imu.png"));
  EXPECT_TRUE(std::filesystem::is_regular_file(d + "/cal/rig.mag.png"));

  const Simulator sim(loadScenario("imu-calibration", {"camera.width=320", "camera.height=180",
                                                       "camera.rate_hz=10", "seed=12"}));
  const SequenceCalibration c = readCalibration(d + "/cal/rig.yaml");
  ASSERT_EQ(c.imus.size(), 2u);
  for (int b = 0; b < 2; ++b) {
    const ImuIntrinsics truth = meanTruth(sim, b);
    const ImuIntrinsics& x = c.imus[static_cast<size_t>(b)].intrinsics;
    EXPECT_LT((x.b_a - truth.b_a).cwiseAbs().maxCoeff(), 0.01) << b;
    EXPECT_NEAR(x.d_a, truth.d_a, 1e-3 * truth.d_a) << b;
    EXPECT_LT((x.b_g - truth.b_g).cwiseAbs().maxCoeff() * 180 / kPi, 0.01) << b;
    EXPECT_LT((x.b_m - truth.b_m).cwiseAbs().maxCoeff(), 0.5) << b;
    EXPECT_NEAR(x.d_m, truth.d_m, 2e-3 * truth.d_m) << b;
    EXPECT_TRUE(x.mag_soft_iron.isIdentity(0));
  }
  // The world's field: its strength kept, its dip found within 0.2°.
  const Eigen::Vector3d m_w = sim.field().m_w;
  EXPECT_NEAR(c.m_w.norm(), m_w.norm(), 1e-9);
  EXPECT_LT(std::acos(std::min(1.0, c.m_w.normalized().dot(m_w.normalized()))) * 180 / kPi, 0.2);

  // The ellipsoid on this round board: soft iron within 0.5 % of none.
  const CommandResult ell =
      trocar("calibrate mag " + d + "/rec --ellipsoid --out " + d + "/cal/e.yaml");
  ASSERT_EQ(ell.code, 0) << ell.out;
  const SequenceCalibration e = readCalibration(d + "/cal/e.yaml");
  EXPECT_LT(
      (e.imus[0].intrinsics.mag_soft_iron - Eigen::Matrix3d::Identity()).cwiseAbs().maxCoeff(),
      5e-3);

  // One orientation only: both tools say what motion is missing, and write nothing.
  ASSERT_EQ(
      trocar("simulate --scenario imu-calibration --seconds 8 --set motion.pivot_y_deg.ramps=[] "
             "--set motion.roll_deg.ramps=[] --out " +
             d + "/still" + kSmall)
          .code,
      0);
  const CommandResult still = trocar("calibrate imu " + d + "/still --out " + d + "/x.yaml");
  EXPECT_EQ(still.code, 2);
  EXPECT_NE(still.out.find("1 distinct direction"), std::string::npos) << still.out;
  EXPECT_NE(still.out.find("more orientations"), std::string::npos) << still.out;
  const CommandResult still_mag = trocar("calibrate mag " + d + "/still --out " + d + "/x.yaml");
  EXPECT_EQ(still_mag.code, 2);
  EXPECT_NE(still_mag.out.find("too few directions"), std::string::npos) << still_mag.out;
  // A surgery's sweep has no rests.
  const CommandResult none = trocar("calibrate imu " + d + "/none --out " + d + "/x.yaml");
  EXPECT_EQ(none.code, 2);
  EXPECT_FALSE(std::filesystem::exists(d + "/x.yaml"));
  std::filesystem::remove_all(d);
}

// One rest's accelerometer readings 5 % too large (the board knocked while set down, say): that
// rest is far off the sphere, dropped, said so, and the fit keeps the targets. Kept, it
// would pull the scale by ~0.4 %.
TEST(CalibrateImu, DropsARestOffTheSphereAndSaysSo) {
  const std::string d = ::testing::TempDir() + "/calib_imu_drop";
  std::filesystem::remove_all(d);
  ASSERT_EQ(trocar("simulate --scenario imu-calibration --out " + d + "/rec" + kSmall).code, 0);
  // The third rest, 8.5 to 11 s (the turns before and after it end and start there).
  const std::string csv = d + "/rec/mav0/imu0/data.csv";
  std::ifstream in(csv);
  std::ostringstream edited;
  std::string line;
  int64_t t0 = -1;
  int scaled = 0;
  while (std::getline(in, line)) {
    if (line.empty() || line[0] == '#') {
      edited << line << "\n";
      continue;
    }
    std::vector<std::string> f;
    std::stringstream ss(line);
    for (std::string x; std::getline(ss, x, ',');) f.push_back(x);
    const int64_t t = std::stoll(f[0]) - 166'000'000;  // the board's offset: true time
    if (t0 < 0) t0 = t;
    const double s_since = 1e-9 * static_cast<double>(t - t0);
    if (s_since > 8.6 && s_since < 10.9) {
      for (int k = 4; k < 7; ++k) {
        char buf[64];
        std::snprintf(buf, sizeof buf, "%.17g", 1.05 * std::stod(f[static_cast<size_t>(k)]));
        f[static_cast<size_t>(k)] = buf;
      }
      ++scaled;
    }
    for (size_t k = 0; k < f.size(); ++k) edited << (k ? "," : "") << f[k];
    edited << "\n";
  }
  in.close();
  ASSERT_GT(scaled, 400);
  std::ofstream(csv) << edited.str();
  const CommandResult imu = trocar("calibrate imu " + d + "/rec --out " + d + "/imu.yaml");
  ASSERT_EQ(imu.code, 0) << imu.out;
  EXPECT_NE(imu.out.find("1 dropped off the sphere"), std::string::npos) << imu.out;
  const Simulator sim(loadScenario("imu-calibration", {"camera.width=320", "camera.height=180",
                                                       "camera.rate_hz=10", "seed=12"}));
  const ImuIntrinsics truth = meanTruth(sim, 0);
  const ImuIntrinsics& x = readCalibration(d + "/imu.yaml").imus[0].intrinsics;
  EXPECT_LT((x.b_a - truth.b_a).cwiseAbs().maxCoeff(), 0.01);
  EXPECT_NEAR(x.d_a, truth.d_a, 1e-3 * truth.d_a);
  std::filesystem::remove_all(d);
}

TEST(CalibrateMag, WarnsWhenTheFieldIsTooDistortedToUse) {
  const std::string d = ::testing::TempDir() + "/calib_mag";
  std::filesystem::remove_all(d);
  // A steel table 45 cm under the trocar: a dipole of 1 A·m².
  ASSERT_EQ(
      trocar("simulate --scenario imu-calibration --set scene.dipole_moment=[0.5,0,1] --out " + d +
             "/rec" + kSmall)
          .code,
      0);
  const CommandResult mag = trocar("calibrate mag " + d + "/rec --out " + d + "/rig.yaml");
  ASSERT_EQ(mag.code, 0) << mag.out;
  EXPECT_NE(mag.out.find("warning: the field is distorted"), std::string::npos) << mag.out;
  EXPECT_NE(mag.out.find("optimization.var_field"), std::string::npos) << mag.out;
  EXPECT_EQ(trocar("calibrate mag " + d + "/rec --field-ut 5 --out " + d + "/x.yaml").code, 2);
  EXPECT_EQ(trocar("calibrate mag --help").code, 0);
  EXPECT_EQ(trocar("calibrate imu --help").code, 0);
  std::filesystem::remove_all(d);
}

}  // namespace
}  // namespace trocar
