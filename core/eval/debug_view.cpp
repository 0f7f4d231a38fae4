#include "core/eval/debug_view.h"

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <opencv2/imgproc.hpp>
#include <string>
#include <vector>

#include "core/odometry/odometry.h"
#include "core/types/messages.h"
#include "core/util/error.h"

namespace trocar {

namespace {
constexpr int kFont = cv::FONT_HERSHEY_SIMPLEX;
constexpr int kShift = 4;  // sub-pixel bits
constexpr double kSub = 1 << kShift;
const cv::Scalar kPanel(34, 34, 34), kText(235, 235, 235), kDim(150, 150, 150);
const cv::Scalar kLine(150, 150, 40), kPose(255, 170, 40), kOther(220, 60, 220);
const cv::Scalar kTrusted(60, 200, 60), kUntrusted(40, 150, 250);

cv::Point sub(const cv::Point2f& p) {
  return {static_cast<int>(std::lround(p.x * kSub)), static_cast<int>(std::lround(p.y * kSub))};
}

cv::Scalar statusColour(TrackingStatus s) {
  switch (s) {
    case TrackingStatus::kTracking:
      return {80, 210, 80};
    case TrackingStatus::kDegraded:
      return {40, 170, 250};
    case TrackingStatus::kLost:
      return {70, 70, 240};
    case TrackingStatus::kInitialising:
      break;
  }
  return kDim;
}

bool isCross(PointFate f) {
  return f == PointFate::kLost || f == PointFate::kRansacOutlier || f == PointFate::kRefineOutlier;
}

// Outlined in black: visible on bright and dark tissue alike.
void cross(cv::Mat& img, const cv::Point2f& p, float r, const cv::Scalar& c) {
  for (int t : {3, 1}) {
    const cv::Scalar ink = t == 3 ? cv::Scalar(0, 0, 0) : c;
    cv::line(img, sub(p + cv::Point2f(-r, -r)), sub(p + cv::Point2f(r, r)), ink, t, cv::LINE_AA,
             kShift);
    cv::line(img, sub(p + cv::Point2f(-r, r)), sub(p + cv::Point2f(r, -r)), ink, t, cv::LINE_AA,
             kShift);
  }
}

void text(cv::Mat& img, const std::string& s, cv::Point p, const cv::Scalar& c,
          double scale = 0.5) {
  cv::putText(img, s, p, kFont, scale, c, 1, cv::LINE_AA);
}

std::string format(const char* fmt, double a, double b = 0, double c = 0) {
  char buf[160];
  std::snprintf(buf, sizeof buf, fmt, a, b, c);
  return buf;
}

// The inset's view: orthographic, the shaft running across, world units to inset pixels.
struct InsetView {
  Eigen::Vector3d ex, ey, centre;
  double px_per_m = 1;
  cv::Rect box;
  cv::Point2f operator()(const Eigen::Vector3d& p) const {
    const Eigen::Vector3d d = p - centre;
    return {static_cast<float>(box.x + box.width / 2.0 + px_per_m * d.dot(ex)),
            static_cast<float>(box.y + box.height / 2.0 - px_per_m * d.dot(ey))};
  }
};

InsetView fitInset(const std::vector<Eigen::Vector3d>& pts, const Eigen::Vector3d& axis,
                   const cv::Rect& box) {
  InsetView v;
  v.box = box;
  v.ex = axis.normalized();
  // The world axis least along the shaft, made orthogonal to it: up on the screen.
  Eigen::Index i = 0;
  v.ex.cwiseAbs().minCoeff(&i);
  v.ey = (Eigen::Vector3d::Unit(i) - v.ex * v.ex(i)).normalized();
  Eigen::Vector2d lo(1e9, 1e9), hi(-1e9, -1e9);
  for (const Eigen::Vector3d& p : pts) {
    const Eigen::Vector2d q(p.dot(v.ex), p.dot(v.ey));
    lo = lo.cwiseMin(q), hi = hi.cwiseMax(q);
  }
  const Eigen::Vector2d mid = 0.5 * (lo + hi), span = (hi - lo).cwiseMax(1e-3);
  v.centre = mid.x() * v.ex + mid.y() * v.ey;
  v.px_per_m = 0.85 * std::min(box.width / span.x(), box.height / span.y());
  return v;
}
}  // namespace

DebugView::DebugView(const SequenceCalibration& calib, const DebugViewOptions& o)
    : calib_(calib), opt_(o) {
  const PinholeRadtan& c = calib.rig.cam0;
  if (c.width <= 0 || c.height <= 0) throw InputError("debug view: the camera has no image size");
  if (o.width < 320) throw InputError("debug view: width below 320 px");
  eye_w_ = o.width / 2;
  scale_ = static_cast<double>(eye_w_) / c.width;
  eye_h_ = static_cast<int>(std::lround(c.height * scale_));
  picture_.create(eye_h_ + o.panel_height, 2 * eye_w_, CV_8UC3);
}

cv::Scalar DebugView::colour(PointFate f) {
  switch (f) {
    case PointFate::kInlier:
      return {200, 200, 0};  // teal, the paper's LK tracks
    case PointFate::kNew:
      return {40, 220, 40};  // green, the paper's stereo matches
    case PointFate::kTracked:
      return {40, 230, 240};
    case PointFate::kLost:
      return {235, 175, 120};  // light blue: not a grey the images have
    case PointFate::kRansacOutlier:
      return {50, 50, 255};
    case PointFate::kRefineOutlier:
      return {0, 140, 255};
  }
  return kText;
}

cv::Point2f DebugView::toPicture(int eye, const Eigen::Vector2f& u) const {
  // Pixel centres: a full-resolution pixel x covers [x - 0.5, x + 0.5).
  return {static_cast<float>((u.x() + 0.5) * scale_ - 0.5 + eye * eye_w_),
          static_cast<float>((u.y() + 0.5) * scale_ - 0.5)};
}

const cv::Mat& DebugView::render(const StereoFrame& f, const FrameInspection& in,
                                 const SE3d* T_w_c_other, const std::string& note) {
  if (t0_ns_ < 0) t0_ns_ = in.t_ns;
  picture_.setTo(kPanel);
  drawImages(f);
  remember(in);
  drawPoints(in);
  drawStatus(in, note);
  drawInset(in, T_w_c_other);
  ++frame_;
  return picture_;
}

void DebugView::skip(const FrameInspection& in) {
  if (t0_ns_ < 0) t0_ns_ = in.t_ns;
  remember(in);
  ++frame_;
}

void DebugView::drawImages(const StereoFrame& f) {
  const ImageU8* eyes[2] = {&f.left, &f.right};
  for (int k = 0; k < 2; ++k) {
    const ImageU8& im = *eyes[k];
    const cv::Mat src(im.height, im.width, CV_8UC1, const_cast<uint8_t*>(im.data),
                      static_cast<size_t>(im.stride));
    cv::resize(src, grey_, {eye_w_, eye_h_}, 0, 0, cv::INTER_AREA);
    cv::Mat dst = picture_(cv::Rect(k * eye_w_, 0, eye_w_, eye_h_));
    cv::cvtColor(grey_, dst, cv::COLOR_GRAY2BGR);
  }
  cv::line(picture_, {eye_w_, 0}, {eye_w_, eye_h_ - 1}, kPanel, 2);
}

// The tails: each live landmark's positions over the last frames, per eye.
void DebugView::remember(const FrameInspection& in) {
  for (int k = 0; k < 2; ++k) {
    std::map<uint32_t, std::deque<Eigen::Vector2f>> next;
    for (const FrameInspection::Point& p : in.points) {
      if (isCross(p.fate) || !p.seen[k]) continue;
      auto& d = next[p.id];
      auto it = tail_[k].find(p.id);
      if (it != tail_[k].end()) d.swap(it->second);
      d.push_back(p.u[k]);
      while (static_cast<int>(d.size()) > std::max(1, opt_.tail)) d.pop_front();
    }
    tail_[k].swap(next);
  }
  if (in.keyframe) {
    keyframes_.push_back(in.T_w_c);
    while (static_cast<int>(keyframes_.size()) > std::max(1, opt_.keyframes))
      keyframes_.pop_front();
  }
}

void DebugView::drawPoints(const FrameInspection& in) {
  const float r = std::max(2.0f, static_cast<float>(4 * scale_));
  for (const FrameInspection::Point& p : in.points) {
    const cv::Scalar c = colour(p.fate);
    for (int k = 0; k < 2; ++k) {
      if (!p.seen[k] && !(p.fate == PointFate::kLost)) continue;
      const cv::Point2f q = toPicture(k, p.u[k]);
      if (isCross(p.fate)) {
        cross(picture_, q, r, c);
        continue;
      }
      auto it = tail_[k].find(p.id);
      if (it != tail_[k].end() && it->second.size() > 1) {
        std::vector<cv::Point> line;
        for (const Eigen::Vector2f& u : it->second) line.push_back(sub(toPicture(k, u)));
        cv::polylines(picture_, line, false, c, 1, cv::LINE_AA, kShift);
      }
      cv::circle(picture_, sub(q), static_cast<int>(r * kSub), c, 1, cv::LINE_AA, kShift);
    }
    // A stereo match joins its two pixels across the images, as in the paper's figure.
    if (p.fate == PointFate::kNew && p.seen[0] && p.seen[1])
      cv::line(picture_, sub(toPicture(0, p.u[0])), sub(toPicture(1, p.u[1])), c, 1, cv::LINE_AA,
               kShift);
  }
}

void DebugView::drawStatus(const FrameInspection& in, const std::string& note) {
  const int x = 14;
  int y = eye_h_ + 28;
  const double t = 1e-9 * static_cast<double>(in.t_ns - t0_ns_);
  std::string head = format("t %.3f s   frame %.0f   ", t, frame_);
  text(picture_, head, {x, y}, kText, 0.65);
  int base = 0;
  const int w = cv::getTextSize(head, kFont, 0.65, 1, &base).width;
  std::string status = toString(in.status);
  std::transform(status.begin(), status.end(), status.begin(), ::toupper);
  cv::putText(picture_, status, {x + w, y}, kFont, 0.65, statusColour(in.status), 2, cv::LINE_AA);
  y += 26;
  if (in.rejection != Rejection::kNone) {
    text(picture_,
         std::string("vision said no: ") + toString(in.rejection) + " - " + describe(in.rejection),
         {x, y}, statusColour(TrackingStatus::kLost));
  } else if (in.refined) {
    text(picture_,
         format("pose on %.0f landmarks, reprojection RMS %.2f px", in.tracked, in.rms_px), {x, y},
         kText);
  } else {
    text(picture_, "no vision in this frame's pose", {x, y}, kDim);
  }
  y += 24;
  std::string kf = in.keyframe ? "keyframe requested" : "";
  if (in.keyframe_t_ns != 0)
    kf += (kf.empty() ? "" : "; ") +
          format("keyframe of %.3f s: %.0f ORB stereo matches, %.0f joined",
                 1e-9 * static_cast<double>(in.keyframe_t_ns - t0_ns_), in.keyframe_matches,
                 in.count(PointFate::kNew));
  if (in.map_refreshed) kf += (kf.empty() ? "" : "; ") + std::string("map dropped and rebuilt");
  if (!kf.empty()) text(picture_, kf, {x, y}, kText);
  y += 30;
  int lx = x;
  for (PointFate fate : {PointFate::kInlier, PointFate::kNew, PointFate::kTracked,
                         PointFate::kRansacOutlier, PointFate::kRefineOutlier, PointFate::kLost}) {
    const std::string label = std::string(toString(fate)) + " " + std::to_string(in.count(fate));
    const cv::Scalar c = colour(fate);
    isCross(fate) ? cross(picture_, cv::Point2f(lx + 5.f, y - 5.f), 5, c)
                  : cv::circle(picture_, {lx + 5, y - 5}, 5, c, 1, cv::LINE_AA);
    text(picture_, label, {lx + 16, y}, c);
    lx += 30 + cv::getTextSize(label, kFont, 0.5, 1, &base).width;
  }
  y += 26;
  // V4 estimates the trocar from keyframes' shaft lines; V3 is given it; V1 and V2 have none.
  const std::string trocar =
      !in.trocar_estimated ? (in.trocar_trusted ? "trocar given (the calibration's)"
                                                : "no trocar estimate (this variant makes none)")
                           : format(in.trocar_trusted ? "trocar trusted (%.0f shaft lines)"
                                                      : "trocar not yet trusted (%.0f shaft lines)",
                                    in.trocar_lines);
  text(picture_, trocar, {x, y}, in.trocar_trusted ? kTrusted : kUntrusted);
  if (!note.empty()) text(picture_, note, {x, y + 24}, kOther);
}

// The keyframes' shaft lines, which should meet at the trocar (the paper's Fig. 3b/c), the
// current pose's (and a second estimate's) and the map points, seen across the shaft.
void DebugView::drawInset(const FrameInspection& in, const SE3d* T_w_c_other) {
  const int h = opt_.panel_height - 16, w = h * 4 / 3;
  const cv::Rect box(picture_.cols - w - 8, eye_h_ + 8, w, h);
  cv::rectangle(picture_, box, kDim, 1);
  const TrocarConstraint& shaft = calib_.constraint;
  auto origin = [&](const SE3d& T) -> Eigen::Vector3d { return T * shaft.o_c(); };
  auto direction = [&](const SE3d& T) -> Eigen::Vector3d { return T.so3() * shaft.d_c(); };
  std::vector<Eigen::Vector3d> fit = {in.p_w_trocar, origin(in.T_w_c)};
  for (const SE3d& T : keyframes_) fit.push_back(origin(T));
  // The lines run on past the trocar by a fifth (shaftLine).
  const Eigen::Vector3d u = direction(in.T_w_c);
  fit.push_back(origin(in.T_w_c) + u * (1.2 * (in.p_w_trocar - origin(in.T_w_c)).dot(u)));
  for (const FrameInspection::Point& p : in.points)
    if ((p.fate == PointFate::kInlier || p.fate == PointFate::kNew) &&
        (p.p_w - in.T_w_c.translation()).norm() < 0.3)
      fit.push_back(p.p_w);
  const InsetView v = fitInset(fit, direction(in.T_w_c), box);
  const cv::Mat roi = picture_(box);
  cv::Mat inset = roi;  // drawn in place; clipped by the ROI
  const cv::Point2f o(static_cast<float>(box.x), static_cast<float>(box.y));
  auto at = [&](const Eigen::Vector3d& p) { return sub(v(p) - o); };
  // A line from the camera back past the trocar's foot point on it.
  auto shaftLine = [&](const SE3d& T, const cv::Scalar& c, int thick) {
    const Eigen::Vector3d a = origin(T), u = direction(T);
    const double foot = (in.p_w_trocar - a).dot(u);
    cv::line(inset, at(a), at(a + u * (foot * 1.2)), c, thick, cv::LINE_AA, kShift);
  };
  for (const FrameInspection::Point& p : in.points)
    if (!isCross(p.fate)) cv::circle(inset, at(p.p_w), 1 << kShift, kDim, 1, cv::LINE_8, kShift);
  for (const SE3d& T : keyframes_) shaftLine(T, kLine, 1);
  shaftLine(in.T_w_c, kPose, 2);
  if (T_w_c_other) shaftLine(*T_w_c_other, kOther, 1);
  cv::circle(inset, at(origin(in.T_w_c)), 4 << kShift, kPose, cv::FILLED, cv::LINE_AA, kShift);
  const cv::Scalar tc = in.trocar_trusted ? kTrusted : kUntrusted;
  cv::circle(inset, at(in.p_w_trocar), 6 << kShift, tc, 2, cv::LINE_AA, kShift);
  text(inset, "trocar", v(in.p_w_trocar) - o + cv::Point2f(-24, -12), tc, 0.45);
  // A scale bar of 1, 2 or 5 × 10^k mm near a quarter of the inset.
  const double mm = box.width / 4.0 / v.px_per_m * 1e3;
  const double bar_mm = std::pow(10.0, std::floor(std::log10(mm)));
  const double nice = mm / bar_mm >= 5 ? 5 * bar_mm : mm / bar_mm >= 2 ? 2 * bar_mm : bar_mm;
  const int len = static_cast<int>(nice * 1e-3 * v.px_per_m);
  cv::line(inset, {10, h - 12}, {10 + len, h - 12}, kText, 2);
  text(inset, format("%g mm", nice), {14 + len, h - 8}, kText, 0.45);
  text(inset, "shaft lines of the last keyframes", {8, 18}, kLine, 0.45);
}

}  // namespace trocar
