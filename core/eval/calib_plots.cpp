#include "core/eval/calib_plots.h"

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <limits>

#include "core/eval/plot_canvas.h"

namespace trocar {

using namespace plot;  // NOLINT: the figures' own drawing kit

namespace {

const cv::Scalar kCamera(60, 60, 60), kSensor(30, 120, 235), kCost(160, 90, 30);

Axes axesOver(cv::Rect box, double x0, double x1, double y_max) {
  Axes ax;
  ax.box = box;
  ax.x0 = x0, ax.x1 = x1 > x0 ? x1 : x0 + 1;
  ax.xstep = niceStep(ax.x1 - ax.x0, 8);
  ax.y0 = 0;
  ax.ystep = niceStep(std::max(y_max, 1e-9) * 1.1, 5);
  ax.y1 = std::ceil(std::max(y_max, 1e-9) * 1.05 / ax.ystep) * ax.ystep;
  return ax;
}

void speedPanel(cv::Mat& img, cv::Rect box, const TimeOffsetPanel& p, double seconds, bool last) {
  std::vector<double> t, cam, sen;
  double hi = 0;
  for (size_t i = 0; i < p.speeds.t_s.size() && p.speeds.t_s[i] <= seconds; ++i) {
    t.push_back(p.speeds.t_s[i]);
    cam.push_back(p.speeds.reference_rad_s[i] * 180 / M_PI);
    sen.push_back(p.speeds.sensor_rad_s[i] * 180 / M_PI);
    hi = std::max({hi, cam.back(), sen.back()});
  }
  const Axes ax = axesOver(box, 0, seconds, hi);
  drawFrame(img, ax, last ? "time [s]" : "", p.name + ": speed [deg/s]", true);
  const double gap = 0.25;  // a hole in either track is not bridged
  plotLine(img, ax, t, cam, t, gap, kCamera, 2);
  plotLine(img, ax, t, sen, t, gap, kSensor, 1);
}

void costPanel(cv::Mat& img, cv::Rect box, const TimeOffsetPanel& p, bool last) {
  const TimeOffsetResult& r = p.result;
  std::vector<double> x, y;
  double hi = 0;
  for (size_t i = 0; i < r.grid_offset_s.size(); ++i) {
    x.push_back(r.grid_offset_s[i] * 1e3);
    y.push_back(std::sqrt(r.grid_cost[i]) * 180 / M_PI);  // RMS speed residual, deg/s
    hi = std::max(hi, y.back());
  }
  if (x.empty()) return;
  Axes ax = axesOver(box, x.front(), x.back(), hi);
  ax.xstep = niceStep(ax.x1 - ax.x0, 5);  // a narrower panel: fewer labels
  drawFrame(img, ax, last ? "offset tried [ms]" : "", "RMS residual [deg/s]", true);
  plotLine(img, ax, x, y, x, std::numeric_limits<double>::infinity(), kCost, 2);
  const cv::Point top = ax.absolute(r.offset_ns * 1e-6, ax.y1);
  const cv::Point bottom = ax.absolute(r.offset_ns * 1e-6, ax.y0);
  cv::line(img, top, bottom, kSensor, 1, cv::LINE_AA);
  char text[96];
  std::snprintf(text, sizeof text, "%.2f ms (1 sigma %.2f ms), %d intervals", r.offset_ns * 1e-6,
                r.sigma_ns * 1e-6, r.intervals);
  label(img, text, {ax.box.x + ax.box.width - 8, ax.box.y + 16}, Align::kRight, 0.5, kInk);
}

}  // namespace

void writeTimeOffsetPlot(const std::string& png, const std::vector<TimeOffsetPanel>& panels,
                         double seconds) {
  const int rows = std::max<int>(1, static_cast<int>(panels.size()));
  const int row_h = 300, top = 110, bottom = 80;
  cv::Mat img(top + rows * row_h + bottom, kW, CV_8UC3, kWhite);
  label(img, "Time offsets against the cameras: angular speeds matched", {kW / 2, 24},
        Align::kCentre, 0.75, kInk, 2);
  legendRow(img, {kW / 2, 62}, Align::kCentre,
            {{"cameras (vision only)", kCamera},
             {"sensor, shifted by its offset", kSensor, LegendItem::kLine, 1},
             {"cost over the offsets tried", kCost}});
  for (int k = 0; k < static_cast<int>(panels.size()); ++k) {
    const int y = top + k * row_h;
    const bool last = k + 1 == static_cast<int>(panels.size());
    speedPanel(img, cv::Rect(130, y, 860, row_h - 70), panels[k], seconds, last);
    costPanel(img, cv::Rect(1120, y, 440, row_h - 70), panels[k], last);
  }
  save(png, img);
}

}  // namespace trocar

