// The windowed optimisation's feedback into the odometry (core/odometry/map_correction.h):
// a correction moves the odometry's world at once and the published pose over a few frames,
// a missed correction is not lost, a stale one is ignored, the gyro bias reaches the
// integrator, and `replay --variant full` is deterministic. Also the odometry's own world moves
// (the IR alignment) and its depth through an occlusion.
#include <gtest/gtest.h>
#include <unistd.h>

#include <cstdio>
#include <deque>
#include <filesystem>
#include <fstream>
#include <functional>
#include <sstream>

#include "core/eval/metrics.h"
#include "core/eval/trajectory.h"
#include "core/odometry/odometry.h"
#include "core/odometry/replay.h"
#include "core/sim/export.h"
#include "core/sim/simulator.h"
#include "tests/support/feed_simulator.h"

using namespace trocar;

namespace {

constexpr double kDeg = M_PI / 180.0;

struct FeedbackRun {
  std::vector<OdometryEstimate> est;
  std::vector<SE3d> truth;  ///< T_w_c per estimate
  std::vector<CorrectionApplied> applied;
};

// Runs `variant` over a simulated sequence; before frame k, `before(k, odo)` may correct it.
FeedbackRun run(const std::vector<std::string>& overrides, Variant variant,
                const std::function<void(int64_t, Odometry&, FeedbackRun&)>& before,
                const std::function<void(OdometryOptions*)>& configure = {}) {
  Simulator sim(loadScenario("sweep", overrides));
  const SequenceCalibration calib = calibrationOf(sim);
  OdometryOptions opt;
  opt.variant = variant;
  if (configure) configure(&opt);
  Odometry odo(calib, opt);
  odo.expectIr(true);
  FeedbackRun r;
  StereoFrame frame;
  auto process = [&](int64_t k) {
    if (before) before(k, odo, r);
    sim.renderFrame(k, frame);
    const OdometryEstimate e = odo.process(frame);
    if (e.status == TrackingStatus::kInitialising) return;
    r.est.push_back(e);
    r.truth.push_back(sim.T_w_c(e.t_ns));
  };
  testing_support::feedSimulator(sim, odo, process);
  return r;
}

// Each board's true gyro bias in the scenario (the calibration may be off by design).
std::vector<Eigen::Vector3d> trueGyroBiases(const std::vector<std::string>& overrides) {
  Simulator sim(loadScenario("sweep", overrides));
  std::vector<Eigen::Vector3d> b;
  for (const SimImu& m : sim.imus()) b.push_back(m.intrinsics.b_g);
  return b;
}

// The last frame's rotation error (degrees).
double rotErr(const FeedbackRun& r) {
  return ominus(r.truth.back().so3(), r.est.back().T_w_c.so3()).norm() / kDeg;
}

const std::vector<std::string> kShort = {"camera.width=640", "camera.height=360", "duration_s=3",
                                         "seed=5"};

// A world map that keeps the trocar where it is: a rotation about it. The odometry's
// constraint then holds in the corrected world as in the old one.
SE3d aboutTrocar(const Eigen::Vector3d& p_w_trocar, const Eigen::Vector3d& axis_angle) {
  const SE3d T_w_t(SO3d(), p_w_trocar);
  return T_w_t * SE3d(SO3d::exp(axis_angle), Eigen::Vector3d::Zero()) * T_w_t.inverse();
}

Eigen::Vector3d trocarOf(const std::vector<std::string>& overrides) {
  Simulator sim(loadScenario("sweep", overrides));
  return calibrationOf(sim).p_w_trocar;
}

double centreDistanceMm(const SE3d& a, const SE3d& b) {
  return 1e3 * (a.translation() - b.translation()).norm();
}

}  // namespace

