// The windowed optimisation fed by the odometry (core/optimization/window_builder.h): keyframe
// records and IMU samples from a simulated sequence with exact ground truth, windows of 10
// solved every 10 keyframes, keyframe poses against the truth before and after.
#include <gtest/gtest.h>

#include <cstdio>
#include <deque>
#include <functional>

#include "core/odometry/odometry.h"
#include "core/optimization/window_builder.h"
#include "core/optimization/window_optimizer.h"
#include "core/sim/export.h"
#include "core/sim/simulator.h"
#include "tests/support/feed_simulator.h"

using namespace trocar;

namespace {

constexpr double kDeg = M_PI / 180.0;

struct KeyframeErrors {
  double before_deg = 0, after_deg = 0, before_mm = 0, after_mm = 0;
  int keyframes = 0, windows = 0, solved = 0;
  std::vector<Eigen::Vector3d> bias, bias_true;
};

std::string fmtVec(const Eigen::Vector3d& v) {
  char buf[96];
  std::snprintf(buf, sizeof(buf), "(%.4f, %.4f, %.4f)", v.x(), v.y(), v.z());
  return buf;
}

// V3 over a simulated sweep (the IR tracker starts it), its keyframes and IMU samples going to
// a window builder.
struct V3Windows {
  explicit V3Windows(const std::vector<std::string>& overrides)
      : sim(loadScenario("sweep", overrides)),
        calib(calibrationOf(sim)),
        odo(calib,
            [] {
              OdometryOptions o;
              o.variant = Variant::kV3;
              // Every keyframe from the first to the builder (the IR alignment holds records
              // back for its first second): the windows' figures below are of the whole run.
              o.ir_align_s = 0;
              return o;
            }()),
        builder(calib, WindowBuilderOptions{}) {
    odo.expectIr(true);
  }
  void feed(const std::function<void(int64_t)>& process) {
    testing_support::feedSimulator(sim, odo, process, [&](const SimEvent& ev) {
      if (ev.kind == SimEvent::Kind::kImu) builder.addImu(ev.imu);
      if (ev.kind == SimEvent::Kind::kMag) builder.addMag(ev.mag);
    });
  }
  /// Frame k through the odometry and its keyframe record, if it made one (took_record), to
  /// the builder: true when that made a window due, built into `window`.
  bool step(int64_t k) {
    sim.renderFrame(k, frame);
    odo.process(frame);
    took_record = odo.takeKeyframeRecord(&record);
    if (!took_record) return false;
    builder.addKeyframe(record);
    if (!builder.due()) return false;
    window = builder.build();
    return true;
  }
  Simulator sim;
  SequenceCalibration calib;
  Odometry odo;
  WindowBuilder builder;
  StereoFrame frame;
  KeyframeRecord record;
  bool took_record = false;
  Window window;
};

KeyframeErrors runWindows(const std::vector<std::string>& overrides, const WindowOptions& wo) {
  V3Windows run(overrides);
  Simulator& sim = run.sim;
  const SequenceCalibration& calib = run.calib;
  WindowBuilder& builder = run.builder;
  const WindowOptimizer optimizer(calib.rig, calib.constraint, wo);
  std::vector<KeyframeRecord> records;
  KeyframeErrors e;
  auto process = [&](int64_t k) {
    const bool due = run.step(k);
    if (run.took_record) records.push_back(run.record);
    if (!due) return;
    const Window& w = run.window;
    const WindowResult r = optimizer.process(w);
    ++e.windows;
    e.solved += r.ok;
    builder.apply(w, r);
  };
  run.feed(process);
  // Keyframes that windows have covered: all but the newest, not yet in a window.
  double sb = 0, sa = 0, tb = 0, ta = 0;
  for (const KeyframeRecord& k : records) {
    SE3d T;
    if (!builder.pose(k.index, &T) || k.index >= builder.keyframes() - 10) continue;
    const SE3d truth = sim.T_w_c(k.t_ns).inverse();
    sb += std::pow(ominus(truth.so3(), k.T_c_w.so3()).norm() / kDeg, 2);
    sa += std::pow(ominus(truth.so3(), T.so3()).norm() / kDeg, 2);
    tb += (k.T_c_w.inverse().translation() - truth.inverse().translation()).squaredNorm() * 1e6;
    ta += (T.inverse().translation() - truth.inverse().translation()).squaredNorm() * 1e6;
    ++e.keyframes;
  }
  const double n = std::max(1, e.keyframes);
  e.before_deg = std::sqrt(sb / n), e.after_deg = std::sqrt(sa / n);
  e.before_mm = std::sqrt(tb / n), e.after_mm = std::sqrt(ta / n);
  e.bias = builder.bias();
  for (const SimImu& m : sim.imus()) e.bias_true.push_back(m.intrinsics.b_g);
  return e;
}

std::string describe(const KeyframeErrors& e) {
  char buf[256];
  std::snprintf(buf, sizeof(buf),
                "%d keyframes, %d/%d windows solved: rotation RMS %.4f -> %.4f deg, camera "
                "centre RMS %.3f -> %.3f mm",
                e.keyframes, e.solved, e.windows, e.before_deg, e.after_deg, e.before_mm,
                e.after_mm);
  return buf;
}

}  // namespace

