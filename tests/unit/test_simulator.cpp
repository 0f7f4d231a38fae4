// End-to-end checks of the synthetic world: determinism, the files the reader reads back, and
// IMU / magnetometer / IR samples against the differentiated ground truth.
#include <gtest/gtest.h>

#include <filesystem>
#include <fstream>
#include <map>
#include <sstream>

#include "core/io/euroc.h"
#include "core/sim/export.h"
#include "core/sim/scenario.h"
#include "core/sim/simulator.h"
#include "core/util/error.h"

namespace fs = std::filesystem;
using namespace trocar;

namespace {

std::string tempDir(const std::string& name) {
  const fs::path p =
      fs::temp_directory_path() / ("trocar-test-" + name + "-" + std::to_string(::getpid()));
  fs::remove_all(p);
  return p.string();
}

std::string slurp(const fs::path& p) {
  std::ifstream in(p, std::ios::binary);
  std::stringstream ss;
  ss << in.rdbuf();
  return ss.str();
}

/// Every file of a tree by relative path → contents.
std::map<std::string, std::string> tree(const std::string& dir) {
  std::map<std::string, std::string> m;
  for (const auto& e : fs::recursive_directory_iterator(dir)) {
    if (e.is_regular_file()) m[fs::relative(e.path(), dir).string()] = slurp(e.path());
  }
  return m;
}

/// The sequence the issue names: occlusion, 5 s, 640x360, seed 1 (written once per test run).
class OcclusionSequence : public ::testing::Test {
 protected:
  static void SetUpTestSuite() {
    dir_ = new std::string(tempDir("occlusion"));
    sc_ = new Scenario(loadScenario(
        "occlusion", {"duration_s=5", "camera.width=640", "camera.height=360", "seed=1"}));
    summary_ = simulateToEuroc(*sc_, *dir_, false);
  }
  static void TearDownTestSuite() {
    fs::remove_all(*dir_);
    delete dir_;
    delete sc_;
  }
  static std::string* dir_;
  static Scenario* sc_;
  static SimulationSummary summary_;
};
std::string* OcclusionSequence::dir_ = nullptr;
Scenario* OcclusionSequence::sc_ = nullptr;
SimulationSummary OcclusionSequence::summary_;

}  // namespace

TEST_F(OcclusionSequence, ReaderReadsBackEveryStreamAtItsRate) {
  EurocReader r(*dir_);
  ASSERT_EQ(r.calibration().imus.size(), 2u);
  EXPECT_EQ(r.calibration().rig.cam0.width, 640);
  std::map<int, std::vector<int64_t>> stamps;  // 0 frames, 1/2 imu, 3/4 mag, 5 ir
  SequenceEvent e;
  int64_t last = INT64_MIN;
  StereoFrame frame;
  while (r.next(&e)) {
    ASSERT_GE(e.t_ns, last) << "events out of stamp order";
    last = e.t_ns;
    switch (e.kind) {
      case SequenceEvent::Kind::kFrame:
        stamps[0].push_back(e.t_ns);
        if (stamps[0].size() % 50 == 1) {
          r.loadFrame(e, &frame);
          EXPECT_EQ(frame.left.width, 640);
          EXPECT_EQ(frame.right.height, 360);
        }
        break;
      case SequenceEvent::Kind::kImu:
        stamps[1 + e.imu.imu].push_back(e.t_ns);
        break;
      case SequenceEvent::Kind::kMag:
        stamps[3 + e.mag.imu].push_back(e.t_ns);
        break;
      case SequenceEvent::Kind::kIr:
        stamps[5].push_back(e.t_ns);
        break;
    }
  }
  EXPECT_EQ(stamps[0].size(), 300u);
  EXPECT_EQ(stamps[1].size(), 1100u);
  EXPECT_EQ(stamps[2].size(), 1100u);
  EXPECT_EQ(stamps[3].size(), 125u);
  EXPECT_EQ(stamps[5].size(), 100u);
  // Frames at 60 Hz from the start; IMU stamped 166 ms late at 220 Hz; IR 100 ms late at 20 Hz.
  EXPECT_EQ(stamps[0].front(), sc_->start_time_ns);
  EXPECT_NEAR(static_cast<double>(stamps[0][60] - stamps[0][0]), 1e9, 1.0);
  EXPECT_EQ(stamps[1].front(), sc_->start_time_ns + 166'000'000);
  EXPECT_NEAR(static_cast<double>(stamps[1][220] - stamps[1][0]), 1e9, 1.0);
  EXPECT_EQ(stamps[5].front(), sc_->start_time_ns + 100'000'000);
  GroundTruthSample g;
  int gt = 0;
  while (r.nextGroundTruth(&g)) ++gt;
  EXPECT_EQ(gt, 300);
  EXPECT_GT(summary_.occluded_frames, 55);  // the 1 s occlusion
}