namespace trocar {
namespace {

const cv::Scalar kFront(40, 40, 215), kBehind(215, 110, 20), kRaw(200, 200, 200);

// One view of a sphere panel: the coordinates (a, b) across, c towards the viewer.
void sphereView(cv::Mat& img, cv::Rect box, const SpherePanel& p, int a, int b, int c,
                const char* axes) {
  double extent = p.radius;
  for (const auto* pts : {&p.corrected, &p.raw})
    for (const Eigen::Vector3d& v : *pts)
      extent = std::max({extent, std::abs(v(a)), std::abs(v(b))});
  extent *= 1.08;
  const double s = box.width / (2 * extent);
  const cv::Point2d o(box.x + box.width / 2.0, box.y + box.height / 2.0);
  auto px = [&](const Eigen::Vector3d& v) {
    return cv::Point(static_cast<int>(std::lround(o.x + s * v(a))),
                     static_cast<int>(std::lround(o.y - s * v(b))));
  };
  cv::rectangle(img, box, kGrid, 1);
  for (const Eigen::Vector3d& v : p.raw) cv::circle(img, px(v), 1, kRaw, -1, cv::LINE_AA);
  cv::circle(img, o, static_cast<int>(std::lround(s * p.radius)), kZero, 1, cv::LINE_AA);
  for (const Eigen::Vector3d& v : p.corrected)
    cv::circle(img, px(v), 2, v(c) >= 0 ? kFront : kBehind, -1, cv::LINE_AA);
  label(img, axes, {box.x + 6, box.y + 14}, Align::kLeft, 0.45, kInk);
}

}  // namespace

void writeSpherePlot(const std::string& png, const std::vector<SpherePanel>& panels) {
  const int rows = std::max<int>(1, static_cast<int>(panels.size()));
  const int row_h = 380, top = 100, side = 330;
  cv::Mat img(top + rows * row_h, kW, CV_8UC3, kWhite);
  label(img, "Corrected readings on their sphere (paper Fig. 1)", {kW / 2, 24}, Align::kCentre,
        0.75, kInk, 2);
  legendRow(img, {kW / 2, 62}, Align::kCentre,
            {{"corrected, in front of the centre", kFront, LegendItem::kLine, 3},
             {"behind it", kBehind, LegendItem::kLine, 3},
             {"as recorded", kRaw, LegendItem::kLine, 3},
             {"the sphere", kZero}});
  for (int k = 0; k < static_cast<int>(panels.size()); ++k) {
    const SpherePanel& p = panels[static_cast<size_t>(k)];
    const int y = top + k * row_h;
    label(img, p.name + " [" + p.unit + "]", {60, y + 10}, Align::kLeft, 0.6, kInk, 2);
    sphereView(img, cv::Rect(60, y + 30, side, side), p, 0, 1, 2, "x right, y up");
    sphereView(img, cv::Rect(60 + side + 30, y + 30, side, side), p, 1, 2, 0, "y right, z up");
    for (size_t l = 0; l < p.summary.size(); ++l)
      label(img, p.summary[l], {60 + 2 * side + 70, y + 60 + 26 * static_cast<int>(l)},
            Align::kLeft, 0.55, kInk);
  }
  save(png, img);
}

}  // namespace trocar