// Under the paper's weights (1/N per type) and with every residual whitened alone.
class WindowBuilderWeights : public testing::TestWithParam<bool> {};
INSTANTIATE_TEST_SUITE_P(NormaliseCounts, WindowBuilderWeights, testing::Bool());

TEST_P(WindowBuilderWeights, WindowsOfTheOdometrysKeyframesSolveAndRecoverAGyroBias) {
  WindowOptions wo;
  wo.var_gyro = 1e-6;  // the simulator's gyro: exact up to its bias (docs/optimization.md)
  wo.normalise_counts = GetParam();
  const KeyframeErrors e =
      runWindows({"camera.width=640", "camera.height=360", "duration_s=12", "seed=21",
                  "imu.calibration_gyro_bias_error_dps=[0.3,-0.3,0.2]"},
                 wo);
  std::printf("sweep, gyro calibration off by (0.3, -0.3, 0.2) deg/s, %s: %s\n",
              wo.normalise_counts ? "the paper's 1/N" : "whitened", describe(e).c_str());
  for (size_t b = 0; b < e.bias.size(); ++b)
    std::printf("  board %zu bias estimate %s, truth %s deg/s\n", b,
                fmtVec(e.bias[b] / kDeg).c_str(), fmtVec(e.bias_true[b] / kDeg).c_str());
  ASSERT_GE(e.windows, 2);
  EXPECT_EQ(e.solved, e.windows);
  // The odometry's keyframes carry the bias error (0.8° RMS here); the windows take most of it
  // out (0.22° under 1/N, 0.12° whitened when this was written) ...
  EXPECT_LT(e.after_deg, 0.5 * e.before_deg) << describe(e);
  // ... and estimate each board's bias well within the calibration's 0.47 °/s error: whitened
  // within 0.1 °/s (0.04-0.05 measured); under 1/N, which holds the poses loosely, 0.14 since
  // the gyro's rate is linear between samples (0.03-0.09 when it was held from each sample to
  // the next: the same windows, a 2.3 ms lag less, another local fit of the loose poses).
  for (size_t b = 0; b < e.bias.size(); ++b)
    EXPECT_LT((e.bias[b] - e.bias_true[b]).norm() / kDeg, wo.normalise_counts ? 0.2 : 0.1)
        << "board " << b;
  if (wo.normalise_counts) {
    // Under 1/N a keyframe's hundreds of pixels weigh as one residual, and the pivot term
    // (Table II: σ 6.6 mm) holds the centre loosely: converged windows put it 1.1 -> 2.6 mm
    // (docs/optimization.md). At least it must not run away (a lagging IMU mean once put it
    // 6 mm off).
    EXPECT_LT(e.after_mm, 3.0 * e.before_mm) << describe(e);
  } else {
    // Whitened, the pixels place the centre: 1.1 -> 0.44 mm when this was written, 0.54 at
    // b11f941, and 0.73-0.77 after either of two small changes of the tracks, each alone
    // (the coarse LK levels' looser stop, the stereo refinement by the tracker's kernel): on
    // this short sequence the figure moves with which frames become keyframes (13-15), and
    // on 1080p sequences neither change moved V4 (docs/odometry.md). Not a run-away.
    EXPECT_LT(e.after_mm, 0.75 * e.before_mm) << describe(e);
    EXPECT_LT(e.after_deg, 0.25 * e.before_deg) << describe(e);
  }
}

