// End to end: the odometry on short simulated sequences (rendered in memory), against the
// exact ground truth.
#include <gtest/gtest.h>

#include <cstdio>
#include <deque>
#include <limits>
#include <map>
#include <thread>

#include "core/odometry/odometry.h"
#include "core/rt/helper.h"
#include "core/sim/export.h"
#include "core/sim/simulator.h"
#include "tests/support/feed_simulator.h"

using namespace trocar;

namespace {

struct RunResult {
  double ate_mm = 0, rot_deg = 0, max_tracking_err_mm = 0, tracked_fraction = 0;
  std::map<TrackingStatus, int> counts;
  std::map<Rejection, int> rejections;  ///< of the frames not tracking, after initialisation
  Eigen::Vector3d trocar = Eigen::Vector3d::Zero();
  bool trocar_trusted = false;
};

RunResult run(const std::string& scenario, Variant v, std::vector<std::string> overrides = {}) {
  overrides.insert(overrides.begin(), {"camera.width=640", "camera.height=360"});
  Simulator sim(loadScenario(scenario, overrides));
  OdometryOptions opt;
  opt.variant = v;
  Odometry odo(calibrationOf(sim), opt);
  odo.expectIr(true);
  RunResult r;
  double se = 0, sr = 0;
  int n = 0;
  StereoFrame frame;
  auto process = [&](int64_t k) {
    sim.renderFrame(k, frame);
    const OdometryEstimate e = odo.process(frame);
    ++r.counts[e.status];
    if (e.status == TrackingStatus::kInitialising) return;
    if (e.status == TrackingStatus::kTracking) {
      EXPECT_EQ(e.rejection, Rejection::kNone);
    } else {
      ++r.rejections[e.rejection];
    }
    const SE3d truth = sim.T_w_c(frame.t_ns);
    const double err = (e.T_w_c.translation() - truth.translation()).norm() * 1e3;
    se += err * err;
    sr += std::pow(ominus(truth.so3(), e.T_w_c.so3()).norm() * 180 / M_PI, 2);
    ++n;
    if (e.status == TrackingStatus::kTracking)
      r.max_tracking_err_mm = std::max(r.max_tracking_err_mm, err);
    r.trocar = e.p_w_trocar;
    r.trocar_trusted = e.trocar_trusted;
  };
  testing_support::feedSimulator(sim, odo, process);
  r.ate_mm = std::sqrt(se / std::max(1, n));
  r.rot_deg = std::sqrt(sr / std::max(1, n));
  r.tracked_fraction = static_cast<double>(r.counts[TrackingStatus::kTracking]) / sim.frameCount();
  return r;
}

std::string describe(const RunResult& r) {
  return "ATE " + std::to_string(r.ate_mm) + " mm, rot " + std::to_string(r.rot_deg) +
         " deg, tracked " + std::to_string(r.tracked_fraction) + ", worst tracking " +
         std::to_string(r.max_tracking_err_mm) + " mm";
}

}  // namespace

TEST(Odometry, V4TracksASweepWithinMillimetres) {
  const RunResult r = run("sweep", Variant::kV4, {"duration_s=8", "seed=11"});
  std::printf("sweep V4: %s\n", describe(r).c_str());
  EXPECT_LT(r.ate_mm, 1.5) << describe(r);
  EXPECT_LT(r.rot_deg, 0.7) << describe(r);
  EXPECT_GT(r.tracked_fraction, 0.99) << describe(r);
  EXPECT_LT(r.max_tracking_err_mm, 3.0) << describe(r);
}

TEST(Odometry, FullOcclusionIsBridgedByTheImuAndReportedDegraded) {
  const RunResult r = run("occlusion", Variant::kV3, {"duration_s=6", "seed=12"});
  // The 1 s occlusion (60 frames) cannot be tracked by vision.
  std::printf("occlusion V3: %s\n", describe(r).c_str());
  EXPECT_GE(r.counts.at(TrackingStatus::kDegraded), 40) << describe(r);
  // Each says why: in the dark, too few landmarks are tracked (or too few agree on a pose).
  const auto n = [&](Rejection k) { return r.rejections.count(k) ? r.rejections.at(k) : 0; };
  EXPECT_EQ(n(Rejection::kNone), 0);
  EXPECT_GE(n(Rejection::kFewTracks) + n(Rejection::kPnp), 40);
  EXPECT_LT(r.ate_mm, 2.0) << describe(r);
  EXPECT_LT(r.max_tracking_err_mm, 3.0) << describe(r);
}