TEST_F(OcclusionSequence, ImuAgreesWithDifferentiatedGroundTruth) {
  EurocReader r(*dir_);
  const SequenceCalibration& cal = r.calibration();
  std::vector<GroundTruthSample> gt;
  GroundTruthSample g;
  while (r.nextGroundTruth(&g)) gt.push_back(g);
  ASSERT_GT(gt.size(), 10u);
  const double dt = (gt[1].t_ns - gt[0].t_ns) * 1e-9;
  // Ground truth between frames k and k+1, at fraction w (rotation: geodesic).
  auto at = [&](int64_t t, int b, SE3d* T_w_i, Eigen::Vector3d* omega_c, Eigen::Vector3d* a_w) {
    const double f = (t - gt[0].t_ns) * 1e-9 / dt;
    const int k = static_cast<int>(std::floor(f));
    if (k < 1 || k + 2 >= static_cast<int>(gt.size())) return false;
    const double w = f - k;
    const SE3d T = SE3d::interpolate(gt[k].T_w_c0, gt[k + 1].T_w_c0, w);
    *T_w_i = T * cal.imus[b].T_c_i;
    *omega_c = ominus(gt[k].T_w_c0.so3(), gt[k + 1].T_w_c0.so3()) / dt;
    // Second difference of the IMU's position at frames k-1..k+2, interpolated.
    const Eigen::Vector3d p_c = cal.imus[b].T_c_i.translation();
    auto acc = [&](int j) -> Eigen::Vector3d {
      return (gt[j + 1].T_w_c0 * p_c - 2.0 * (gt[j].T_w_c0 * p_c) + gt[j - 1].T_w_c0 * p_c) /
             (dt * dt);
    };
    *a_w = (1 - w) * acc(k) + w * acc(k + 1);
    return true;
  };
  double gyro_se = 0, acc_se = 0, mag_se = 0, sig = 0;
  int n_imu = 0, n_mag = 0;
  SequenceEvent e;
  while (r.next(&e)) {
    if (e.kind == SequenceEvent::Kind::kImu) {
      const ImuCalibration& ic = cal.imus[e.imu.imu];
      const int64_t t_true = e.imu.t_ns - ic.time_offset_ns;
      SE3d T_w_i;
      Eigen::Vector3d omega_c, a_w;
      if (!at(t_true, e.imu.imu, &T_w_i, &omega_c, &a_w)) continue;
      const Eigen::Vector3d w_c = ic.T_c_i.so3() * ic.intrinsics.correctGyro(e.imu.gyro_i);
      gyro_se += (w_c - omega_c).squaredNorm();
      sig += omega_c.squaredNorm();
      const Eigen::Vector3d f_i = T_w_i.so3().inverse() * (a_w - cal.g_w);
      acc_se += (ic.intrinsics.correctAccel(e.imu.accel_i) - f_i).squaredNorm();
      ++n_imu;
    } else if (e.kind == SequenceEvent::Kind::kMag) {
      const ImuCalibration& ic = cal.imus[e.mag.imu];
      SE3d T_w_i;
      Eigen::Vector3d omega_c, a_w;
      if (!at(e.mag.t_ns - ic.time_offset_ns, e.mag.imu, &T_w_i, &omega_c, &a_w)) continue;
      const Eigen::Vector3d m_i = T_w_i.so3().inverse() * cal.m_w;
      mag_se += (ic.intrinsics.correctMag(e.mag.mag_i) - m_i).squaredNorm();
      ++n_mag;
    }
  }
  ASSERT_GT(n_imu, 2000);
  ASSERT_GT(n_mag, 200);
  const double gyro_rms = std::sqrt(gyro_se / n_imu), omega_rms = std::sqrt(sig / n_imu);
  const double acc_rms = std::sqrt(acc_se / n_imu), mag_rms = std::sqrt(mag_se / n_mag);
  // White noise: gyro 1.2e-4/sqrt(1/220) = 1.8e-3 rad/s per axis; accel 0.027 m/s²; mag 0.4 µT.
  // Bias drift over 5 s is far smaller. The tolerances leave room only for those.
  EXPECT_LT(gyro_rms, 5e-3) << "signal " << omega_rms;
  EXPECT_GT(omega_rms, 0.05);
  EXPECT_LT(acc_rms, 0.08);
  EXPECT_LT(mag_rms, 1.0);
}

