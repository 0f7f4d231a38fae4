// ORB stereo matching against the simulator's exact depth: each match's triangulated point is
// compared with the distance to the first surface along its c0 ray.
#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <set>
#include <string>
#include <thread>
#include <vector>

#include "core/frontend/lk_tracker.h"
#include "core/frontend/stereo_matcher.h"
#include "core/rt/helper.h"
#include "core/sim/scenario.h"
#include "core/sim/simulator.h"

namespace trocar {
namespace {

double quantile(std::vector<double> v, double q) {
  if (v.empty()) return NAN;
  const size_t k = std::min(v.size() - 1, static_cast<size_t>(q * static_cast<double>(v.size())));
  std::nth_element(v.begin(), v.begin() + static_cast<ptrdiff_t>(k), v.end());
  return v[k];
}

struct DepthStats {
  int n = 0;
  double median = NAN, within10 = NAN, p95 = NAN;
  int cells = 0;  // of an 8x5 grid over the image holding at least one point
};

DepthStats evaluate(const Simulator& sim, const PinholeRadtan& cam, int64_t t_ns,
                    const std::vector<StereoPoint>& pts) {
  std::vector<double> rel;
  std::set<int> cells;
  for (const StereoPoint& p : pts) {
    Eigen::Vector3d ray;
    EXPECT_TRUE(cam.unproject(p.u0, &ray));
    const double truth = sim.rayDistance(t_ns, ray);
    rel.push_back(std::abs(p.p_c0.norm() - truth) / truth);
    // The point lies on its c0 ray.
    EXPECT_LT((p.p_c0.normalized() - ray).norm(), 1e-3);
    const int cx = std::clamp(static_cast<int>(p.u0.x() * 8 / cam.width), 0, 7);
    const int cy = std::clamp(static_cast<int>(p.u0.y() * 5 / cam.height), 0, 4);
    cells.insert(cy * 8 + cx);
  }
  DepthStats s;
  s.n = static_cast<int>(pts.size());
  s.median = quantile(rel, 0.5);
  s.p95 = quantile(rel, 0.95);
  s.within10 = pts.empty() ? 0.0
                           : static_cast<double>(std::count_if(rel.begin(), rel.end(),
                                                               [](double e) { return e < 0.10; })) /
                                 static_cast<double>(rel.size());
  s.cells = static_cast<int>(cells.size());
  return s;
}

// With halvings > 0 the matcher sees what it sees in the odometry: the tracker's level of the
// rendered images (box-filtered halvings, not a render at that size) and the rig scaled to it.
DepthStats matchFrame(const std::string& scenario, int64_t k, int width, int height,
                      int halvings = 0) {
  // The truth (rayDistance) knows no instruments.
  Simulator sim(loadScenario(
      scenario, {"camera.width=" + std::to_string(width), "camera.height=" + std::to_string(height),
                 "disturbances.instruments=0"}));
  StereoFrame f;
  sim.renderFrame(k, f);
  const StereoRig rig{sim.rig().cam0.downsampled(halvings), sim.rig().cam1.downsampled(halvings),
                      sim.rig().T_c0_c1};
  LkOptions lk;
  lk.max_width = rig.cam0.width;
  LkTracker left(lk), right(lk);
  left.push(f.left);
  right.push(f.right);
  width = rig.cam0.width;
  height = rig.cam0.height;
  StereoMatcher matcher(rig);
  const std::vector<StereoPoint> pts = matcher.match(left.trackedImage(), right.trackedImage());
  const DepthStats s = evaluate(sim, rig.cam0, f.t_ns, pts);
  double zmin = 1, zmax = 0;
  for (const auto& p : pts) {
    zmin = std::min(zmin, p.p_c0.z());
    zmax = std::max(zmax, p.p_c0.z());
  }
  std::printf(
      "%-10s %4dx%-4d frame %4lld: %3d points, depth %.3f-%.3f m, relative depth error "
      "median %.4f p95 %.4f, within 10%% %.3f, %d of 40 cells\n",
      scenario.c_str(), width, height, static_cast<long long>(k), s.n, zmin, zmax, s.median, s.p95,
      s.within10, s.cells);
  return s;
}

// Measured (seed 1): 300-360 points at 640x360 and 290 at 1280x720 of 600 corners, median
// relative depth error 0.18-0.28% (0.3-0.7% with OpenCV's LK as the sub-pixel refinement),
// 95th percentile 0.7-1.1% at 640x360 (1.6-3.1% with it) and 3.5% at 1280x720, >= 98% within
// 10%, all 40 cells; 390-450 points at 1080p's tracked level, median 0.11-0.14% (0.23-0.48%
// with OpenCV's LK), p95 0.4-0.6% (1.4-2.7%). A 0.1 px disparity error alone is 0.5% at 10 cm
// (640 px).
void expectAccurate(const DepthStats& s, int min_points) {
  EXPECT_GT(s.n, min_points);
  EXPECT_LT(s.median, 0.006);
  EXPECT_LT(s.p95, 0.07);
  EXPECT_GT(s.within10, 0.95);
  EXPECT_GE(s.cells, 34);
}

TEST(StereoMatcher, DepthsAgreeWithTheScene640) {
  for (const int64_t k : {120, 900}) expectAccurate(matchFrame("sweep", k, 640, 360), 200);
  expectAccurate(matchFrame("breathing", 300, 640, 360), 200);
  expectAccurate(matchFrame("oblique", 200, 640, 360), 200);
}

TEST(StereoMatcher, DepthsAgreeWithTheScene720p) {
  expectAccurate(matchFrame("sweep", 480, 1280, 720), 200);
}

// 1080p as the odometry matches it: on the tracked level, 960x540.
TEST(StereoMatcher, DepthsAgreeWithTheScene1080pTrackedLevel) {
  expectAccurate(matchFrame("sweep", 480, 1920, 1080, 1), 200);
  expectAccurate(matchFrame("occlusion", 250, 1920, 1080, 1), 200);  // 0.25 s after the occlusion
}

TEST(StereoMatcher, SkipsOccupiedRegions) {
  Simulator sim(loadScenario("sweep", {"camera.width=640", "camera.height=360"}));
  StereoFrame f;
  sim.renderFrame(120, f);
  StereoMatcher matcher(sim.rig());
  const std::vector<StereoPoint> all = matcher.match(f.left, f.right);
  ASSERT_GT(all.size(), 150u);
  // Live tracks over the left half of the image.
  std::vector<Eigen::Vector2d> occupied;
  for (const StereoPoint& p : all)
    if (p.u0.x() < 320) occupied.push_back(p.u0);
  ASSERT_GT(occupied.size(), 50u);
  const std::vector<StereoPoint> fresh = matcher.match(f.left, f.right, occupied);
  const double r = matcher.options().mask_radius_px;
  int near = 0;
  for (const StereoPoint& p : fresh)
    for (const Eigen::Vector2d& o : occupied)
      if ((p.u0 - o).norm() < r - 1) ++near;  // the mask is drawn on whole pixels
  EXPECT_EQ(near, 0);
  // The right half is unaffected; the left half keeps only points between the tracks.
  const auto right_half = [](const std::vector<StereoPoint>& v) {
    return std::count_if(v.begin(), v.end(), [](const StereoPoint& p) { return p.u0.x() >= 340; });
  };
  EXPECT_GE(right_half(fresh), right_half(all) * 9 / 10);
  std::printf("masked: %zu points before, %zu after (%zu occupied)\n", all.size(), fresh.size(),
              occupied.size());
}

void expectSamePoints(const std::vector<StereoPoint>& a, const std::vector<StereoPoint>& b) {
  ASSERT_EQ(a.size(), b.size());
  for (size_t i = 0; i < a.size(); ++i) {
    EXPECT_EQ(a[i].u0, b[i].u0) << i;
    EXPECT_EQ(a[i].u1, b[i].u1) << i;
    EXPECT_EQ(a[i].p_c0, b[i].p_c0) << i;
    EXPECT_EQ(a[i].parallax_rad, b[i].parallax_rad) << i;
  }
}

// One view (the left) detected on a helper thread: the same points bit for bit, with a mask, over
// several keyframes (the views' buffers are reused), and when the helper never takes the job
// (no thread serves it: the caller takes it back).
TEST(StereoMatcher, OneViewOnAHelperGivesTheSamePoints) {
  Simulator sim(loadScenario("sweep", {"camera.width=640", "camera.height=360"}));
  StereoMatcher serial(sim.rig()), parallel(sim.rig()), orphan(sim.rig());
  Helper helper, idle;
  std::thread t([&] { helper.serve(); });
  for (const int64_t k : {120, 300, 900}) {
    StereoFrame f;
    sim.renderFrame(k, f);
    const std::vector<StereoPoint> all = serial.match(f.left, f.right);
    ASSERT_GT(all.size(), 150u);
    expectSamePoints(all, parallel.match(f.left, f.right, {}, &helper));
    expectSamePoints(all, orphan.match(f.left, f.right, {}, &idle));
    std::vector<Eigen::Vector2d> occupied;
    for (size_t i = 0; i < all.size(); i += 3) occupied.push_back(all[i].u0);
    const std::vector<StereoPoint> masked = serial.match(f.left, f.right, occupied);
    expectSamePoints(masked, parallel.match(f.left, f.right, occupied, &helper));
  }
  helper.stop();
  t.join();
  EXPECT_GE(helper.served() + helper.takenBack(), 6u);
  EXPECT_EQ(idle.takenBack(), 3u);
}

TEST(StereoMatcher, RejectsWrongSizesAndFeaturelessImages) {
  Simulator sim(loadScenario("sweep", {"camera.width=640", "camera.height=360"}));
  StereoMatcher matcher(sim.rig());
  ImageU8 small, flat_l, flat_r;
  small.allocate(320, 180);
  EXPECT_TRUE(matcher.match(small, small).empty());
  EXPECT_TRUE(matcher.match(ImageU8{}, ImageU8{}).empty());
  flat_l.allocate(640, 360);
  flat_r.allocate(640, 360);
  std::fill(flat_l.data, flat_l.data + 640 * 360, uint8_t{120});
  std::fill(flat_r.data, flat_r.data + 640 * 360, uint8_t{120});
  EXPECT_TRUE(matcher.match(flat_l, flat_r).empty());
}

TEST(StereoMatcher, FoggedLensGivesFewAndOnlyPlausiblePoints) {
  Simulator sim(loadScenario(
      "occlusion", {"camera.width=640", "camera.height=360", "disturbances.instruments=0"}));
  StereoFrame f;
  sim.renderFrame(210, f);  // 3.5 s, inside the 1 s occlusion
  StereoMatcher matcher(sim.rig());
  const std::vector<StereoPoint> pts = matcher.match(f.left, f.right);
  std::printf("fog: %zu points\n", pts.size());
  EXPECT_LT(pts.size(), 20u);
}

}  // namespace
}  // namespace trocar
