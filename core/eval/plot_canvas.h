#pragma once
// The drawing kit of the evaluation's figures (plots.cpp, study_plots.cpp): OpenCV only, so a
// machine without Python draws them too. Internal to core/eval: include it from .cpp files.
#include <algorithm>
#include <cmath>
#include <cstdio>
#include <limits>
#include <opencv2/imgcodecs.hpp>
#include <opencv2/imgproc.hpp>
#include <string>
#include <vector>

#include "core/eval/metrics.h"
#include "core/util/error.h"

namespace trocar::plot {

constexpr int kW = 1600, kH = 900;
constexpr int kFont = cv::FONT_HERSHEY_SIMPLEX;
constexpr int kShift = 4;  // sub-pixel bits of anti-aliased polylines
constexpr double kRadToDeg = 180.0 / M_PI;

// BGR.
const cv::Scalar kWhite(255, 255, 255), kInk(40, 40, 40), kGrid(222, 222, 222),
    kZero(150, 150, 150);
const cv::Scalar kGtColour(110, 110, 110), kEstColour(0, 120, 240);
const cv::Scalar kPosColour(190, 100, 20), kRotColour(20, 110, 230);
const cv::Scalar kAxisColour[3] = {{40, 40, 215}, {40, 150, 30}, {215, 110, 20}};  // x y z
const cv::Scalar kInitialising(222, 222, 222), kDegraded(150, 235, 250), kLost(185, 185, 250);

enum class Align { kLeft, kCentre, kRight };

inline void label(cv::Mat& img, const std::string& s, cv::Point p, Align h, double scale,
                  const cv::Scalar& c, int thick = 1) {
  int base = 0;
  const cv::Size sz = cv::getTextSize(s, kFont, scale, thick, &base);
  const int x = p.x - (h == Align::kCentre ? sz.width / 2 : h == Align::kRight ? sz.width : 0);
  cv::putText(img, s, {x, p.y + sz.height / 2}, kFont, scale, c, thick, cv::LINE_AA);
}

/// Text rotated by 90° (reading upwards), centred at `centre`; the background must be white.
inline void verticalLabel(cv::Mat& img, const std::string& s, cv::Point centre, double scale,
                          const cv::Scalar& c) {
  int base = 0;
  const cv::Size sz = cv::getTextSize(s, kFont, scale, 1, &base);
  cv::Mat t(sz.height + base + 4, sz.width + 4, CV_8UC3, kWhite);
  cv::putText(t, s, {2, sz.height + 2}, kFont, scale, c, 1, cv::LINE_AA);
  cv::Mat r;
  cv::rotate(t, r, cv::ROTATE_90_COUNTERCLOCKWISE);
  const cv::Rect roi = cv::Rect(centre.x - r.cols / 2, centre.y - r.rows / 2, r.cols, r.rows) &
                       cv::Rect(0, 0, img.cols, img.rows);
  if (roi.empty()) return;
  const cv::Rect src(roi.x - (centre.x - r.cols / 2), roi.y - (centre.y - r.rows / 2), roi.width,
                     roi.height);
  cv::Mat dst = img(roi);
  cv::min(dst, r(src), dst);
}

inline int textWidth(const std::string& s, double scale = 0.5) {
  int base = 0;
  return cv::getTextSize(s, kFont, scale, 1, &base).width;
}

/// 1, 2 or 5 × 10^k nearest range / target.
inline double niceStep(double range, int target) {
  const double raw = range / target;
  const double mag = std::pow(10.0, std::floor(std::log10(raw)));
  const double f = raw / mag;
  return (f < 1.5 ? 1 : f < 3 ? 2 : f < 7 ? 5 : 10) * mag;
}

/// Smallest of 1, 2, 2.5, 5 × 10^k that is >= x (x > 0).
inline double niceCeil(double x) {
  const double mag = std::pow(10.0, std::floor(std::log10(x)));
  for (double f : {1.0, 2.0, 2.5, 5.0, 10.0}) {
    if (f * mag >= x * (1 - 1e-12)) return f * mag;
  }
  return 10 * mag;
}

inline std::vector<double> ticks(double a, double b, double step) {
  std::vector<double> t;
  for (double k = std::ceil(a / step - 1e-9); k * step <= b + 1e-9 * step; k += 1)
    t.push_back(k * step);
  return t;
}

inline std::string tickText(double v, double step) {
  const int decimals = std::max(0, static_cast<int>(-std::floor(std::log10(step) + 1e-9)));
  if (std::abs(v) < step * 1e-6) v = 0;
  char buf[32];
  std::snprintf(buf, sizeof buf, "%.*f", decimals, v);
  return buf;
}

/// A data rectangle: maps (x, y) to pixels of img(box), y up.
struct Axes {
  cv::Rect box;
  double x0 = 0, x1 = 1, y0 = 0, y1 = 1;
  double xstep = 1, ystep = 1;