TEST(Odometry, VariantsOrderAsInThePaper) {
  // Insertion changes are invisible to gyro-only tracking (V1); vision + IMU + constraint (V3)
  // sees them.
  const RunResult v1 = run("insertion", Variant::kV1, {"duration_s=8", "seed=13"});
  const RunResult v3 = run("insertion", Variant::kV3, {"duration_s=8", "seed=13"});
  EXPECT_LT(v3.ate_mm * 3, v1.ate_mm) << "V1 " << describe(v1) << " / V3 " << describe(v3);
  // V1 never claims vision support after the initial (IR) pose.
  EXPECT_LE(
      v1.counts.count(TrackingStatus::kTracking) ? v1.counts.at(TrackingStatus::kTracking) : 0, 1);
  std::printf("insertion V1: %s\ninsertion V3: %s\n", describe(v1).c_str(), describe(v3).c_str());
}

TEST(Odometry, AnImuGapAndNanSamplesDegradeNeverCrash) {
  Simulator sim(loadScenario("sweep", {"camera.width=640", "camera.height=360", "duration_s=4"}));
  Odometry odo(calibrationOf(sim), OdometryOptions{});
  odo.expectIr(true);
  const int64_t t0 = sim.scenario().start_time_ns;
  const auto in_gap = [&](int64_t t) { return t > t0 + 2'000'000'000 && t < t0 + 2'300'000'000; };
  std::map<TrackingStatus, int> during, after;
  double worst_after_mm = 0;
  StereoFrame frame;
  auto process = [&](int64_t k) {
    sim.renderFrame(k, frame);
    const OdometryEstimate e = odo.process(frame);
    const int64_t t = frame.t_ns;
    if (in_gap(t)) ++during[e.status];
    if (t > t0 + 2'600'000'000) {
      ++after[e.status];
      worst_after_mm = std::max(worst_after_mm,
                                (e.T_w_c.translation() - sim.T_w_c(t).translation()).norm() * 1e3);
    }
  };
  SimEvent ev;
  std::deque<int64_t> queue;
  int nan_sent = 0;
  while (sim.next(ev)) {
    if (ev.kind == SimEvent::Kind::kImu) {
      if (in_gap(ev.t_ns)) continue;  // 300 ms without IMU
      if (nan_sent < 20 && ev.t_ns > t0 + 1'000'000'000) {
        ImuSample bad = ev.imu;
        bad.gyro_i.x() = std::numeric_limits<double>::quiet_NaN();
        odo.addImu(bad);  // dropped and counted, the good one follows
        ++nan_sent;
      }
      odo.addImu(ev.imu);
    }
    if (ev.kind == SimEvent::Kind::kMag) odo.addMag(ev.mag);
    if (ev.kind == SimEvent::Kind::kIr) odo.addIr(ev.ir);
    if (ev.kind == SimEvent::Kind::kFrame) queue.push_back(ev.index);
    // A frame in the gap never becomes ready: a live caller gives up waiting (the daemon does
    // after 30 ms); here, once the next IMU sample after it has been seen.
    while (!queue.empty() &&
           (odo.ready(sim.frameTime(queue.front())) ||
            (in_gap(sim.frameTime(queue.front())) && ev.t_ns > sim.frameTime(queue.front()))))
      process(queue.front()), queue.pop_front();
  }
  for (int64_t k : queue) process(k);
  int gap_frames = 0;
  for (const auto& [s, n] : during) gap_frames += n;
  std::printf(
      "IMU gap: %d frames (tracking %d, degraded %d, lost %d); after: tracking %d of "
      "%d, worst %.2f mm\n",
      gap_frames, during[TrackingStatus::kTracking], during[TrackingStatus::kDegraded],
      during[TrackingStatus::kLost], after[TrackingStatus::kTracking],
      after[TrackingStatus::kTracking] + after[TrackingStatus::kDegraded] +
          after[TrackingStatus::kLost],
      worst_after_mm);
  EXPECT_GT(gap_frames, 15);
  EXPECT_EQ(after[TrackingStatus::kDegraded] + after[TrackingStatus::kLost], 0);
  EXPECT_LT(worst_after_mm, 3.0);
}