TEST(Feedback, ThePublishedPoseGlidesToTheCorrectedWorldWithinTheReportedSize) {
  const SE3d D = aboutTrocar(trocarOf(kShort), Eigen::Vector3d(0.6, -0.5, 0.3) * kDeg);
  constexpr int64_t kAt = 60;
  const FeedbackRun base = run(kShort, Variant::kV3, nullptr);
  const FeedbackRun corr = run(kShort, Variant::kV3, [&](int64_t k, Odometry& odo, FeedbackRun& r) {
    if (k != kAt) return;
    MapCorrection c;
    c.window = 1;
    c.T_total = D;
    CorrectionApplied a;
    ASSERT_TRUE(odo.applyCorrection(c, &a));
    r.applied.push_back(a);
  });
  ASSERT_EQ(corr.applied.size(), 1u);
  ASSERT_EQ(base.est.size(), corr.est.size());
  const CorrectionApplied& a = corr.applied[0];
  std::printf("correction: %.3f mm, %.3f deg, %d landmarks moved\n", a.translation_mm,
              a.rotation_deg, a.moved);
  EXPECT_NEAR(a.rotation_deg, D.so3().log().norm() / kDeg, 1e-9);
  EXPECT_GT(a.translation_mm, 0.5);
  EXPECT_GT(a.moved, 50);  // no landmark in the correction: every live one moved with the world
  const OdometryOptions defaults;
  const int K = defaults.correction_frames;
  // Frames before the correction are the same in both runs; from the correction on, the
  // published pose leaves the uncorrected run's by at most the reported size over K frames
  // per frame, and after K frames it is the corrected world's (D * the uncorrected pose).
  double worst_step = 0;
  int after = -1;
  for (size_t i = 1; i < corr.est.size(); ++i) {
    const double dev = centreDistanceMm(corr.est[i].T_w_c, base.est[i].T_w_c);
    const double dev_prev = centreDistanceMm(corr.est[i - 1].T_w_c, base.est[i - 1].T_w_c);
    if (after < 0 && dev > 1e-6) after = 0;
    if (after < 0) continue;
    worst_step = std::max(worst_step, std::abs(dev - dev_prev));
    ++after;
    if (after > K + 2) {
      EXPECT_LT(centreDistanceMm(corr.est[i].T_w_c, D * base.est[i].T_w_c), 0.05)
          << "frame " << i << ": not in the corrected world";
    }
  }
  ASSERT_GT(after, K + 2);
  std::printf("largest change per frame of the published pose's offset: %.3f mm (bound %.3f)\n",
              worst_step, a.translation_mm / K);
  EXPECT_LE(worst_step, 1.2 * a.translation_mm / K + 0.01);
}

TEST(Feedback, AMissedCorrectionIsNotLostAndAStaleOneIsIgnored) {
  const Eigen::Vector3d p_t = trocarOf(kShort);
  const SE3d D1 = aboutTrocar(p_t, Eigen::Vector3d(0.4, 0, 0) * kDeg);
  const SE3d D2 = aboutTrocar(p_t, Eigen::Vector3d(0, 0.3, -0.2) * kDeg);
  auto both = [&](int64_t k, Odometry& odo, FeedbackRun&) {
    if (k != 50) return;
    MapCorrection c;
    c.window = 1, c.T_total = D1;
    EXPECT_TRUE(odo.applyCorrection(c));
    c.window = 2, c.T_total = D2 * D1;
    EXPECT_TRUE(odo.applyCorrection(c));
    c.window = 1, c.T_total = D1;
    EXPECT_FALSE(odo.applyCorrection(c)) << "a stale correction was applied";
  };
  auto second_only = [&](int64_t k, Odometry& odo, FeedbackRun&) {
    if (k != 50) return;
    MapCorrection c;
    c.window = 2, c.T_total = D2 * D1;  // window 1 never reached the odometry (latest wins)
    EXPECT_TRUE(odo.applyCorrection(c));
  };
  const FeedbackRun a = run(kShort, Variant::kV3, both), b = run(kShort, Variant::kV3, second_only);
  ASSERT_EQ(a.est.size(), b.est.size());
  for (size_t i = a.est.size() - 20; i < a.est.size(); ++i)
    EXPECT_LT(centreDistanceMm(a.est[i].T_w_c, b.est[i].T_w_c), 1e-3) << "frame " << i;
}

