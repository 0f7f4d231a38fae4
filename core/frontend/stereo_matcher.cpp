#include "core/frontend/stereo_matcher.h"

#include <algorithm>
#include <cmath>
#include <limits>
#include <numbers>
#include <opencv2/core.hpp>
#include <opencv2/core/hal/hal.hpp>
#include <opencv2/features2d.hpp>
#include <opencv2/imgproc.hpp>

#include "core/frontend/lk_tracker.h"
#include "core/frontend/triangulation.h"
#include "core/rt/helper.h"

namespace trocar {
namespace {

// ORB's border: keypoints closer to the edge are dropped by ORB itself; the 31 px patch of an
// unrotated keypoint reaches 15 px, and ORB pads the image by this much again.
constexpr int kEdge = 16;
// Corner positions are integers and FAST peaks of one point may differ by a pixel between the
// views: the candidate search allows this much extra (px) before sub-pixel refinement.
constexpr double kCornerSlackPx = 1.5;
// Right corners detected per left corner budget. FAST's top corners of this noisy, low-contrast
// tissue repeat poorly between the views; three times as many right corners raise the matches
// by ~70% (210 -> 356 of 600 at 640x360) at equal accuracy, for ~1 ms of descriptors at 1080p.
constexpr int kRightOversample = 3;
// Sub-pixel refinement may move the right point only this far from its corner (px).
constexpr float kMaxRefineShiftPx = 2.0f;

cv::Mat wrap(const ImageU8& im) {
  return cv::Mat(im.height, im.width, CV_8UC1, im.data, static_cast<size_t>(im.stride));
}

// Keypoints, descriptors and detection buffers of one image.
struct View {
  std::vector<cv::KeyPoint> all, low, cell_kp, kp;
  std::vector<std::vector<int>> cells;
  cv::Mat desc;
  std::vector<Eigen::Vector2d> xn;  // undistorted normalized coordinates of kp
  std::vector<uint8_t> valid;       // undistortion succeeded
};

// The left image's detection, run on a Helper while the caller detects in the right.
struct DetectJob {
  cv::Mat img;
  const cv::Mat* mask = nullptr;
  StereoMatcherOptions opt;
  const PinholeRadtan* cam = nullptr;
  cv::ORB* orb = nullptr;
  View* v = nullptr;
  static void run(void* job);
};

}  // namespace

struct StereoMatcher::State {
  cv::Ptr<cv::ORB> orb, orb1;  // one per view: the two detections may run at once
  View v0, v1;
  DetectJob left;
  cv::Mat mask;                 // 255 where left features are not wanted
  std::vector<int> order1;      // right keypoints sorted by normalized y
  std::vector<double> y1;       // ... and their y
  std::vector<int> best_right;  // per left: chosen right index or -1
  std::vector<int> best_left;   // per right: best left candidate
  std::vector<int> best_left_dist;
  std::vector<cv::Point2f> lk0, lk1;  // refinement input / output
  std::vector<uint8_t> lk_status;
  std::vector<int> lk_left;  // left index of each refined pair
};

StereoMatcher::StereoMatcher(const StereoRig& rig, const StereoMatcherOptions& o)
    : rig_(rig),
      E_(rig.essential() / rig.T_c0_c1.translation().norm()),
      opt_(o),
      s_(std::make_unique<State>()) {
  // Single scale: both views see the scene at the same scale. Orientation is not computed for
  // provided keypoints; their angle 0 gives the unsteered (more distinctive) BRIEF pattern.
  for (cv::Ptr<cv::ORB>* orb : {&s_->orb, &s_->orb1})
    *orb = cv::ORB::create(o.max_features, 1.2f, /*nlevels=*/1, kEdge, 0, 2, cv::ORB::FAST_SCORE,
                           /*patchSize=*/31, o.fast_threshold);
}

StereoMatcher::~StereoMatcher() = default;

namespace {

// Strongest FAST corners per grid cell, away from the border and from mask; descriptors and
// undistorted coordinates. Buffers in v are reused.
void detect(const cv::Mat& img, const cv::Mat* mask, const StereoMatcherOptions& o,
            const PinholeRadtan& cam, cv::ORB& orb, View& v) {
  const int cols = std::max(1, o.grid_cols), rows = std::max(1, o.grid_rows);
  const int ncell = cols * rows;
  const int per_cell = std::max(1, o.max_features / ncell);
  const int x0 = kEdge, y0 = kEdge, x1 = img.cols - kEdge, y1 = img.rows - kEdge;
  v.kp.clear();
  v.xn.clear();
  v.valid.clear();
  if (x1 <= x0 || y1 <= y0) {
    v.desc.release();
    return;
  }
  const double cw = static_cast<double>(x1 - x0) / cols, ch = static_cast<double>(y1 - y0) / rows;
  const auto usable = [&](const cv::KeyPoint& k) {
    const int x = cvRound(k.pt.x), y = cvRound(k.pt.y);
    return x >= x0 && x < x1 && y >= y0 && y < y1 && !(mask && mask->at<uint8_t>(y, x));
  };

  cv::FAST(img, v.all, o.fast_threshold, /*nonmaxSuppression=*/true);
  v.cells.resize(ncell);
  for (auto& c : v.cells) c.clear();
  for (int i = 0; i < static_cast<int>(v.all.size()); ++i) {
    const cv::KeyPoint& k = v.all[i];
    if (!usable(k)) continue;
    const int cx = std::min(cols - 1, static_cast<int>((k.pt.x - x0) / cw));
    const int cy = std::min(rows - 1, static_cast<int>((k.pt.y - y0) / ch));
    v.cells[cy * cols + cx].push_back(i);
  }
  const auto by_response = [](const cv::KeyPoint& a, const cv::KeyPoint& b) {
    return a.response > b.response;
  };
  for (int c = 0; c < ncell; ++c) {
    const int cx = c % cols, cy = c / cols;
    const cv::Rect cell(x0 + static_cast<int>(cx * cw), y0 + static_cast<int>(cy * ch),
                        static_cast<int>((cx + 1) * cw) - static_cast<int>(cx * cw),
                        static_cast<int>((cy + 1) * ch) - static_cast<int>(cy * ch));
    v.cell_kp.clear();
    if (static_cast<int>(v.cells[c].size()) >= per_cell) {
      for (int i : v.cells[c]) v.cell_kp.push_back(v.all[i]);
    } else {
      // Weakly textured (dark, vignetted, hazy) cells: retry at half the threshold. FAST skips
      // 3 px at the ROI's edge, so the ROI is grown by that much and clipped back to the cell.
      const cv::Rect roi =
          (cell + cv::Size(6, 6) - cv::Point(3, 3)) & cv::Rect(0, 0, img.cols, img.rows);
      cv::FAST(img(roi), v.low, std::max(1, o.fast_threshold / 2), true);
      for (cv::KeyPoint k : v.low) {
        k.pt += cv::Point2f(static_cast<float>(roi.x), static_cast<float>(roi.y));
        if (cell.contains(cv::Point(cvRound(k.pt.x), cvRound(k.pt.y))) && usable(k))
          v.cell_kp.push_back(k);
      }
    }
    const int keep = std::min<int>(per_cell, static_cast<int>(v.cell_kp.size()));
    std::partial_sort(v.cell_kp.begin(), v.cell_kp.begin() + keep, v.cell_kp.end(), by_response);
    for (int i = 0; i < keep; ++i) {
      cv::KeyPoint k = v.cell_kp[i];
      k.angle = 0;
      k.octave = 0;
      v.kp.push_back(k);
    }
  }
  orb.compute(img, v.kp, v.desc);
  v.xn.resize(v.kp.size());
  v.valid.resize(v.kp.size());
  for (size_t i = 0; i < v.kp.size(); ++i)
    v.valid[i] = cam.undistort(Eigen::Vector2d(v.kp[i].pt.x, v.kp[i].pt.y), &v.xn[i]) ? 1 : 0;
}

void DetectJob::run(void* job) {
  auto* j = static_cast<DetectJob*>(job);
  detect(j->img, j->mask, j->opt, *j->cam, *j->orb, *j->v);
}

}  // namespace

std::vector<StereoPoint> StereoMatcher::match(const ImageU8& left, const ImageU8& right,
                                              const std::vector<Eigen::Vector2d>& occupied_u0,
                                              Helper* helper) {
  std::vector<StereoPoint> out;
  if (left.empty() || right.empty() || left.width != rig_.cam0.width ||
      left.height != rig_.cam0.height || right.width != rig_.cam1.width ||
      right.height != rig_.cam1.height)
    return out;
  detectBoth(left, right, occupied_u0, helper);
  if (s_->v0.kp.empty() || s_->v1.kp.empty()) return out;
  searchAlongEpipolars();
  if (!refineConsistentPairs(left, right)) return out;
  triangulateRefined(&out);
  return out;
}

// 1. The left view on the helper while the right (three times the corners, the longer job) is
// detected here: a helper that wakes late then delays the matching least.
void StereoMatcher::detectBoth(const ImageU8& left, const ImageU8& right,
                               const std::vector<Eigen::Vector2d>& occupied_u0, Helper* helper) {
  State& s = *s_;
  const cv::Mat L = wrap(left), R = wrap(right);
  const cv::Mat* mask = nullptr;
  if (!occupied_u0.empty()) {
    s.mask.create(L.size(), CV_8UC1);
    s.mask.setTo(0);
    const int r = static_cast<int>(std::ceil(opt_.mask_radius_px));
    for (const Eigen::Vector2d& u : occupied_u0)
      cv::circle(s.mask, cv::Point(cvRound(u.x()), cvRound(u.y())), r, cv::Scalar(255), cv::FILLED);
    mask = &s.mask;
  }
  s.left = DetectJob{L, mask, opt_, &rig_.cam0, s.orb.get(), &s.v0};
  if (helper) helper->post(&DetectJob::run, &s.left);
  StereoMatcherOptions right_opt = opt_;
  right_opt.max_features = opt_.max_features * kRightOversample;
  detect(R, nullptr, right_opt, rig_.cam1, *s.orb1, s.v1);
  if (helper)
    helper->finish(0);  // taken back and run here if the helper has not started it
  else
    DetectJob::run(&s.left);
}

// 2-3. Each left corner's right candidates along its depth range's epipolar segment, found in
// the right corners sorted by normalized y (the segment is near-horizontal; a rotated rig only
// widens the searched band); the best by Hamming distance if distinct enough (best_right), and
// per right corner its best left candidate (best_left) for the consistency check.
void StereoMatcher::searchAlongEpipolars() {
  State& s = *s_;
  const View& v0 = s.v0;
  const View& v1 = s.v1;
  const int n0 = static_cast<int>(v0.kp.size()), n1 = static_cast<int>(v1.kp.size());
  s.order1.clear();
  for (int j = 0; j < n1; ++j)
    if (v1.valid[j]) s.order1.push_back(j);
  std::sort(s.order1.begin(), s.order1.end(),
            [&](int a, int b) { return v1.xn[a].y() < v1.xn[b].y(); });
  s.y1.resize(s.order1.size());
  for (size_t k = 0; k < s.order1.size(); ++k) s.y1[k] = v1.xn[s.order1[k]].y();

  const SE3d T_c1_c0 = rig_.T_c0_c1.inverse();
  const Eigen::Matrix3d& E = E_;
  const double f0 = std::min(rig_.cam0.fx, rig_.cam0.fy), f1 = std::min(rig_.cam1.fx, rig_.cam1.fy);
  const double search_epi = opt_.epipolar_max + kCornerSlackPx / std::min(f0, f1);

  s.best_right.assign(n0, -1);
  s.best_left.assign(n1, -1);
  s.best_left_dist.assign(n1, std::numeric_limits<int>::max());
  constexpr int kDescBytes = 32;
  for (int i = 0; i < n0; ++i) {
    if (!v0.valid[i]) continue;
    const Eigen::Vector3d x0(v0.xn[i].x(), v0.xn[i].y(), 1.0);
    // The depth range as a segment a-b in c1's normalized plane.
    const Eigen::Vector3d qa = T_c1_c0 * (opt_.min_depth_m * x0);
    const Eigen::Vector3d qb = T_c1_c0 * (opt_.max_depth_m * x0);
    if (!(qa.z() > 0 && qb.z() > 0)) continue;
    const Eigen::Vector2d a = qa.head<2>() / qa.z(), b = qb.head<2>() / qb.z();
    const Eigen::Vector2d ab = b - a;
    const double len2 = std::max(ab.squaredNorm(), 1e-18);
    const double tol_s = search_epi / std::sqrt(len2);
    const double ylo = std::min(a.y(), b.y()) - search_epi,
                 yhi = std::max(a.y(), b.y()) + search_epi;
    const double xlo = std::min(a.x(), b.x()) - search_epi,
                 xhi = std::max(a.x(), b.x()) + search_epi;
    const uint8_t* d0 = v0.desc.ptr<uint8_t>(i);
    int best = std::numeric_limits<int>::max(), second = best, best_j = -1;
    for (auto it = std::lower_bound(s.y1.begin(), s.y1.end(), ylo); it != s.y1.end() && *it <= yhi;
         ++it) {
      const int j = s.order1[it - s.y1.begin()];
      const Eigen::Vector2d& x1 = v1.xn[j];
      if (x1.x() < xlo || x1.x() > xhi) continue;
      const double t = (x1 - a).dot(ab) / len2;
      if (t < -tol_s || t > 1 + tol_s) continue;
      if (epipolarError(x0, Eigen::Vector3d(x1.x(), x1.y(), 1.0), E) > search_epi) continue;
      const int d = cv::hal::normHamming(d0, v1.desc.ptr<uint8_t>(j), kDescBytes);
      if (d < best) {
        second = best;
        best = d;
        best_j = j;
      } else if (d < second) {
        second = d;
      }
      if (d < s.best_left_dist[j]) {
        s.best_left_dist[j] = d;
        s.best_left[j] = i;
      }
    }
    if (best_j < 0 || best > opt_.max_hamming) continue;
    if (second != std::numeric_limits<int>::max() && best >= opt_.ratio * second) continue;
    s.best_right[i] = best_j;
  }
}

// 3-4. The left-right consistent pairs, each right corner refined to sub-pixel with the
// tracker's kernel on this one level (normalised patches: the two sensors' gains differ);
// OpenCV's LK spent more on the whole images' Scharr derivatives than on the few hundred
// points. False when no pair is consistent.
bool StereoMatcher::refineConsistentPairs(const ImageU8& left, const ImageU8& right) {
  State& s = *s_;
  s.lk0.clear();
  s.lk1.clear();
  s.lk_left.clear();
  for (int i = 0; i < static_cast<int>(s.best_right.size()); ++i) {
    const int j = s.best_right[i];
    if (j < 0 || s.best_left[j] != i) continue;  // left-right consistency
    s.lk0.push_back(s.v0.kp[i].pt);
    s.lk1.push_back(s.v1.kp[j].pt);
    s.lk_left.push_back(i);
  }
  if (s.lk0.empty()) return false;
  LkOptions refine;
  refine.max_iterations = 30;
  refine.epsilon = 0.01;
  s.lk_status.resize(s.lk0.size());
  for (size_t k = 0; k < s.lk0.size(); ++k) {
    Eigen::Vector2f u1(s.lk1[k].x, s.lk1[k].y);
    s.lk_status[k] =
        LkTracker::refine(left, right, Eigen::Vector2f(s.lk0[k].x, s.lk0[k].y), &u1, refine);
    s.lk1[k] = cv::Point2f(u1.x(), u1.y());
  }
  return true;
}

// 4. The refined pairs that stay near their corner and on the epipolar line, triangulated, kept
// within the depth range and with enough parallax.
void StereoMatcher::triangulateRefined(std::vector<StereoPoint>* out) const {
  const State& s = *s_;
  const Eigen::Matrix3d& E = E_;
  const double min_parallax = opt_.min_parallax_deg * std::numbers::pi / 180.0;
  out->reserve(s.lk0.size());
  for (size_t k = 0; k < s.lk0.size(); ++k) {
    if (!s.lk_status[k]) continue;
    const int i = s.lk_left[k], j = s.best_right[i];
    const cv::Point2f shift = s.lk1[k] - s.v1.kp[j].pt;
    if (shift.dot(shift) > kMaxRefineShiftPx * kMaxRefineShiftPx) continue;
    StereoPoint p;
    p.u0 = Eigen::Vector2d(s.lk0[k].x, s.lk0[k].y);
    p.u1 = Eigen::Vector2d(s.lk1[k].x, s.lk1[k].y);
    Eigen::Vector2d x1;
    if (!rig_.cam1.undistort(p.u1, &x1)) continue;
    const Eigen::Vector3d h0(s.v0.xn[i].x(), s.v0.xn[i].y(), 1.0), h1(x1.x(), x1.y(), 1.0);
    if (epipolarError(h0, h1, E) > opt_.epipolar_max) continue;
    if (!triangulate(h0, h1, rig_.T_c0_c1, &p.p_c0, &p.parallax_rad)) continue;
    if (p.parallax_rad < min_parallax || p.p_c0.z() < opt_.min_depth_m ||
        p.p_c0.z() > opt_.max_depth_m)
      continue;
    out->push_back(p);
  }
}

}  // namespace trocar
