// One odometry step on 1080p stereo pairs (images preloaded: rendering and decoding are not
// the odometry's cost), on one core. Prints, in ms:
//   step_*      Odometry::track(), every frame: what the daemon's real-time thread runs
//               (frames that merge a keyframe's new landmarks included), and with optimise:1
//               the correction it applies between two frames
//   keyframe_*  track() + runKeyframeJob() of keyframe frames: the whole synchronous cost,
//               as process() pays it (the daemon runs the job on its matcher thread)
// optimise:1 runs the windowed optimisation beside it as trocard does (daemon/daemon.cpp's
// keyframe thread: records through the KeyframeHandoff, corrections back through the
// latest-wins mailbox, nice 10): with trocard's trigger (a window every 10 keyframes) and with
// a window at every keyframe (trigger:1, ten times the load). Issue 10's target: step p99
// within 10 % of optimise:0's, from one run.
#include <benchmark/benchmark.h>
#include <sys/resource.h>
#include <sys/syscall.h>
#include <unistd.h>

#include <algorithm>
#include <atomic>
#include <chrono>
#include <memory>
#include <thread>
#include <vector>

#include "core/odometry/odometry.h"
#include "core/optimization/keyframe_optimizer.h"
#include "core/rt/helper.h"
#include "core/rt/latest.h"
#include "core/sim/export.h"
#include "core/sim/scenario.h"
#include "core/sim/simulator.h"
#include "daemon/keyframe_handoff.h"

namespace {

using namespace trocar;

double pct(std::vector<double> v, double p) {
  if (v.empty()) return 0;
  std::sort(v.begin(), v.end());
  return v[std::min(v.size() - 1, static_cast<size_t>(p * (v.size() - 1) + 0.5))];
}

// The keyframe thread of trocard, reduced to what touches the odometry: records in, windows
// solved, corrections out.
class BackgroundWindows {
 public:
  BackgroundWindows(const SequenceCalibration& calib, const std::vector<SimEvent>& sensors,
                    int trigger)
      : handoff_(16, 600), optimiser_(calib, options(trigger)) {
    for (const SimEvent& s : sensors) {
      if (s.kind == SimEvent::Kind::kImu) optimiser_.addImu(s.imu);
      if (s.kind == SimEvent::Kind::kMag) optimiser_.addMag(s.mag);
    }
    thread_ = std::thread([this] { loop(); });
  }
  ~BackgroundWindows() { finish(); }
  /// Solves what is still handed off, then stops the thread.
  void finish() {
    stop_ = true;
    if (thread_.joinable()) thread_.join();
  }
  /// Real-time side, between two frames: the newest correction, if one came.
  void apply(Odometry& odo) {
    if (const MapCorrection* c = mailbox_.take()) odo.applyCorrection(*c);
  }
  /// Real-time side, after a frame: a complete keyframe record goes to the thread.
  void handOff(Odometry& odo) {
    uint32_t i = 0;
    KeyframeRecord* slot = handoff_.acquire(&i);
    if (!slot) return;
    odo.takeKeyframeRecord(slot);
    handoff_.send(i);
  }
  uint64_t windowsSolved() const { return solved_.load(); }
  const KeyframeOptimizerStats& stats() const { return optimiser_.stats(); }  // after finish()

 private:
  static KeyframeOptimizerOptions options(int trigger) {
    KeyframeOptimizerOptions o;
    o.window.trigger = trigger;
    return o;
  }
  void loop() {
    setpriority(PRIO_PROCESS, static_cast<id_t>(syscall(SYS_gettid)), 10);
    while (!stop_ || !handoff_.empty()) {
      uint32_t i = 0;
      const KeyframeRecord* k = handoff_.receive(&i);
      if (!k) {
        std::this_thread::sleep_for(std::chrono::milliseconds(1));
        continue;
      }
      if (optimiser_.process(*k, &mailbox_.back())) {
        mailbox_.publish();
        solved_.fetch_add(1);
      }
      handoff_.release(i);
    }
  }
  KeyframeHandoff handoff_;
  CorrectionMailbox mailbox_;
  KeyframeOptimizer optimiser_;
  std::atomic<bool> stop_{false};
  std::atomic<uint64_t> solved_{0};
  std::thread thread_;
};

// 10 s of sweep (~20 keyframes: windows from the tenth), rendered once for both arguments.
struct Recording {
  static constexpr int kFrames = 600;
  Simulator sim{loadScenario("sweep", {"duration_s=11"})};
  std::vector<StereoFrame> frames;  // ~4 MB each
  std::vector<SimEvent> sensors;
  Recording() : frames(kFrames) {
    for (int k = 0; k < kFrames; ++k) sim.renderFrame(k, frames[k]);
    SimEvent e;
    while (sim.next(e))
      if (e.kind != SimEvent::Kind::kFrame) sensors.push_back(e);
  }
};

const Recording& recording() {
  static const Recording r;
  return r;
}

// What one pass over the recording measured, per frame (ms) once tracking has started.
struct StepTimes {
  std::vector<double> all, track, apply, key, inliers, merge, plain;
  std::vector<double> solve_ms;  // the windows'
  uint64_t windows = 0;

