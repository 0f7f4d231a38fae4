// Lucas-Kanade tracking against the simulator's exact optical flow: a pixel u of frame k is
// back-projected with the exact depth along its ray, moved with the exact poses into frame j and
// projected again.
#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <opencv2/imgproc.hpp>
#include <string>
#include <utility>
#include <vector>

#include "core/frontend/lk_tracker.h"
#include "core/sim/scenario.h"
#include "core/sim/simulator.h"

namespace trocar {
namespace {

cv::Mat mat(const ImageU8& im) {
  return cv::Mat(im.height, im.width, CV_8UC1, im.data, static_cast<size_t>(im.stride));
}

double quantile(std::vector<double> v, double q) {
  if (v.empty()) return NAN;
  const size_t k = std::min(v.size() - 1, static_cast<size_t>(q * static_cast<double>(v.size())));
  std::nth_element(v.begin(), v.begin() + static_cast<ptrdiff_t>(k), v.end());
  return v[k];
}

// Corners of an image, as the odometry would seed tracks.
std::vector<Eigen::Vector2f> corners(const ImageU8& im, int n) {
  std::vector<cv::Point2f> c;
  cv::goodFeaturesToTrack(mat(im), c, n, 0.01, 10);
  std::vector<Eigen::Vector2f> out;
  for (const auto& p : c) out.emplace_back(p.x, p.y);
  return out;
}

// Exact position in c0 of frame time t1 of what c0 sees at pixel u at time t0; false if it
// leaves the image or is hidden (another surface is nearer along the new ray).
bool trueFlow(const Simulator& sim, int64_t t0, int64_t t1, const Eigen::Vector2f& u,
              Eigen::Vector2d* u1) {
  const PinholeRadtan& cam = sim.rig().cam0;
  Eigen::Vector3d ray;
  if (!cam.unproject(u.cast<double>(), &ray)) return false;
  const Eigen::Vector3d p_w = sim.T_w_c(t0) * (sim.rayDistance(t0, ray) * ray);
  const Eigen::Vector3d p1 = sim.T_w_c(t1).inverse() * p_w;
  if (!cam.project(p1, u1, nullptr) || !cam.inImage(*u1, 2)) return false;
  return sim.rayDistance(t1, p1.normalized()) > p1.norm() - 1e-3;
}

struct FlowStats {
  int visible = 0;  // points with a valid, visible true position
  int tracked = 0;  // ... of which LK kept
  double median = NAN, p95 = NAN, max = NAN;
};

// Tracks corners of frame k0 into frame k1 of c0 (zero initial flow) and compares them with the
// true flow.
FlowStats trackFrames(const std::string& scenario, int64_t k0, int64_t k1,
                      const LkOptions& opt = {}) {
  // The truth (rayDistance) knows no instruments: leave them out of the accuracy runs.
  Simulator sim(loadScenario(
      scenario, {"camera.width=640", "camera.height=360", "disturbances.instruments=0"}));
  StereoFrame f0, f1;
  sim.renderFrame(k0, f0);
  sim.renderFrame(k1, f1);
  LkTracker lk(opt);
  EXPECT_TRUE(lk.push(f0.left));
  EXPECT_TRUE(lk.push(f1.left));
  const std::vector<Eigen::Vector2f> pts = corners(f0.left, 300);
  std::vector<Eigen::Vector2f> cur = pts;
  std::vector<uint8_t> status;
  lk.track(pts, &cur, &status);
  EXPECT_EQ(cur.size(), pts.size());
  EXPECT_EQ(status.size(), pts.size());
  FlowStats s;
  std::vector<double> err, flow;
  for (size_t i = 0; i < pts.size(); ++i) {
    Eigen::Vector2d truth;
    if (!trueFlow(sim, f0.t_ns, f1.t_ns, pts[i], &truth)) continue;
    ++s.visible;
    flow.push_back((truth - pts[i].cast<double>()).norm());
    if (!status[i]) continue;
    ++s.tracked;
    err.push_back((cur[i].cast<double>() - truth).norm());
  }
  s.median = quantile(err, 0.5);
  s.p95 = quantile(err, 0.95);
  s.max = err.empty() ? NAN : *std::max_element(err.begin(), err.end());
  std::printf(
      "%-12s %4lld -> %4lld: flow median %5.1f px, %3d visible, %3d tracked, error median "
      "%.3f p95 %.3f max %.2f px\n",
      scenario.c_str(), static_cast<long long>(k0), static_cast<long long>(k1), quantile(flow, 0.5),
      s.visible, s.tracked, s.median, s.p95, s.max);
  return s;
}

void expectAccurate(const FlowStats& s) {
  ASSERT_GT(s.visible, 150);
  EXPECT_GT(s.tracked, 0.8 * s.visible);
  EXPECT_LT(s.median, 0.2);
  EXPECT_LT(s.p95, 1.0);
}

TEST(LkTracker, FollowsTheTrueFlowOfASlowSweep) {
  expectAccurate(trackFrames("sweep", 120, 121));
  expectAccurate(trackFrames("sweep", 120, 122));
  expectAccurate(trackFrames("sweep", 600, 602));
}

TEST(LkTracker, FollowsTheTrueFlowOfAFastSwing) {
  // Peak of the first 44 deg swing (2.5-3.9 s): ~60 deg/s, ~8 px per frame at 640 px.
  expectAccurate(trackFrames("fast-lateral", 192, 193));
  expectAccurate(trackFrames("fast-lateral", 192, 194));
}

TEST(LkTracker, ForwardBackwardRejectsAFoggedFrame) {
  Simulator sim(loadScenario("occlusion", {"camera.width=640", "camera.height=360"}));
  const int64_t clear = 174, next = 175, fogged = 210;  // 2.9 s, 2.917 s, 3.5 s (fog: 3-4 s)
  ASSERT_LT(sim.seconds(sim.frameTime(clear)), 3.0);
  ASSERT_NEAR(sim.seconds(sim.frameTime(fogged)), 3.5, 0.02);
  StereoFrame a, b, c;
  sim.renderFrame(clear, a);
  sim.renderFrame(next, b);
  sim.renderFrame(fogged, c);
  const std::vector<Eigen::Vector2f> pts = corners(a.left, 300);
  ASSERT_GT(pts.size(), 150u);
  const auto trackedFraction = [&](const ImageU8& to) {
    LkTracker lk;
    lk.push(a.left);
    lk.push(to);
    std::vector<Eigen::Vector2f> cur = pts;
    std::vector<uint8_t> status;
    lk.track(pts, &cur, &status);
    return static_cast<double>(std::count(status.begin(), status.end(), 1)) /
           static_cast<double>(pts.size());
  };
  const double into_next = trackedFraction(b.left), into_fog = trackedFraction(c.left);
  std::printf("occlusion: tracked into the next frame %.3f, into the fog %.3f\n", into_next,
              into_fog);
  EXPECT_GT(into_next, 0.8);  // instruments cross the view: some points do move
  EXPECT_LT(into_fog, 0.05);
}

TEST(LkTracker, UsesThePredictionForLargeMotion) {
  // Four frames of the fast swing (~50 px): from zero flow many tracks are lost; from a
  // prediction 2 px off (what gyro + trocar constraint give) they are kept, and the backward
  // pass, started with the reversed prediction, does not throw them away.
  Simulator sim(loadScenario(
      "fast-lateral", {"camera.width=640", "camera.height=360", "disturbances.instruments=0"}));
  StereoFrame f0, f1;
  sim.renderFrame(192, f0);
  sim.renderFrame(196, f1);
  LkTracker lk;
  lk.push(f0.left);
  lk.push(f1.left);
  const std::vector<Eigen::Vector2f> pts = corners(f0.left, 300);
  std::vector<Eigen::Vector2f> pred = pts;
  std::vector<Eigen::Vector2d> truth(pts.size());
  std::vector<uint8_t> visible(pts.size(), 0);
  for (size_t i = 0; i < pts.size(); ++i) {
    visible[i] = trueFlow(sim, f0.t_ns, f1.t_ns, pts[i], &truth[i]);
    if (visible[i]) pred[i] = truth[i].cast<float>() + Eigen::Vector2f(1.6f, -1.2f);
  }
  const auto run = [&](std::vector<Eigen::Vector2f> cur, const char* what) {
    std::vector<uint8_t> status;
    lk.track(pts, &cur, &status);
    int n = 0, kept = 0, wrong = 0;
    for (size_t i = 0; i < pts.size(); ++i) {
      if (!visible[i]) continue;
      ++n;
      if (!status[i]) continue;
      ++kept;
      if ((cur[i].cast<double>() - truth[i]).norm() > 1.0) ++wrong;
    }
    std::printf("fast-lateral 192 -> 196 from %s: %d of %d kept, %d > 1 px off\n", what, kept, n,
                wrong);
    EXPECT_GT(n, 150);
    return std::pair(static_cast<double>(kept) / n, wrong);
  };
  const auto [from_zero, wrong_zero] = run(pts, "zero flow");
  const auto [from_pred, wrong_pred] = run(pred, "prediction");
  EXPECT_GT(from_pred, 0.9);
  EXPECT_LE(wrong_pred, 6);  // 2%: corners on an organ's rim, where two surfaces share the patch
  EXPECT_GT(from_pred, from_zero + 0.3);
  // Beyond the pyramid's reach a few tracks stick in a wrong minimum in both directions: the
  // forward-backward check cannot see those (PnP-RANSAC must).
  EXPECT_LE(wrong_zero, 20);
}

TEST(LkTracker, NeedsTwoImagesOfOneSize) {
  Simulator sim(loadScenario("sweep", {"camera.width=320", "camera.height=180"}));
  StereoFrame f;
  sim.renderFrame(0, f);
  LkTracker lk;
  const std::vector<Eigen::Vector2f> pts{{100, 80}, {200, 90}};
  std::vector<Eigen::Vector2f> cur;
  std::vector<uint8_t> status;
  EXPECT_FALSE(lk.push(ImageU8{}));
  EXPECT_EQ(lk.imageCount(), 0);
  lk.track(pts, &cur, &status);
  EXPECT_EQ(cur, pts);  // sized to pts_prev: zero flow
  EXPECT_EQ(status, std::vector<uint8_t>(2, 0));
  ASSERT_TRUE(lk.push(f.left));
  lk.track(pts, &cur, &status);
  EXPECT_EQ(status, std::vector<uint8_t>(2, 0));
  ASSERT_TRUE(lk.push(f.left));
  EXPECT_EQ(lk.imageCount(), 2);
  lk.track(pts, &cur, &status);
  EXPECT_EQ(status, std::vector<uint8_t>(2, 1));
  EXPECT_LT((cur[0] - pts[0]).norm(), 0.05f);
  // A point tracked off the image is not kept.
  std::vector<Eigen::Vector2f> edge{{1, 1}};
  std::vector<Eigen::Vector2f> out{{-30, -30}};
  lk.track(edge, &out, &status);
  EXPECT_TRUE(status[0] == 0 || (out[0].x() >= -0.5f && out[0].y() >= -0.5f));
  // A new size starts a new sequence; reset forgets everything.
  ImageU8 big;
  big.allocate(640, 360);
  std::fill(big.data, big.data + 640 * 360, uint8_t{128});
  ASSERT_TRUE(lk.push(big));
  EXPECT_EQ(lk.imageCount(), 1);
  lk.reset();
  EXPECT_EQ(lk.imageCount(), 0);
  std::vector<Eigen::Vector2f> none;
  lk.track({}, &none, &status);
  EXPECT_TRUE(none.empty());
  EXPECT_TRUE(status.empty());
}

}  // namespace
}  // namespace trocar