namespace {

struct Fit {
  std::vector<double> anchor_px, other_px;  ///< |reprojection error| per observation
  double robust_sigma_px = 0;               ///< the solver's, over all observations
  /// Per window and board, the last interval's bias against the truth, °/s per axis of c0.
  std::vector<Eigen::Vector3d> bias_error_c_dps;
};

double median(std::vector<double> v) {
  if (v.empty()) return 0;
  std::nth_element(v.begin(), v.begin() + v.size() / 2, v.end());
  return v[v.size() / 2];
}

// Each window's keyframes held at the true poses, its landmarks solved: how well the
// odometry's observations (what it hands the window) fit a perfect trajectory.
Fit fitToTruth(const std::vector<std::string>& overrides) {
  V3Windows run(overrides);
  Simulator& sim = run.sim;
  const SequenceCalibration& calib = run.calib;
  WindowBuilder& builder = run.builder;
  WindowOptions wo;
  wo.max_iterations = 30;
  const WindowOptimizer optimizer(calib.rig, calib.constraint, wo);
  Fit fit;
  std::vector<double> sigmas;
  auto process = [&](int64_t k) {
    if (!run.step(k)) return;
    Window& w = run.window;
    for (WindowKeyframe& kf : w.keyframes) {
      kf.T_c_w = sim.T_w_c(kf.t_ns).inverse();
      kf.fixed = true;
    }
    const WindowResult r = optimizer.process(w);
    // Keep what the window found (at the true poses), as full does: its landmarks, and the
    // bias the next window preintegrates at.
    builder.apply(w, r);
    sigmas.push_back(std::sqrt(r.cost[int(ResidualType::kReprojection)].variance));
    if (r.ok && w.keyframes.size() >= 2) {
      const size_t last = w.keyframes.size() - 2;  // the last keyframe that starts an interval
      for (size_t b = 0; b < r.bias[last].size() && b < sim.imus().size(); ++b)
        fit.bias_error_c_dps.push_back(calib.imus[b].T_c_i.so3() *
                                       (r.bias[last][b] - sim.imus()[b].intrinsics.b_g) / kDeg);
    }
    const SE3d T_c1_c0 = calib.rig.T_c0_c1.inverse();
    for (const WindowObservation& o : w.observations) {
      const int a = w.landmarks[o.landmark].anchor;
      const Eigen::Vector3d p_c0 =
          w.keyframes[o.keyframe].T_c_w * (w.keyframes[a].T_c_w.inverse() * r.x_c[o.landmark]);
      Eigen::Vector2d u;
      const PinholeRadtan& cam = o.eye == 0 ? calib.rig.cam0 : calib.rig.cam1;
      if (!cam.project(o.eye == 0 ? p_c0 : Eigen::Vector3d(T_c1_c0 * p_c0), &u)) continue;
      (a == o.keyframe ? fit.anchor_px : fit.other_px).push_back((u - o.u).norm());
    }
  };
  run.feed(process);
  fit.robust_sigma_px = median(sigmas);
  return fit;
}

}  // namespace

// What the odometry hands the window must fit the true trajectory to about the pixel noise of
// its tracks: otherwise no weighting makes the window better than the odometry.
TEST(WindowBuilder, KeyframeObservationsFitTheTruePoses) {
  // The calibration's gyro bias off as in the bias tests: the bias must come from the gyro.
  const Fit f = fitToTruth({"camera.width=640", "camera.height=360", "duration_s=12", "seed=21",
                            "imu.calibration_gyro_bias_error_dps=[0.3,-0.3,0.2]"});
  std::printf(
      "at the true poses: robust sigma %.3f px; median |error| in the anchor %.3f px "
      "(%zu), in other keyframes %.3f px (%zu)\n",
      f.robust_sigma_px, median(f.anchor_px), f.anchor_px.size(), median(f.other_px),
      f.other_px.size());
  ASSERT_GT(f.other_px.size(), 500u);
  // 0.19 px, 0.14 px and 0.22 px when this was written: the tracks are good; a window solved
  // with the paper's weights leaves 1.6 px (docs/optimization.md), which is the weights.
  EXPECT_LT(f.robust_sigma_px, 0.4);
  EXPECT_LT(median(f.anchor_px), 0.3);
  EXPECT_LT(median(f.other_px), 0.4);
  // With the poses exact, only the gyro informs each board's bias, 0.47 °/s off in the
  // calibration. Its white noise (1.2e-4 rad/s/√Hz) leaves ~0.003-0.01 °/s over a window
  // (0.004 and 0.010 measured). A bias prior of σ 1 rad/s held the first window 0.025 °/s
  // off: under Table II's gyro weight (α = β / (N √Var), 9 intervals) it weighed 5 % of the
  // data, pulling that far towards the calibration.
  ASSERT_FALSE(f.bias_error_c_dps.empty());
  for (const Eigen::Vector3d& e : f.bias_error_c_dps) {
    std::printf("  bias error at the true poses (c0 axes): %+.4f %+.4f %+.4f deg/s\n", e.x(), e.y(),
                e.z());
    EXPECT_LT(e.norm(), 0.015);
  }
}