TEST(Feedback, TheGyroBiasReachesTheIntegrator) {
  // V1 (gyro only) with a calibration off by 0.3 °/s per axis drifts; given the true bias by a
  // correction at the start it does not.
  std::vector<std::string> o = kShort;
  o.push_back("imu.calibration_gyro_bias_error_dps=[0.3,-0.3,0.2]");
  const std::vector<Eigen::Vector3d> truth = trueGyroBiases(o);
  const FeedbackRun drift = run(o, Variant::kV1, nullptr);
  const FeedbackRun fixed = run(o, Variant::kV1, [&](int64_t k, Odometry& odo, FeedbackRun&) {
    if (k != 0) return;
    MapCorrection c;
    c.window = 1;
    c.gyro_bias = truth;
    odo.applyCorrection(c);
  });
  std::printf("V1 after 3 s: %.3f deg off with the calibration's bias, %.3f deg with the true\n",
              rotErr(drift), rotErr(fixed));
  EXPECT_GT(rotErr(drift), 0.3);
  EXPECT_LT(rotErr(fixed), 0.2 * rotErr(drift));
}

// A window's biases alone (feedback_pose off) arrive 1.5 s into a V1 run whose calibration is
// off: the attitude has integrated the wrong bias all that time. With bias_attitude the
// odometry turns it back by J δ (the attitude's bias Jacobian, exact to first order for the
// gyro alone); without, the error made so far stays.
TEST(Feedback, ABiasAloneTurnsTheAttitudeBackByWhatTheOldBiasDid) {
  std::vector<std::string> o = kShort;
  o.push_back("imu.calibration_gyro_bias_error_dps=[0.3,-0.3,0.2]");
  const std::vector<Eigen::Vector3d> truth = trueGyroBiases(o);
  double reported = 0;
  auto at90 = [&](int64_t k, Odometry& odo, FeedbackRun&) {
    if (k != 90) return;
    MapCorrection c;
    c.window = 1;
    c.gyro_bias = truth;
    c.moves_world = false;
    CorrectionApplied a;
    odo.applyCorrection(c, &a);
    reported = a.rotation_deg;
  };
  const FeedbackRun turned = run(o, Variant::kV1, at90);
  const double turned_deg = reported;
  const FeedbackRun kept =
      run(o, Variant::kV1, at90, [](OdometryOptions* p) { p->bias_attitude = false; });
  std::printf(
      "V1, the true bias at 1.5 s: %.3f deg off at 3 s turned back (by %.3f deg), %.3f "
      "deg without\n",
      rotErr(turned), turned_deg, rotErr(kept));
  EXPECT_GT(rotErr(kept), 0.25);
  EXPECT_LT(rotErr(turned), 0.2 * rotErr(kept));
  EXPECT_GT(turned_deg, 0.8 * rotErr(kept));
  EXPECT_EQ(reported, 0.0) << "without bias_attitude nothing is turned";
}