namespace trocar {
namespace {

TEST(LkTracker, Avx2AndBaselineKernelsAgree) {
  Simulator sim(loadScenario("fast-lateral", {"camera.width=640", "camera.height=360"}));
  StereoFrame f0, f1;
  sim.renderFrame(192, f0);
  sim.renderFrame(193, f1);
  const std::vector<Eigen::Vector2f> pts = corners(f0.left, 300);
  LkOptions base_opt;
  base_opt.allow_avx2 = false;
  LkTracker fast, base(base_opt);
  std::printf("kernel on this CPU: %s\n", fast.kernel());
  EXPECT_STREQ(base.kernel(), "baseline");
  for (LkTracker* lk : {&fast, &base}) lk->push(f0.left), lk->push(f1.left);
  std::vector<Eigen::Vector2f> a = pts, b = pts;
  std::vector<uint8_t> sa, sb;
  fast.track(pts, &a, &sa);
  base.track(pts, &b, &sb);
  int same = 0, both = 0;
  double worst = 0;
  for (size_t i = 0; i < pts.size(); ++i) {
    same += sa[i] == sb[i];
    if (sa[i] && sb[i]) ++both, worst = std::max(worst, static_cast<double>((a[i] - b[i]).norm()));
  }
  // Only rounding differs (FMA, vector reductions): the same tracks, to a thousandth of a pixel.
  EXPECT_GE(same, static_cast<int>(pts.size()) - 2);
  EXPECT_GT(both, 250);
  EXPECT_LT(worst, 1e-3);
}

}  // namespace
}  // namespace trocar