  void add(const OdometryEstimate& est, bool merged, double apply_ms, double track_ms,
           double keyframe_ms) {
    const double step_ms = apply_ms + track_ms;
    all.push_back(step_ms);
    track.push_back(track_ms);
    apply.push_back(apply_ms);
    inliers.push_back(est.tracked);
    if (est.keyframe) key.push_back(step_ms + keyframe_ms);
    // The frame that merged a keyframe's points (its record is complete after it), and the
    // frames that neither decided nor merged a keyframe: where the tail comes from.
    if (merged) merge.push_back(step_ms);
    if (!merged && !est.keyframe) plain.push_back(step_ms);
  }
  void report(benchmark::State& state) const {
    state.counters["step_median_ms"] = pct(all, 0.5);
    state.counters["step_p99_ms"] = pct(all, 0.99);
    state.counters["step_max_ms"] = pct(all, 1.0);
    state.counters["track_p99_ms"] = pct(track, 0.99);
    state.counters["apply_max_ms"] = pct(apply, 1.0);
    state.counters["keyframe_median_ms"] = pct(key, 0.5);
    state.counters["keyframe_p99_ms"] = pct(key, 0.99);
    state.counters["keyframes"] = static_cast<double>(key.size());
    state.counters["merge_p99_ms"] = pct(merge, 0.99);
    state.counters["plain_p99_ms"] = pct(plain, 0.99);
    state.counters["plain_p95_ms"] = pct(plain, 0.95);
    state.counters["inliers_median"] = pct(inliers, 0.5);
    state.counters["windows_solved"] = static_cast<double>(windows);
    state.counters["window_median_ms"] = pct(solve_ms, 0.5);
  }
};

double msBetween(std::chrono::steady_clock::time_point a, std::chrono::steady_clock::time_point b) {
  return std::chrono::duration<double, std::milli>(b - a).count();
}

// The recording once through a fresh odometry, as trocard's odometry thread steps it (with
// windows solved on a background thread when optimise).
void stepThrough(const Recording& rec, bool optimise, int trigger, Helper* helper, StepTimes* t) {
  OdometryOptions oo;
  oo.optimise = optimise;
  Odometry odo(calibrationOf(rec.sim), oo);
  odo.expectIr(true);
  if (helper) odo.useHelper(helper);
  for (const SimEvent& s : rec.sensors) {
    if (s.kind == SimEvent::Kind::kImu) odo.addImu(s.imu);
    if (s.kind == SimEvent::Kind::kIr) odo.addIr(s.ir);
    if (s.kind == SimEvent::Kind::kMag) odo.addMag(s.mag);
  }
  auto background =
      optimise ? std::make_unique<BackgroundWindows>(calibrationOf(rec.sim), rec.sensors, trigger)
               : nullptr;
  KeyframeRecord scratch;  // optimise:0 takes the records too, and drops them
  for (const StereoFrame& f : rec.frames) {
    const auto t0 = std::chrono::steady_clock::now();
    if (background) background->apply(odo);
    const auto ta = std::chrono::steady_clock::now();
    const OdometryEstimate est = odo.track(f);
    const auto t1 = std::chrono::steady_clock::now();
    if (est.keyframe) odo.runKeyframeJob(helper);  // as process()
    const auto t2 = std::chrono::steady_clock::now();
    const bool merged = odo.keyframeRecordReady() && !est.keyframe;
    if (odo.keyframeRecordReady()) {
      if (background)
        background->handOff(odo);
      else
        odo.takeKeyframeRecord(&scratch);
    }
    if (est.status == TrackingStatus::kInitialising) continue;
    t->add(est, merged, msBetween(t0, ta), msBetween(ta, t1), msBetween(t1, t2));
  }
  if (background) {
    background->finish();
    t->windows += background->windowsSolved();
    const std::vector<double>& ms = background->stats().solve_ms;
    t->solve_ms.insert(t->solve_ms.end(), ms.begin(), ms.end());
  }
}

void BM_OdometryStep1080p(benchmark::State& state) {
  const bool optimise = state.range(0) != 0;
  const int trigger = static_cast<int>(state.range(1));
  // helper:1 tracks the right eye on a second thread, as trocard does (threads.eye_helper).
  const bool use_helper = state.range(2) != 0;
  Helper helper;
  std::thread helper_thread;
  if (use_helper) helper_thread = std::thread([&] { helper.serve(); });
  const Recording& rec = recording();
  StepTimes t;
  for (auto _ : state) stepThrough(rec, optimise, trigger, use_helper ? &helper : nullptr, &t);
  t.report(state);
  if (use_helper) {
    helper.stop();
    helper_thread.join();
    state.counters["eyes_taken_back"] = static_cast<double>(helper.takenBack());
  }
}

BENCHMARK(BM_OdometryStep1080p)
    ->ArgNames({"optimise", "trigger", "helper"})
    ->Args({0, 10, 0})
    ->Args({0, 10, 1})
    ->Args({1, 10, 0})  // trocard's: a window every 10 keyframes
    ->Args({1, 10, 1})
    ->Args({1, 1, 0})  // a window at every keyframe
    ->Unit(benchmark::kMillisecond)
    ->Iterations(3);

}  // namespace