namespace trocar {
namespace {

const cv::Scalar kLeftEye(40, 40, 200), kRightEye(200, 110, 20), kDropped(150, 150, 150);

void viewErrorPanel(cv::Mat& img, cv::Rect box, const StereoCalibrationResult& r) {
  double hi = 0.1;
  for (const ViewResidual& v : r.views) hi = std::max({hi, v.left_px, v.right_px});
  Axes ax;
  ax.box = box;
  ax.x0 = -0.5, ax.x1 = std::max<double>(1, static_cast<double>(r.views.size())) - 0.5;
  ax.xstep = niceStep(ax.x1 - ax.x0, 10);
  ax.y0 = 0, ax.ystep = niceStep(hi * 1.1, 5);
  ax.y1 = std::ceil(hi * 1.05 / ax.ystep) * ax.ystep;
  drawFrame(img, ax, "view", "reprojection RMS [px]", true);
  for (size_t k = 0; k < r.views.size(); ++k) {
    const ViewResidual& v = r.views[k];
    const double x = static_cast<double>(k);
    for (int e = 0; e < 2; ++e) {
      const double y = e == 0 ? v.left_px : v.right_px;
      const cv::Scalar c = v.dropped ? kDropped : e == 0 ? kLeftEye : kRightEye;  // both eyes' bars
      if (y < 0) continue;
      cv::rectangle(img, ax.absolute(x - 0.4 + 0.4 * e, 0), ax.absolute(x + 0.4 * e, y), c,
                    cv::FILLED);
    }
  }
}

void coveragePanel(cv::Mat& img, cv::Rect box, const std::vector<BoardView>& views,
                   const StereoCalibrationResult& r, int eye) {
  const PinholeRadtan& cam = eye == 0 ? r.rig.cam0 : r.rig.cam1;
  const double s = std::min(box.width / static_cast<double>(cam.width),
                            box.height / static_cast<double>(cam.height));
  const cv::Rect frame(box.x, box.y, static_cast<int>(cam.width * s),
                       static_cast<int>(cam.height * s));
  cv::rectangle(img, frame, kInk, 1);
  for (size_t k = 0; k < views.size(); ++k) {
    const std::vector<Eigen::Vector2d>& c = eye == 0 ? views[k].left : views[k].right;
    const bool used = !r.views[k].dropped;
    for (const Eigen::Vector2d& p : c)
      cv::circle(img,
                 {frame.x + static_cast<int>(p.x() * s), frame.y + static_cast<int>(p.y() * s)}, 2,
                 used ? (eye == 0 ? kLeftEye : kRightEye) : kDropped, cv::FILLED, cv::LINE_AA);
  }
  char t[96];
  std::snprintf(t, sizeof t, "%s eye: %d views, RMS %.3f px", eye == 0 ? "left" : "right",
                eye == 0 ? r.views_left : r.views_right, eye == 0 ? r.rms_left_px : r.rms_right_px);
  label(img, t, {frame.x, frame.y + frame.height + 18}, Align::kLeft, 0.55, kInk);
}

}  // namespace

void writeCameraCalibrationPlot(const std::string& png, const StereoCalibrationResult& r,
                                const std::vector<BoardView>& views) {
  cv::Mat img(900, kW, CV_8UC3, kWhite);
  label(img, "Camera calibration: reprojection per view, and the image covered", {kW / 2, 24},
        Align::kCentre, 0.75, kInk, 2);
  legendRow(img, {kW / 2, 60}, Align::kCentre,
            {{"left eye", kLeftEye, LegendItem::kPatch},
             {"right eye", kRightEye, LegendItem::kPatch},
             {"dropped (far above the others)", kDropped, LegendItem::kPatch}});
  viewErrorPanel(img, cv::Rect(130, 100, 1400, 300), r);
  coveragePanel(img, cv::Rect(130, 480, 680, 383), views, r, 0);
  coveragePanel(img, cv::Rect(850, 480, 680, 383), views, r, 1);
  save(png, img);
}

}  // namespace trocar