namespace trocar {
namespace {

// The coarser levels stop at a looser update (coarse_epsilon): the tracked level, which stops
// at epsilon, starts nearer or farther from the same minimum and ends there all the same.
TEST(LkTracker, ALooserStopOnCoarseLevelsEndsAtTheSameTracks) {
  for (const auto& [scenario, k0] : {std::pair{"fast-lateral", 192}, std::pair{"sweep", 600}}) {
    Simulator sim(loadScenario(scenario, {"camera.width=640", "camera.height=360"}));
    StereoFrame f0, f1;
    sim.renderFrame(k0, f0);
    sim.renderFrame(k0 + 1, f1);
    const std::vector<Eigen::Vector2f> pts = corners(f0.left, 300);
    LkOptions tight;
    tight.coarse_epsilon = tight.epsilon;  // every level as the tracked one
    LkTracker loose, strict(tight);
    ASSERT_GT(LkOptions{}.coarse_epsilon, 2 * tight.epsilon);  // the default is the looser one
    for (LkTracker* lk : {&loose, &strict}) lk->push(f0.left), lk->push(f1.left);
    std::vector<Eigen::Vector2f> a = pts, b = pts;
    std::vector<uint8_t> sa, sb;
    loose.track(pts, &a, &sa);
    strict.track(pts, &b, &sb);
    int same = 0, both = 0;
    std::vector<double> d;
    for (size_t i = 0; i < pts.size(); ++i) {
      same += sa[i] == sb[i];
      if (sa[i] && sb[i]) ++both, d.push_back((a[i] - b[i]).norm());
    }
    const double worst = d.empty() ? NAN : *std::max_element(d.begin(), d.end());
    std::printf("%s: %d of %zu same status, %d both; difference median %.4f max %.4f px\n",
                scenario, same, pts.size(), both, quantile(d, 0.5), worst);
    EXPECT_GE(same, static_cast<int>(pts.size()) - 3);
    EXPECT_GT(both, 200);
    // Both stop within about epsilon of the minimum (measured: median 1e-4, max 0.033 px).
    EXPECT_LT(quantile(d, 0.5), 0.002);
    EXPECT_LT(worst, 2 * tight.epsilon);
  }
}

}  // namespace
}  // namespace trocar