TEST(Feedback, ReplayFullIsDeterministicAndSolvesItsWindows) {
  const auto dir =
      std::filesystem::temp_directory_path() / ("trocar-feedback-" + std::to_string(::getpid()));
  std::filesystem::remove_all(dir);  // a failed run with the same pid may have left it
  std::filesystem::create_directories(dir);
  // 320x180 (50 MB, a quarter of 640x360's): what is checked here does not need the pixels,
  // and a CI run that failed this test once shared its /tmp and both cores with larger ones.
  Scenario sc = loadScenario("sweep", {"camera.width=320", "camera.height=180", "seed=8"});
  sc.duration_s = 8.0;
  const std::string seq = (dir / "seq").string();
  simulateToEuroc(sc, seq, false);
  OdometryOptions o;
  o.variant = Variant::kV4;
  o.optimise = true;
  const ReplaySummary r1 = replaySequence(seq, o, (dir / "a.tum").string());
  const ReplaySummary r2 = replaySequence(seq, o, (dir / "b.tum").string());
  auto slurp = [](const std::string& p) {
    std::ifstream f(p);
    std::stringstream s;
    s << f.rdbuf();
    return s.str();
  };
  std::printf("full: %llu windows, %llu solved, largest correction %.3f mm %.3f deg\n",
              static_cast<unsigned long long>(r1.windows.windows),
              static_cast<unsigned long long>(r1.windows.solved), r1.largest_correction_mm,
              r1.largest_correction_deg);
  EXPECT_TRUE(r1.optimised);
  EXPECT_GE(r1.windows.windows, 1u);
  EXPECT_EQ(r1.windows.solved, r1.windows.windows) << r1.windows.last_why;
  // Ceres runs one thread here, and the replay is synchronous: the same input, the same bytes.
  EXPECT_EQ(slurp(r1.tum_path), slurp(r2.tum_path));
  // The images decoded on the tracker's thread instead of ahead of it: the same bytes too.
  const ReplaySummary r0 =
      replaySequence(seq, o, (dir / "inline.tum").string(), ReplayStreams::kAll, 0);
  EXPECT_EQ(slurp(r0.tum_path), slurp(r1.tum_path));
  EXPECT_EQ(slurp(r0.status_path), slurp(r1.status_path));
  // Bias-only feedback: the windows are solved, the odometry's world is never moved.
  o.optimization.feedback_pose = false;
  o.bias_attitude = false;  // nor turned by the biases' change (ABiasAloneTurns... tests that)
  const ReplaySummary r3 = replaySequence(seq, o, (dir / "c.tum").string());
  EXPECT_EQ(r3.windows.solved, r1.windows.solved);
  EXPECT_EQ(r3.largest_correction_mm, 0.0);
  EXPECT_EQ(r3.largest_correction_deg, 0.0);
  EXPECT_EQ(r3.gyro_bias.size(), 2u);
  std::filesystem::remove_all(dir);
}

namespace {
// A hook for run(): the correction T_total = D applied at frame 90, what it did into *out.
std::function<void(int64_t, Odometry&, FeedbackRun&)> correctBy(const SE3d& D,
                                                                CorrectionApplied* out) {
  return [D, out](int64_t k, Odometry& odo, FeedbackRun&) {
    if (k != 90) return;
    MapCorrection c;
    c.window = 1;
    c.T_total = D;
    ASSERT_TRUE(odo.applyCorrection(c, out));
  };
}
}  // namespace

// What a window resolves (correction_resolution_deg): a rotation correction within it is not
// applied, the camera's centre still goes where the window put it; one far beyond it applies
// all but res^2 / size^2 of itself.
TEST(Feedback, ARotationWithinTheWindowsResolutionIsNotApplied) {
  const Eigen::Vector3d p_t = trocarOf(kShort);
  auto withResolution = [](OdometryOptions* o) { o->correction_resolution_deg = 0.05; };
  const FeedbackRun base = run(kShort, Variant::kV3, nullptr, withResolution);
  const Eigen::Vector3d small_axis = Eigen::Vector3d(0.02, -0.03, 0.01) * kDeg;  // 0.037°
  const SE3d D_small = aboutTrocar(p_t, small_axis);
  CorrectionApplied a_small, a_large;
  const FeedbackRun small = run(kShort, Variant::kV3, correctBy(D_small, &a_small), withResolution);
  const SE3d D_large = aboutTrocar(p_t, Eigen::Vector3d(0.4, -0.3, 0.2) * kDeg);  // 0.539°
  const FeedbackRun large = run(kShort, Variant::kV3, correctBy(D_large, &a_large), withResolution);
  ASSERT_EQ(base.est.size(), small.est.size());
  ASSERT_EQ(base.est.size(), large.est.size());
  std::printf("within the resolution: %.4f deg, %.3f mm applied; beyond: %.4f deg of %.4f\n",
              a_small.rotation_deg, a_small.translation_mm, a_large.rotation_deg,
              D_large.so3().log().norm() / kDeg);
  EXPECT_EQ(a_small.rotation_deg, 0.0);
  EXPECT_GT(a_small.translation_mm, 0.05);  // the centre moves as the window asked
  const double size = D_large.so3().log().norm() / kDeg;
  EXPECT_NEAR(a_large.rotation_deg, size * (1 - std::pow(0.05 / size, 2)), 1e-9);
  // The frame the correction reached the odometry on: the same rotation as without it, the
  // centre where D_small puts the uncorrected one (published over correction_frames).
  const size_t i = base.est.size() - 1;
  EXPECT_LT(ominus(small.est[i].T_w_c.so3(), base.est[i].T_w_c.so3()).norm() / kDeg, 0.005);
  EXPECT_LT(centreDistanceMm(small.est[i].T_w_c, D_small * base.est[i].T_w_c), 0.02);
}