// The right eye tracked on a helper thread while the left is tracked on the odometry's (and,
// in process(), a keyframe's left features detected there while the right's are detected
// here): the same estimates and keyframe records bit for bit, as the two eyes touch no
// common state. A
// helper that never serves (its thread gone) costs the step the pickup time and no result:
// every eye is taken back and tracked by the odometry itself, and nothing hangs.
TEST(Odometry, TheRightEyeOnAHelperGivesTheSameEstimatesBitForBit) {
  Simulator sim(loadScenario("sweep", {"camera.width=640", "camera.height=360", "duration_s=3"}));
  OdometryOptions opt;
  opt.variant = Variant::kV4;
  Odometry serial(calibrationOf(sim), opt), helped(calibrationOf(sim), opt),
      orphaned(calibrationOf(sim), opt);
  Helper helper, dead;
  std::thread serving([&] { helper.serve(); });
  helped.useHelper(&helper);
  orphaned.useHelper(&dead);
  Odometry* all[] = {&serial, &helped, &orphaned};
  for (Odometry* o : all) o->expectIr(true);
  StereoFrame frame;
  KeyframeRecord records[3];
  int frames = 0, keyframes = 0;
  auto process = [&](int64_t k) {
    sim.renderFrame(k, frame);
    OdometryEstimate e[3];
    for (int i = 0; i < 3; ++i) e[i] = all[i]->process(frame);
    for (int i = 1; i < 3; ++i) {
      ASSERT_EQ(e[i].status, e[0].status) << "frame " << k << ", odometry " << i;
      ASSERT_EQ(e[i].tracked, e[0].tracked) << "frame " << k;
      ASSERT_EQ(e[i].quality, e[0].quality) << "frame " << k;
      ASSERT_TRUE(e[i].T_w_c.matrix() == e[0].T_w_c.matrix()) << "frame " << k;
    }
    bool took[3];
    for (int i = 0; i < 3; ++i) took[i] = all[i]->takeKeyframeRecord(&records[i]);
    for (int i = 1; i < 3; ++i) {
      ASSERT_EQ(took[i], took[0]) << "frame " << k;
      if (!took[0]) continue;
      ASSERT_EQ(records[i].observed.size(), records[0].observed.size());
      ASSERT_EQ(records[i].created.size(), records[0].created.size());
      for (size_t j = 0; j < records[0].created.size(); ++j)
        ASSERT_TRUE(records[i].created[j].x_c == records[0].created[j].x_c);
    }
    ++frames;
    keyframes += took[0];
  };
  // One stream of sensors for all three.
  std::deque<int64_t> queue;
  SimEvent ev;
  auto ready = [&](int64_t t) { return serial.ready(t) && helped.ready(t) && orphaned.ready(t); };
  while (sim.next(ev)) {
    for (Odometry* o : all) {
      if (ev.kind == SimEvent::Kind::kImu) o->addImu(ev.imu);
      if (ev.kind == SimEvent::Kind::kMag) o->addMag(ev.mag);
      if (ev.kind == SimEvent::Kind::kIr) o->addIr(ev.ir);
    }
    if (ev.kind == SimEvent::Kind::kFrame) queue.push_back(ev.index);
    while (!queue.empty() && ready(sim.frameTime(queue.front())))
      process(queue.front()), queue.pop_front();
  }
  for (int64_t k : queue) process(k);
  helper.stop();
  serving.join();
  EXPECT_GT(frames, 150);
  EXPECT_GT(keyframes, 2);
  EXPECT_GT(helper.served(), 0u);
  EXPECT_EQ(dead.served(), 0u);
  EXPECT_GT(orphaned.eyesTakenBack(), 150u);
  EXPECT_EQ(serial.eyesTakenBack(), 0u);
}