namespace trocar {
namespace {

// LkTracker::refine on one level: a rendered image against itself shifted by a known
// sub-pixel amount (bilinear warp), from the integer position; flat or outside: false.
TEST(LkTracker, RefineFindsAKnownSubPixelShiftAndRefusesFlatPatches) {
  Simulator sim(loadScenario("sweep", {"camera.width=640", "camera.height=360"}));
  StereoFrame f;
  sim.renderFrame(120, f);
  const cv::Mat a = mat(f.left);
  const Eigen::Vector2f shift(1.37f, -0.61f);
  cv::Mat b;
  const cv::Mat M = (cv::Mat_<double>(2, 3) << 1, 0, shift.x(), 0, 1, shift.y());
  cv::warpAffine(a, b, M, a.size(), cv::INTER_LINEAR, cv::BORDER_REPLICATE);
  ImageU8 to;
  to.width = b.cols, to.height = b.rows, to.stride = static_cast<int>(b.step), to.data = b.data;
  LkOptions o;
  o.max_iterations = 30;
  o.epsilon = 0.01;
  std::vector<double> err;
  for (const Eigen::Vector2f& u : corners(f.left, 200)) {
    Eigen::Vector2f v = u + Eigen::Vector2f(1, -1);  // the integer guess
    if (LkTracker::refine(f.left, to, u, &v, o)) err.push_back((v - u - shift).norm());
  }
  ASSERT_GT(err.size(), 150u);
  std::printf("refine: %zu of 200, error median %.4f p95 %.4f px\n", err.size(),
              quantile(err, 0.5), quantile(err, 0.95));
  // Measured: median 0.035, p95 0.078 px; the bilinear warp of this aliased texture is not an
  // exact shift. A refinement that did nothing would be 0.6 px off.
  EXPECT_LT(quantile(err, 0.5), 0.05);
  EXPECT_LT(quantile(err, 0.95), 0.12);

  cv::Mat flat(a.size(), CV_8UC1, cv::Scalar(90));
  ImageU8 grey;
  grey.width = flat.cols, grey.height = flat.rows, grey.stride = static_cast<int>(flat.step);
  grey.data = flat.data;
  const Eigen::Vector2f centre(320, 180), guess(321, 180);
  Eigen::Vector2f v = guess;
  EXPECT_FALSE(LkTracker::refine(grey, grey, centre, &v, o));
  EXPECT_EQ(v, guess) << "unchanged when refused";
  v = Eigen::Vector2f(2, 2);  // the patch leaves the image
  EXPECT_FALSE(LkTracker::refine(f.left, to, Eigen::Vector2f(2, 2), &v, o));
}

}  // namespace
}  // namespace trocar