// correction_resolution_mm: a window's move of the camera's centre within it is not applied
// (the pose stays where the odometry had it); one far beyond it applies all but res^2 / size^2.
TEST(Feedback, ACentreMoveWithinTheResolutionIsNotApplied) {
  auto withResolution = [](OdometryOptions* o) { o->correction_resolution_mm = 0.5; };
  const FeedbackRun base = run(kShort, Variant::kV3, nullptr, withResolution);
  const SE3d D_small(SO3d(), Eigen::Vector3d(0.2, -0.1, 0.15) * 1e-3);  // 0.27 mm
  const SE3d D_large(SO3d(), Eigen::Vector3d(1.2, -1.6, 0.0) * 1e-3);   // 2 mm
  CorrectionApplied a_small, a_large;
  const FeedbackRun small = run(kShort, Variant::kV3, correctBy(D_small, &a_small), withResolution);
  const FeedbackRun large = run(kShort, Variant::kV3, correctBy(D_large, &a_large), withResolution);
  ASSERT_EQ(base.est.size(), small.est.size());
  ASSERT_EQ(base.est.size(), large.est.size());
  std::printf("within the resolution: %.4f mm applied; beyond: %.4f mm of 2\n",
              a_small.translation_mm, a_large.translation_mm);
  EXPECT_EQ(a_small.translation_mm, 0.0);
  EXPECT_EQ(a_small.rotation_deg, 0.0);
  EXPECT_NEAR(a_large.translation_mm, 2.0 * (1 - std::pow(0.5 / 2.0, 2)), 1e-6);
  const size_t i = base.est.size() - 1;
  EXPECT_LT(centreDistanceMm(small.est[i].T_w_c, base.est[i].T_w_c), 0.01);
  EXPECT_GT(centreDistanceMm(large.est[i].T_w_c, base.est[i].T_w_c), 1.0);
}

// bias_resolution_dps: a window's bias that differs from the one in use by less is not
// applied (the calibration is kept); one far from it is.
TEST(Feedback, ABiasChangeWithinTheResolutionKeepsTheCalibration) {
  std::vector<std::string> o = kShort;
  o.push_back("imu.calibration_gyro_bias_error_dps=[0.3,-0.3,0.2]");  // 0.47 °/s off
  const std::vector<Eigen::Vector3d> truth = trueGyroBiases(o);
  auto trueBiasAtStart = [&](int64_t k, Odometry& odo, FeedbackRun&) {
    if (k != 0) return;
    MapCorrection c;
    c.window = 1;
    c.gyro_bias = truth;
    odo.applyCorrection(c);
  };
  auto resolution = [](double dps) {
    return [dps](OdometryOptions* p) { p->bias_resolution_dps = dps; };
  };
  const FeedbackRun drift = run(o, Variant::kV1, nullptr);
  const FeedbackRun kept = run(o, Variant::kV1, trueBiasAtStart, resolution(0.6));
  const FeedbackRun taken = run(o, Variant::kV1, trueBiasAtStart, resolution(0.1));
  std::printf("V1 after 3 s: %.3f deg uncorrected, %.3f with the change kept out, %.3f taken\n",
              rotErr(drift), rotErr(kept), rotErr(taken));
  EXPECT_NEAR(rotErr(kept), rotErr(drift), 1e-9);
  // 1 - (0.1 / 0.47)^2 = 95 % of the change: the drift is 5 % of the uncorrected one.
  EXPECT_LT(rotErr(taken), 0.15 * rotErr(drift));
}

