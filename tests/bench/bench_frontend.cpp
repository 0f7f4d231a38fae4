// The odometry front end on 1080p: LK tracking of 200 points in both cameras per frame, and
// stereo matching of a keyframe. Images are rendered once, outside the timed loops.
#include <benchmark/benchmark.h>

#include <opencv2/imgproc.hpp>
#include <thread>
#include <vector>

#include "core/frontend/lk_tracker.h"
#include "core/frontend/stereo_matcher.h"
#include "core/rt/helper.h"
#include "core/sim/scenario.h"
#include "core/sim/simulator.h"

namespace {

using trocar::ImageU8;

struct Frames {
  trocar::Simulator sim{trocar::loadScenario("sweep", {"duration_s=5"})};
  trocar::StereoFrame a, b;
  Frames() {
    sim.renderFrame(120, a);
    sim.renderFrame(121, b);
  }
};

const Frames& frames() {
  static const Frames f;
  return f;
}

std::vector<Eigen::Vector2f> corners(const ImageU8& im, int n) {
  const cv::Mat m(im.height, im.width, CV_8UC1, im.data, static_cast<size_t>(im.stride));
  std::vector<cv::Point2f> c;
  cv::goodFeaturesToTrack(m, c, n, 0.01, 20);
  std::vector<Eigen::Vector2f> out;
  for (const auto& p : c) out.emplace_back(p.x, p.y);
  return out;
}

// Per iteration = per stereo frame: both cameras push a new image (CLAHE + pyramid) and track
// 200 points forward and backward.
void BM_LkTrack200Stereo1080p(benchmark::State& state) {
  const Frames& f = frames();
  const ImageU8* left[2] = {&f.a.left, &f.b.left};
  const ImageU8* right[2] = {&f.a.right, &f.b.right};
  const std::vector<Eigen::Vector2f> p0 = corners(f.a.left, 200), p1 = corners(f.a.right, 200);
  trocar::LkTracker lk0, lk1;
  lk0.push(f.a.left);
  lk1.push(f.a.right);
  std::vector<Eigen::Vector2f> c0, c1;
  std::vector<uint8_t> s0, s1;
  int k = 1;
  int64_t kept = 0, total = 0;
  for (auto _ : state) {
    lk0.push(*left[k]);
    lk1.push(*right[k]);
    c0 = p0;
    c1 = p1;
    lk0.track(p0, &c0, &s0);
    lk1.track(p1, &c1, &s1);
    for (uint8_t s : s0) kept += s;
    for (uint8_t s : s1) kept += s;
    total += static_cast<int64_t>(s0.size() + s1.size());
    k ^= 1;
  }
  state.counters["points"] = static_cast<double>(p0.size() + p1.size());
  state.counters["kept"] = total ? static_cast<double>(kept) / static_cast<double>(total) : 0.0;
}

// helper:1 detects the right image's features on a second thread (as Odometry::process does
// with its eye helper).
void BM_StereoMatch1080p(benchmark::State& state) {
  const Frames& f = frames();
  trocar::StereoMatcher matcher(f.sim.rig());
  trocar::Helper helper;
  std::thread helper_thread;
  const bool use_helper = state.range(0) != 0;
  if (use_helper) helper_thread = std::thread([&] { helper.serve(); });
  size_t n = 0;
  for (auto _ : state) {
    n = matcher.match(f.a.left, f.a.right, {}, use_helper ? &helper : nullptr).size();
    benchmark::DoNotOptimize(n);
  }
  state.counters["points"] = static_cast<double>(n);
  if (use_helper) {
    helper.stop();
    helper_thread.join();
    state.counters["taken_back"] = static_cast<double>(helper.takenBack());
  }
}

BENCHMARK(BM_LkTrack200Stereo1080p)->Unit(benchmark::kMillisecond)->MinTime(2.0);
BENCHMARK(BM_StereoMatch1080p)
    ->ArgName("helper")
    ->Arg(0)
    ->Arg(1)
    ->UseRealTime()
    ->Unit(benchmark::kMillisecond)
    ->MinTime(2.0);

}  // namespace

namespace {

// Undistorting a tracked pixel (per landmark per frame, for PnP).
void BM_Undistort1080p(benchmark::State& state) {
  const trocar::PinholeRadtan& cam = frames().sim.rig().cam0;
  std::vector<Eigen::Vector2d> u;
  for (int y = 20; y < cam.height; y += 97)
    for (int x = 20; x < cam.width; x += 101) u.emplace_back(x + 0.3, y + 0.7);
  size_t i = 0;
  Eigen::Vector2d xn;
  for (auto _ : state) {
    benchmark::DoNotOptimize(cam.undistort(u[i], &xn));
    i = i + 1 == u.size() ? 0 : i + 1;
  }
}
BENCHMARK(BM_Undistort1080p);

}  // namespace