TEST_F(OcclusionSequence, IrTrackerIsGroundTruthPlusNoiseStampedLate) {
  EurocReader r(*dir_);
  std::vector<GroundTruthSample> gt;
  GroundTruthSample g;
  while (r.nextGroundTruth(&g)) gt.push_back(g);
  const int64_t off = r.calibration().ir_time_offset_ns;
  EXPECT_EQ(off, 100'000'000);
  double se = 0;
  int n = 0;
  SequenceEvent e;
  while (r.next(&e)) {
    if (e.kind != SequenceEvent::Kind::kIr) continue;
    const int64_t t = e.ir.t_ns - off;
    // IR runs at 20 Hz, frames at 60 Hz from the same start: every third frame coincides.
    auto it = std::find_if(gt.begin(), gt.end(), [&](const GroundTruthSample& s) {
      return std::llabs(s.t_ns - t) < 1000;
    });
    ASSERT_NE(it, gt.end());
    se += (it->T_w_c0.translation() - e.ir.T_w_c.translation()).squaredNorm();
    ++n;
  }
  const double rms = std::sqrt(se / n);
  EXPECT_GT(rms, 0.0002);  // 0.25 mm per axis → 0.43 mm in 3-D
  EXPECT_LT(rms, 0.0007);
}

TEST(Simulator, SameScenarioAndSeedGiveTheSameBytes) {
  const auto sc = loadScenario("occlusion", {"duration_s=0.5", "camera.width=160",
                                             "camera.height=96", "scene.texture_size=128"});
  const std::string a = tempDir("det-a"), b = tempDir("det-b");
  simulateToEuroc(sc, a, false);
  simulateToEuroc(sc, b, false);
  const auto ta = tree(a), tb = tree(b);
  EXPECT_EQ(ta.size(), tb.size());
  EXPECT_GT(ta.size(), 60u);
  EXPECT_TRUE(ta == tb);
  // A different seed changes the images.
  const auto sc2 =
      loadScenario("occlusion", {"duration_s=0.5", "camera.width=160", "camera.height=96",
                                 "scene.texture_size=128", "seed=2"});
  const std::string c = tempDir("det-c");
  simulateToEuroc(sc2, c, false);
  EXPECT_FALSE(tree(c) == ta);
  fs::remove_all(a), fs::remove_all(b), fs::remove_all(c);
}

TEST(Simulator, ExistingOutputIsRefusedAndNothingPartialRemains) {
  const auto sc = loadScenario(
      "sweep", {"duration_s=0.2", "camera.width=96", "camera.height=64", "scene.texture_size=64"});
  const std::string d = tempDir("exists");
  simulateToEuroc(sc, d, false);
  EXPECT_THROW(simulateToEuroc(sc, d, false), InputError);
  EXPECT_TRUE(fs::exists(d + "/mav0/trocar.yaml"));
  std::atomic<bool> stop{true};
  const std::string e = tempDir("stopped");
  EXPECT_THROW(simulateToEuroc(sc, e, false, nullptr, &stop), InputError);
  EXPECT_FALSE(fs::exists(e));
  EXPECT_FALSE(fs::exists(e + ".partial"));
  fs::remove_all(d);
}

// Every built-in scenario keeps the scope inside the abdomen with tissue 3–20 cm away, at
// realistic speeds (checked on the trajectory itself, without rendering).
TEST(Simulator, BuiltinScenariosStayWithinTheAbdomen) {
  const auto names = builtinScenarioNames();
  ASSERT_GE(names.size(), 7u);
  for (const std::string& n : names) {
    const Scenario sc =
        loadScenario(n, {"camera.width=64", "camera.height=48", "scene.texture_size=64"});
    Simulator sim(sc);
    double dmin = 1, dmax = 0, wmax = 0;
    for (int64_t k = 0; k < sim.frameCount(); k += 5) {
      const int64_t t = sim.frameTime(k);
      const double d = sim.centreDepth(t);
      dmin = std::min(dmin, d), dmax = std::max(dmax, d);
      wmax = std::max(wmax, sim.omega_c(t).norm() * 180 / M_PI);
      // On the constraint: the trocar lies on the shaft line.
      const SE3d T_c_w = sim.T_w_c(t).inverse();
      EXPECT_LT(sim.constraint().pivotResidual(T_c_w).norm(), 1e-12);
    }
    // The calibration scenarios are not surgeries: imu-calibration turns the scope over off
    // the patient (at up to 150 deg/s), camera-calibration holds it still under a moving board.
    if (n != "imu-calibration") {
      EXPECT_GT(dmin, 0.03) << n;
      EXPECT_LT(dmax, 0.20) << n;
      EXPECT_LT(wmax, 120.0) << n;
    }
    if (n != "camera-calibration") {
      EXPECT_GT(wmax, 2.0) << n;
    }
  }
}