// With an IR tracker, the world is aligned to its poses over the first ir_align_s: with IR
// poses 2 mm noisy the first one puts the world ~3 mm off, twenty of them a fifth of that.
// Keyframe records before that say their world is not settled (no window is solved over it),
// and later ones carry the alignment so the window builder moves what it holds.
TEST(Feedback, TheWorldIsAlignedToTheIrPosesOfTheFirstSecond) {
  std::vector<std::string> o = kShort;
  o.push_back("ir.noise_m=0.002");
  o.push_back("ir.noise_rad=0.002");
  auto meanErrorAfter = [](const FeedbackRun& r, double t_s, double* deg) {
    double mm = 0, d = 0;
    int n = 0;
    for (size_t i = 0; i < r.est.size(); ++i) {
      if ((r.est[i].t_ns - r.est[0].t_ns) * 1e-9 < t_s) continue;
      mm += centreDistanceMm(r.est[i].T_w_c, r.truth[i]);
      d += ominus(r.est[i].T_w_c.so3(), r.truth[i].so3()).norm() / kDeg;
      ++n;
    }
    *deg = d / std::max(n, 1);
    return mm / std::max(n, 1);
  };
  // Records flow from the start, marked unsettled until the alignment, then carry it.
  int unsettled = 0, settled = 0, settled_before = 0;
  double first_settled_align_mm = -1;
  auto countRecords = [&](int64_t k, Odometry& odo, FeedbackRun&) {
    KeyframeRecord rec;
    if (!odo.takeKeyframeRecord(&rec)) return;
    if (!rec.world_settled) return void(++unsettled);
    ++settled;
    if (k <= 60) ++settled_before;
    if (first_settled_align_mm < 0) first_settled_align_mm = 1e3 * rec.T_align.translation().norm();
  };
  const FeedbackRun first =
      run(o, Variant::kV3, nullptr, [](OdometryOptions* p) { p->ir_align_s = 0; });
  const FeedbackRun aligned =
      run(o, Variant::kV3, countRecords, [](OdometryOptions* p) { p->ir_align_s = 1; });
  double deg_first = 0, deg_aligned = 0;
  const double mm_first = meanErrorAfter(first, 1.5, &deg_first);
  const double mm_aligned = meanErrorAfter(aligned, 1.5, &deg_aligned);
  std::printf(
      "world from the first IR pose: %.3f mm, %.3f deg; aligned over 1 s: %.3f mm, %.3f "
      "deg; keyframe records %d unsettled, %d settled (the first moved %.3f mm)\n",
      mm_first, deg_first, mm_aligned, deg_aligned, unsettled, settled, first_settled_align_mm);
  EXPECT_GT(mm_first, 1.0);
  EXPECT_LT(mm_aligned, 0.5 * mm_first);
  EXPECT_LT(deg_aligned, 0.5 * deg_first);
  EXPECT_GT(unsettled, 0);
  EXPECT_GT(settled, 0);
  EXPECT_EQ(settled_before, 0);
  EXPECT_GT(first_settled_align_mm, 0.5);
}