  cv::Point2d pixel(double x, double y) const {
    return {(x - x0) / (x1 - x0) * box.width, (y1 - y) / (y1 - y0) * box.height};
  }
  /// Fixed-point (kShift) point in img(box); clamped so far-off estimates cannot overflow.
  cv::Point fixed(double x, double y) const {
    const cv::Point2d p = pixel(x, y);
    const double lim = 2e4;
    return {static_cast<int>(std::lround(std::clamp(p.x, -lim, lim) * (1 << kShift))),
            static_cast<int>(std::lround(std::clamp(p.y, -lim, lim) * (1 << kShift)))};
  }
  cv::Point absolute(double x, double y) const {
    const cv::Point2d p = pixel(x, y);
    return {box.x + static_cast<int>(std::lround(p.x)), box.y + static_cast<int>(std::lround(p.y))};
  }
};

/// Grid, frame, ticks and labels; x tick labels only if `x_labels`.
inline void drawFrame(cv::Mat& img, const Axes& ax, const std::string& xlabel,
                      const std::string& ylabel, bool x_labels, const cv::Scalar& ycolour = kInk) {
  cv::Mat roi = img(ax.box);
  const int bottom = ax.box.y + ax.box.height;
  for (double x : ticks(ax.x0, ax.x1, ax.xstep)) {
    const cv::Point p = ax.absolute(x, ax.y0);
    cv::line(roi, {p.x - ax.box.x, 0}, {p.x - ax.box.x, ax.box.height}, kGrid, 1);
    cv::line(img, {p.x, bottom}, {p.x, bottom + 6}, kInk, 1);
    if (x_labels) label(img, tickText(x, ax.xstep), {p.x, bottom + 18}, Align::kCentre, 0.5, kInk);
  }
  int widest = 0;
  for (double y : ticks(ax.y0, ax.y1, ax.ystep)) {
    const cv::Point p = ax.absolute(ax.x0, y);
    const bool zero = std::abs(y) < ax.ystep * 1e-6 && ax.y0 < 0;
    cv::line(roi, {0, p.y - ax.box.y}, {ax.box.width, p.y - ax.box.y}, zero ? kZero : kGrid, 1);
    cv::line(img, {ax.box.x - 6, p.y}, {ax.box.x, p.y}, kInk, 1);
    const std::string t = tickText(y, ax.ystep);
    label(img, t, {ax.box.x - 10, p.y}, Align::kRight, 0.5, ycolour);
    widest = std::max(widest, textWidth(t));
  }
  cv::rectangle(img, ax.box, kInk, 1);
  if (!xlabel.empty()) {
    label(img, xlabel, {ax.box.x + ax.box.width / 2, bottom + (x_labels ? 45 : 20)}, Align::kCentre,
          0.6, kInk);
  }
  verticalLabel(img, ylabel, {ax.box.x - 10 - widest - 20, ax.box.y + ax.box.height / 2}, 0.6,
                ycolour);
}

/// A second y scale on the right edge, ticks at the left scale's grid lines (`n` intervals).
inline void drawRightAxis(cv::Mat& img, const Axes& ax, double y1, int n, const std::string& ylabel,
                          const cv::Scalar& colour) {
  const int right = ax.box.x + ax.box.width;
  int widest = 0;
  for (int k = 0; k <= n; ++k) {
    const int py = ax.box.y + static_cast<int>(std::lround(ax.box.height * (1.0 - double(k) / n)));
    cv::line(img, {right, py}, {right + 6, py}, kInk, 1);
    const std::string t = tickText(y1 * k / n, y1 / n);
    label(img, t, {right + 10, py}, Align::kLeft, 0.5, colour);
    widest = std::max(widest, textWidth(t));
  }
  verticalLabel(img, ylabel, {right + 10 + widest + 20, ax.box.y + ax.box.height / 2}, 0.6, colour);
}

/// Polyline of (x, y) in `ax`, clipped to its box, broken at NaN and where the time t jumps
/// by more than `gap` (missing frames are not bridged by a straight line).
inline void plotLine(cv::Mat& img, const Axes& ax, const std::vector<double>& x,
                     const std::vector<double>& y, const std::vector<double>& t, double gap,
                     const cv::Scalar& c, int thick) {
  cv::Mat roi = img(ax.box);
  std::vector<cv::Point> pts;
  const auto flush = [&] {
    if (pts.size() == 1)
      cv::circle(roi, pts[0], thick << kShift, c, cv::FILLED, cv::LINE_AA, kShift);
    if (pts.size() > 1) cv::polylines(roi, pts, false, c, thick, cv::LINE_AA, kShift);
    pts.clear();
  };
  for (size_t i = 0; i < x.size(); ++i) {
    if (!std::isfinite(x[i]) || !std::isfinite(y[i])) {
      flush();
      continue;
    }
    if (i > 0 && t[i] - t[i - 1] > gap) flush();
    pts.push_back(ax.fixed(x[i], y[i]));
  }
  flush();
}

struct LegendItem {
  enum Kind { kLine, kPatch, kStart, kText };  // kPatch: a status band; kStart: the start markers
  std::string text;
  cv::Scalar colour;
  Kind kind = kLine;
  int thick = 2;
};

/// One row of legend entries, outside the data (so it hides nothing); `at` is the row's
/// vertical centre and its left end (kLeft) or right end (kRight).
inline void legendRow(cv::Mat& img, cv::Point at, Align align,
                      const std::vector<LegendItem>& items) {
  const double scale = 0.5;
  const int sample = 36, pad = 8, space = 26;
  std::vector<int> widths;
  int total = 0;
  for (const LegendItem& it : items) {
    int base = 0;
    const int tw = cv::getTextSize(it.text, kFont, scale, 1, &base).width;
    widths.push_back((it.kind == LegendItem::kText ? 0 : sample + pad) + tw);
    total += widths.back() + space;
  }
  total -= space;
  int x = align == Align::kRight ? at.x - total : align == Align::kCentre ? at.x - total / 2 : at.x;
  const int y = at.y;
  for (size_t k = 0; k < items.size(); ++k) {
    const LegendItem& it = items[k];
    if (it.kind == LegendItem::kPatch) {
      cv::rectangle(img, cv::Rect(x, y - 7, sample, 14), it.colour, cv::FILLED);
      cv::rectangle(img, cv::Rect(x, y - 7, sample, 14), kZero, 1);
    } else if (it.kind == LegendItem::kStart) {
      cv::circle(img, {x + 9, y}, 8, kGtColour, 2, cv::LINE_AA);
      cv::circle(img, {x + 28, y}, 4, kEstColour, cv::FILLED, cv::LINE_AA);
    } else if (it.kind == LegendItem::kLine) {
      cv::line(img, {x, y}, {x + sample, y}, it.colour, it.thick, cv::LINE_AA);
    }
    label(img, it.text, {x + (it.kind == LegendItem::kText ? 0 : sample + pad), y}, Align::kLeft,
          scale, kInk);
    x += widths[k] + space;
  }
}

/// Six distinct colours for up to six series, a blue-to-red ramp for more (a sweep: γ).
inline cv::Scalar seriesColour(size_t k, size_t n) {
  static const cv::Scalar palette[] = {{40, 40, 200}, {30, 150, 230}, {60, 160, 40},
                                       {190, 100, 20}, {140, 60, 150}, {90, 90, 90}};
  if (n <= 6) return palette[k % 6];
  const double f = n > 1 ? static_cast<double>(k) / static_cast<double>(n - 1) : 0;
  return {220 * (1 - f) + 20, 60 + 80 * (1 - std::abs(2 * f - 1)), 220 * f + 20};
}

/// Legend rows of at most six entries, the last row's centre at `at`, earlier rows above it.
inline void legendRows(cv::Mat& img, cv::Point at, const std::vector<LegendItem>& items) {
  const size_t per_row = 6;
  const size_t rows = (items.size() + per_row - 1) / per_row;
  for (size_t r = 0; r < rows; ++r) {
    const auto first = items.begin() + static_cast<std::ptrdiff_t>(r * per_row);
    const auto last = items.begin() + static_cast<std::ptrdiff_t>(
                                          std::min(items.size(), (r + 1) * per_row));
    legendRow(img, {at.x, at.y - 22 * static_cast<int>(rows - 1 - r)}, Align::kLeft,
              std::vector<LegendItem>(first, last));
  }
}

inline void save(const std::string& png, const cv::Mat& img) {
  bool ok = false;
  try {
    ok = cv::imwrite(png, img);
  } catch (const cv::Exception& e) {
    throw InputError(png + ": cannot write (" + e.what() + ")");
  }
  if (!ok) throw InputError(png + ": cannot write");
}

inline void title(cv::Mat& img, const std::string& t, const std::string& sub) {
  label(img, t, {kW / 2, 24}, Align::kCentre, 0.75, kInk, 2);
  if (!sub.empty()) label(img, sub, {kW / 2, 52}, Align::kCentre, 0.55, kInk);
}

inline std::string fmt(const char* f, double v) {
  char buf[64];
  std::snprintf(buf, sizeof buf, f, v);
  return buf;
}

inline std::string summary(const EvalResult& r) {
  std::string s = std::to_string(r.frames) + " frames   ATE " + fmt("%.2f", r.ate_rmse_mm) +
                  " mm (aligned " + fmt("%.2f", r.ate_aligned_rmse_mm) + ")   rotation " +
                  fmt("%.2f", r.rot_rmse_deg) + " deg   RPE/" + fmt("%g", r.rpe_delta_s) + " s " +
                  fmt("%.2f", r.rpe_trans_mm) + " mm " + fmt("%.2f", r.rpe_rot_deg) + " deg";
  if (r.tracked_fraction >= 0) s += "   tracking " + fmt("%.1f", r.tracked_fraction * 100) + " %";
  return s;
}

inline double medianStep(const std::vector<double>& x) {
  std::vector<double> d;
  for (size_t i = 1; i < x.size(); ++i) d.push_back(x[i] - x[i - 1]);
  if (d.empty()) return 0;
  std::nth_element(d.begin(), d.begin() + d.size() / 2, d.end());
  return d[d.size() / 2];
}

}  // namespace trocar::plot
