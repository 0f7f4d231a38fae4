// One odometry step on 1080p stereo pairs (images preloaded: rendering and decoding are not
// the odometry's cost), on one core. Prints, in ms:
//   step_*      Odometry::track(), every frame: what the daemon's real-time thread runs
//               (frames that merge a keyframe's new landmarks included)
//   keyframe_*  track() + runKeyframeJob() of keyframe frames: the whole synchronous cost,
//               as process() pays it (the daemon runs the job on its matcher thread)
#include <benchmark/benchmark.h>

#include <algorithm>
#include <chrono>
#include <vector>

#include "core/odometry/odometry.h"
#include "core/sim/export.h"
#include "core/sim/scenario.h"
#include "core/sim/simulator.h"

namespace {

using namespace trocar;

double pct(std::vector<double> v, double p) {
  if (v.empty()) return 0;
  std::sort(v.begin(), v.end());
  return v[std::min(v.size() - 1, static_cast<size_t>(p * (v.size() - 1) + 0.5))];
}

void BM_OdometryStep1080p(benchmark::State& state) {
  constexpr int kFrames = 180;  // 3 s of sweep, ~2 MB per image
  Simulator sim(loadScenario("sweep", {"duration_s=4"}));
  std::vector<StereoFrame> frames(kFrames);
  for (int k = 0; k < kFrames; ++k) sim.renderFrame(k, frames[k]);
  std::vector<SimEvent> imu;
  SimEvent e;
  while (sim.next(e))
    if (e.kind != SimEvent::Kind::kFrame) imu.push_back(e);
  std::vector<double> all, key, inliers;
  for (auto _ : state) {
    Odometry odo(calibrationOf(sim), OdometryOptions{});
    odo.expectIr(true);
    for (const SimEvent& s : imu) {
      if (s.kind == SimEvent::Kind::kImu) odo.addImu(s.imu);
      if (s.kind == SimEvent::Kind::kIr) odo.addIr(s.ir);
      if (s.kind == SimEvent::Kind::kMag) odo.addMag(s.mag);
    }
    for (const StereoFrame& f : frames) {
      const auto t0 = std::chrono::steady_clock::now();
      const OdometryEstimate est = odo.track(f);
      const auto t1 = std::chrono::steady_clock::now();
      if (est.keyframe) odo.runKeyframeJob();
      const auto t2 = std::chrono::steady_clock::now();
      if (est.status == TrackingStatus::kInitialising) continue;
      all.push_back(std::chrono::duration<double, std::milli>(t1 - t0).count());
      inliers.push_back(est.tracked);
      if (est.keyframe) key.push_back(std::chrono::duration<double, std::milli>(t2 - t0).count());
    }
  }
  state.counters["step_median_ms"] = pct(all, 0.5);
  state.counters["step_p99_ms"] = pct(all, 0.99);
  state.counters["step_max_ms"] = pct(all, 1.0);
  state.counters["keyframe_median_ms"] = pct(key, 0.5);
  state.counters["keyframe_p99_ms"] = pct(key, 0.99);
  state.counters["keyframes"] = static_cast<double>(key.size());
  state.counters["inliers_median"] = pct(inliers, 0.5);
}

BENCHMARK(BM_OdometryStep1080p)->Unit(benchmark::kMillisecond)->Iterations(3);

}  // namespace