// In two steps (ir_settle_s 1, ir_align_s 2.5): the world settles at 1 s with the pairs so far,
// so windows may start, and at 2.5 s the centres of all the pairs move it once more, its
// rotation kept. Records after the second step carry the new T_align.
TEST(Feedback, TheIrAlignmentSettlesFirstAndMovesTheCentreOnceMore) {
  std::vector<std::string> o = kShort;
  o.push_back("ir.noise_m=0.002");
  o.push_back("ir.noise_rad=0.002");
  int unsettled = 0, settled_by_2s = 0;
  std::vector<SE3d> aligns;
  auto countRecords = [&](int64_t k, Odometry& odo, FeedbackRun&) {
    KeyframeRecord rec;
    if (!odo.takeKeyframeRecord(&rec)) return;
    if (!rec.world_settled) return void(++unsettled);
    if (k <= 120) ++settled_by_2s;
    if (aligns.empty() || !(aligns.back().matrix() == rec.T_align.matrix()))
      aligns.push_back(rec.T_align);
  };
  const FeedbackRun r = run(o, Variant::kV3, countRecords, [](OdometryOptions* p) {
    p->ir_settle_s = 1;
    p->ir_align_s = 2.5;
  });
  double se = 0;
  int n = 0;
  for (size_t i = 0; i < r.est.size(); ++i) {
    if ((r.est[i].t_ns - r.est[0].t_ns) * 1e-9 < 2.6) continue;
    se += centreDistanceMm(r.est[i].T_w_c, r.truth[i]);
    ++n;
  }
  std::printf("%d unsettled records, %d settled by 2 s, %zu alignments, then %.3f mm\n", unsettled,
              settled_by_2s, aligns.size(), se / std::max(n, 1));
  EXPECT_GT(unsettled, 0);
  EXPECT_GT(settled_by_2s, 0);
  ASSERT_EQ(aligns.size(), 2u);
  const SE3d step2 = aligns[1] * aligns[0].inverse();
  EXPECT_LT(step2.so3().log().norm(), 1e-12);
  EXPECT_GT(step2.translation().norm(), 1e-5);
  EXPECT_LT(se / std::max(n, 1), 1.5);  // the first pose alone: ~2.6 mm (the test above)
}

// Through frames vision does not support (a full occlusion), the gyro's prediction moves along
// the shaft at the insertion rate measured before (insertion_rate_tau_s), decaying over
// insertion_coast_s; held still instead, the depth is off by what the hand moved meanwhile.
TEST(Occlusion, TheInsertionRateCarriesTheDepthThroughVisionLoss) {
  std::vector<std::string> o = kShort;
  o.push_back("duration_s=4");
  o.push_back("motion.insertion_m.amplitude=[0]");
  o.push_back("motion.insertion_m.ramps=[{start_s: 0.5, duration_s: 3, delta: 0.009}]");
  o.push_back("disturbances.occlusions=[{start_s: 1.5, duration_s: 1, density: 1}]");
  // The centre error on the last frame vision does not support.
  auto errorAtReturn = [](const FeedbackRun& r) {
    double mm = 0;
    for (size_t i = 0; i < r.est.size(); ++i)
      if (r.est[i].status != TrackingStatus::kTracking)
        mm = centreDistanceMm(r.est[i].T_w_c, r.truth[i]);
    return mm;
  };
  const FeedbackRun held =
      run(o, Variant::kV3, nullptr, [](OdometryOptions* p) { p->insertion_rate_tau_s = 0; });
  const FeedbackRun carried = run(o, Variant::kV3, nullptr);
  std::printf("centre error after 1 s of occlusion at ~5 mm/s: %.3f mm held, %.3f mm carried\n",
              errorAtReturn(held), errorAtReturn(carried));
  // 4.95 and 2.91 mm when written: the rate decays over the 1 s coast, so ~40 % of the hand's
  // motion is still missed (a short coast, because a real hand may stop).
  EXPECT_GT(errorAtReturn(held), 3.0);
  EXPECT_LT(errorAtReturn(carried), 0.75 * errorAtReturn(held));
}
