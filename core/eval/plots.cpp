#include "core/eval/plots.h"

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <filesystem>
#include <limits>
#include <opencv2/imgcodecs.hpp>
#include <opencv2/imgproc.hpp>

#include "core/util/error.h"

namespace trocar {

namespace {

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

void label(cv::Mat& img, const std::string& s, cv::Point p, Align h, double scale,
           const cv::Scalar& c, int thick = 1) {
  int base = 0;
  const cv::Size sz = cv::getTextSize(s, kFont, scale, thick, &base);
  const int x = p.x - (h == Align::kCentre ? sz.width / 2 : h == Align::kRight ? sz.width : 0);
  cv::putText(img, s, {x, p.y + sz.height / 2}, kFont, scale, c, thick, cv::LINE_AA);
}

/// Text rotated by 90° (reading upwards), centred at `centre`; the background must be white.
void verticalLabel(cv::Mat& img, const std::string& s, cv::Point centre, double scale,
                   const cv::Scalar& c) {
  int base = 0;
  const cv::Size sz = cv::getTextSize(s, kFont, scale, 1, &base);
  cv::Mat t(sz.height + base + 4, sz.width + 4, CV_8UC3, kWhite);
  cv::putText(t, s, {2, sz.height + 2}, kFont, scale, c, 1, cv::LINE_AA);
  cv::Mat r;
  cv::rotate(t, r, cv::ROTATE_90_COUNTERCLOCKWISE);
  const cv::Rect roi = cv::Rect(centre.x - r.cols / 2, centre.y - r.rows / 2, r.cols, r.rows) &
                       cv::Rect(0, 0, img.cols, img.rows);
  const cv::Rect src(roi.x - (centre.x - r.cols / 2), roi.y - (centre.y - r.rows / 2), roi.width,
                     roi.height);
  cv::Mat dst = img(roi);
  cv::min(dst, r(src), dst);
}

int textWidth(const std::string& s, double scale = 0.5) {
  int base = 0;
  return cv::getTextSize(s, kFont, scale, 1, &base).width;
}

/// 1, 2 or 5 × 10^k nearest range / target.
double niceStep(double range, int target) {
  const double raw = range / target;
  const double mag = std::pow(10.0, std::floor(std::log10(raw)));
  const double f = raw / mag;
  return (f < 1.5 ? 1 : f < 3 ? 2 : f < 7 ? 5 : 10) * mag;
}

/// Smallest of 1, 2, 2.5, 5 × 10^k that is >= x (x > 0).
double niceCeil(double x) {
  const double mag = std::pow(10.0, std::floor(std::log10(x)));
  for (double f : {1.0, 2.0, 2.5, 5.0, 10.0}) {
    if (f * mag >= x * (1 - 1e-12)) return f * mag;
  }
  return 10 * mag;
}

std::vector<double> ticks(double a, double b, double step) {
  std::vector<double> t;
  for (double k = std::ceil(a / step - 1e-9); k * step <= b + 1e-9 * step; k += 1)
    t.push_back(k * step);
  return t;
}

std::string tickText(double v, double step) {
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
void drawFrame(cv::Mat& img, const Axes& ax, const std::string& xlabel, const std::string& ylabel,
               bool x_labels, const cv::Scalar& ycolour = kInk) {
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
void drawRightAxis(cv::Mat& img, const Axes& ax, double y1, int n, const std::string& ylabel,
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
void plotLine(cv::Mat& img, const Axes& ax, const std::vector<double>& x,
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
void legendRow(cv::Mat& img, cv::Point at, Align align, const std::vector<LegendItem>& items) {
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

void save(const std::string& png, const cv::Mat& img) {
  bool ok = false;
  try {
    ok = cv::imwrite(png, img);
  } catch (const cv::Exception& e) {
    throw InputError(png + ": cannot write (" + e.what() + ")");
  }
  if (!ok) throw InputError(png + ": cannot write");
}

void title(cv::Mat& img, const std::string& t, const std::string& sub) {
  label(img, t, {kW / 2, 24}, Align::kCentre, 0.75, kInk, 2);
  if (!sub.empty()) label(img, sub, {kW / 2, 52}, Align::kCentre, 0.55, kInk);
}

std::string fmt(const char* f, double v) {
  char buf[64];
  std::snprintf(buf, sizeof buf, f, v);
  return buf;
}

std::string summary(const EvalResult& r) {
  std::string s = std::to_string(r.frames) + " frames   ATE " + fmt("%.2f", r.ate_rmse_mm) +
                  " mm (aligned " + fmt("%.2f", r.ate_aligned_rmse_mm) + ")   rotation " +
                  fmt("%.2f", r.rot_rmse_deg) + " deg   RPE/" + fmt("%g", r.rpe_delta_s) + " s " +
                  fmt("%.2f", r.rpe_trans_mm) + " mm " + fmt("%.2f", r.rpe_rot_deg) + " deg";
  if (r.tracked_fraction >= 0) s += "   tracking " + fmt("%.1f", r.tracked_fraction * 100) + " %";
  return s;
}

double medianStep(const std::vector<double>& x) {
  std::vector<double> d;
  for (size_t i = 1; i < x.size(); ++i) d.push_back(x[i] - x[i - 1]);
  if (d.empty()) return 0;
  std::nth_element(d.begin(), d.begin() + d.size() / 2, d.end());
  return d[d.size() / 2];
}

}  // namespace

void writeTrajectoryPlot(const std::string& png, const Trajectory& gt, const Trajectory& est,
                         const std::string& title_text) {
  cv::Mat img(kH, kW, CV_8UC3, kWhite);
  title(img, title_text, "camera centres in the world frame w (origin at the trocar, z up)");

  const auto coords = [](const Trajectory& t, int k) {
    std::vector<double> v;
    for (const SE3d& T : t.T_w_c) v.push_back(T.translation()[k] * 1e3);
    return v;
  };
  std::vector<double> g[3], e[3];
  for (int k = 0; k < 3; ++k) g[k] = coords(gt, k), e[k] = coords(est, k);

  // View box: gt and est, but est only up to one gt extent beyond gt, so a diverged estimate
  // cannot shrink the ground truth to a dot (its line runs off the panel instead).
  double lo[3], hi[3];
  for (int k = 0; k < 3; ++k) {
    const auto [gmin, gmax] = g[k].empty() ? std::pair(0.0, 0.0)
                                           : std::pair(*std::min_element(g[k].begin(), g[k].end()),
                                                       *std::max_element(g[k].begin(), g[k].end()));
    const double reach = std::max(gmax - gmin, 10.0);
    lo[k] = g[k].empty() ? 0 : gmin;
    hi[k] = g[k].empty() ? 0 : gmax;
    for (double v : e[k]) {
      if (!std::isfinite(v)) continue;
      if (g[k].empty())
        lo[k] = std::min(lo[k], v), hi[k] = std::max(hi[k], v);
      else
        lo[k] = std::min(lo[k], std::max(v, gmin - reach)),
        hi[k] = std::max(hi[k], std::min(v, gmax + reach));
    }
  }

  const auto times = [](const Trajectory& t) {
    std::vector<double> v;
    for (int64_t x : t.t_ns) v.push_back((x - t.t_ns.front()) * 1e-9);
    return v;
  };
  const std::vector<double> tg = times(gt), te = times(est);
  const auto gapOf = [](const std::vector<double>& t) {
    const double step = medianStep(t);
    return step > 0 ? 3 * step : std::numeric_limits<double>::infinity();
  };
  const double dist = 0.5 * Eigen::Vector3d(lo[0] + hi[0], lo[1] + hi[1], lo[2] + hi[2]).norm();

  const int top = 95, height = kH - top - 100, width = 660;
  const cv::Rect boxes[2] = {{100, top, width, height}, {100 + width + 140, top, width, height}};
  const int vert[2] = {1, 2};  // x-y, x-z
  // One scale (mm per pixel) for both panels, equal in x and y, so shapes compare.
  double mm_per_px = 0;
  for (int p = 0; p < 2; ++p) {
    mm_per_px = std::max(
        {mm_per_px, (hi[0] - lo[0]) * 1.1 / width, (hi[vert[p]] - lo[vert[p]]) * 1.1 / height});
  }
  if (mm_per_px <= 0) mm_per_px = 10.0 / width;  // a single pose: show 10 mm around it

  const char* names = "xyz";
  const char* titles[2] = {"top view: x-y (looking down -z)", "side view: x-z (looking along +y)"};
  for (int p = 0; p < 2; ++p) {
    Axes ax;
    ax.box = boxes[p];
    const int v = vert[p];
    const double cx = 0.5 * (lo[0] + hi[0]), cy = 0.5 * (lo[v] + hi[v]);
    ax.x0 = cx - 0.5 * width * mm_per_px;
    ax.x1 = cx + 0.5 * width * mm_per_px;
    ax.y0 = cy - 0.5 * height * mm_per_px;
    ax.y1 = cy + 0.5 * height * mm_per_px;
    ax.xstep = ax.ystep = niceStep(std::min(ax.x1 - ax.x0, ax.y1 - ax.y0), 6);
    drawFrame(img, ax, std::string(1, names[0]) + " [mm]", std::string(1, names[v]) + " [mm]",
              true);
    label(img, titles[p], {ax.box.x + ax.box.width / 2, top - 16}, Align::kCentre, 0.6, kInk);

    plotLine(img, ax, g[0], g[v], tg, gapOf(tg), kGtColour, 4);
    plotLine(img, ax, e[0], e[v], te, gapOf(te), kEstColour, 2);
    cv::Mat roi = img(ax.box);
    if (!g[0].empty())
      cv::circle(roi, ax.fixed(g[0][0], g[v][0]), 8 << kShift, kGtColour, 2, cv::LINE_AA, kShift);
    if (!e[0].empty())
      cv::circle(roi, ax.fixed(e[0][0], e[v][0]), 4 << kShift, kEstColour, cv::FILLED, cv::LINE_AA,
                 kShift);

    // The trocar (origin of w): marked if in view, else an arrow at the edge pointing to it.
    const cv::Point2d o = ax.pixel(0, 0), c(0.5 * width, 0.5 * height);
    const cv::Point off(ax.box.x, ax.box.y);
    if (o.x >= 0 && o.x < width && o.y >= 0 && o.y < height) {
      const cv::Point po(static_cast<int>(o.x), static_cast<int>(o.y));
      cv::drawMarker(roi, po, kInk, cv::MARKER_TILTED_CROSS, 16, 2, cv::LINE_AA);
      label(img, "trocar", po + off + cv::Point(12, -12), Align::kLeft, 0.5, kInk);
    } else {
      const cv::Point2d d = o - c;
      const double s = std::min(std::abs((0.5 * width - 30) / (d.x == 0 ? 1e-9 : d.x)),
                                std::abs((0.5 * height - 30) / (d.y == 0 ? 1e-9 : d.y)));
      const cv::Point2d u = d / std::hypot(d.x, d.y);
      const cv::Point2d tip = c + s * d, tail = tip - 50 * u;
      cv::arrowedLine(roi, tail, tip, kInk, 2, cv::LINE_AA, 0, 0.3);
      const cv::Point at =
          cv::Point(static_cast<int>(tail.x - 20 * u.x), static_cast<int>(tail.y - 20 * u.y)) + off;
      label(img, "trocar " + fmt("%.0f", dist) + " mm", at,
            u.x > 0.3    ? Align::kRight
            : u.x < -0.3 ? Align::kLeft
                         : Align::kCentre,
            0.5, kInk);
    }
  }
  legendRow(
      img, {kW / 2, kH - 18}, Align::kCentre,
      {{"ground truth", kGtColour, LegendItem::kLine, 4},
       {"estimate (gaps: frames without a pose)", kEstColour, LegendItem::kLine, 2},
       {"start", kInk, LegendItem::kStart},
       {"equal scale in all axes; arrow: direction to the trocar (distance from the view's centre)",
        kInk, LegendItem::kText}});
  save(png, img);
}

void writeErrorPlot(const std::string& png, const Trajectory& gt, const EvalResult& r,
                    const std::vector<FrameStatus>* status, const std::string& title_text) {
  cv::Mat img(kH, kW, CV_8UC3, kWhite);
  title(img, title_text, summary(r));
  const int64_t t0 = !gt.empty() ? gt.t_ns.front() : !r.t_ns.empty() ? r.t_ns.front() : 0;
  const auto sec = [t0](int64_t t) { return (t - t0) * 1e-9; };

  std::vector<double> t, pos = r.pos_err_mm, rot = r.rot_err_deg, w[3], v[3];
  for (size_t i = 0; i < r.t_ns.size(); ++i) {
    t.push_back(sec(r.t_ns[i]));
    for (int k = 0; k < 3; ++k) {
      w[k].push_back(r.xi[i][k] * kRadToDeg);
      v[k].push_back(r.xi[i][3 + k] * 1e3);
    }
  }
  double tmin = gt.empty() ? 0 : 0.0, tmax = gt.empty() ? 0 : sec(gt.t_ns.back());
  for (double x : t) tmin = std::min(tmin, x), tmax = std::max(tmax, x);
  if (status && !status->empty()) {
    tmin = std::min(tmin, sec(status->front().t_ns));
    tmax = std::max(tmax, sec(status->back().t_ns));
  }
  if (tmax <= tmin) tmax = tmin + 1;
  // Break the error lines where frames are missing (lost, dropped) rather than bridge them.
  const double step = medianStep(t);
  const double gap = step > 0 ? 3 * step : std::numeric_limits<double>::infinity();

  // Status bands: each row holds until the next one.
  struct Band {
    double a, b;
    cv::Scalar colour;
  };
  std::vector<Band> bands;
  bool seen[3] = {false, false, false};
  if (status) {
    std::vector<double> ts;
    for (const FrameStatus& s : *status) ts.push_back(sec(s.t_ns));
    const double last_step = medianStep(ts);
    for (size_t k = 0; k < status->size(); ++k) {
      const std::string& s = (*status)[k].status;
      const int kind = s == "initialising" ? 0 : s == "degraded" ? 1 : s == "lost" ? 2 : -1;
      if (kind < 0) continue;
      seen[kind] = true;
      const cv::Scalar c = kind == 0 ? kInitialising : kind == 1 ? kDegraded : kLost;
      const double a = ts[k], b = k + 1 < ts.size() ? ts[k + 1] : ts[k] + last_step;
      if (!bands.empty() && bands.back().colour == c && std::abs(bands.back().b - a) < 1e-12) {
        bands.back().b = b;
      } else {
        bands.push_back({a, b, c});
      }
    }
  }

  const int top = 96, gap_px = 38, bottom = 62, left = 110, right = 110;
  const int h = (kH - top - bottom - 2 * gap_px) / 3;
  const auto maxAbs = [](const std::vector<double>* s, int n) {
    double m = 0;
    for (int k = 0; k < n; ++k) {
      for (double x : s[k]) {
        if (std::isfinite(x)) m = std::max(m, std::abs(x));
      }
    }
    return m;
  };
  std::vector<Axes> axes(3);
  for (int p = 0; p < 3; ++p) {
    Axes& ax = axes[p];
    ax.box = cv::Rect(left, top + p * (h + gap_px), kW - left - right, h);
    ax.x0 = tmin;
    ax.x1 = tmax;
    ax.xstep = niceStep(tmax - tmin, 12);
    cv::Mat roi = img(ax.box);
    for (const Band& b : bands) {
      cv::rectangle(roi, cv::Point(static_cast<int>(ax.pixel(b.a, 0).x), 0),
                    cv::Point(static_cast<int>(ax.pixel(b.b, 0).x), ax.box.height), b.colour,
                    cv::FILLED);
    }
  }

  // Panel 1: |position error| (left scale) and rotation error (right scale, same grid).
  {
    Axes& ax = axes[0];
    const double m = std::max(maxAbs(&pos, 1) * 1.05, 0.01);
    ax.ystep = niceStep(m, 4);
    const int n = std::max(1, static_cast<int>(std::ceil(m / ax.ystep - 1e-9)));
    ax.y0 = 0;
    ax.y1 = n * ax.ystep;
    drawFrame(img, ax, "", "position error [mm]", false, kPosColour);
    const double rstep = niceCeil(std::max(maxAbs(&rot, 1) * 1.05, 0.01) / n);
    drawRightAxis(img, ax, n * rstep, n, "rotation error [deg]", kRotColour);
    std::vector<double> rot_scaled;
    for (double x : rot) rot_scaled.push_back(x / rstep * ax.ystep);
    plotLine(img, ax, t, pos, t, gap, kPosColour, 2);
    plotLine(img, ax, t, rot_scaled, t, gap, kRotColour, 2);
    legendRow(img, {ax.box.x, ax.box.y - 14}, Align::kLeft,
              {{"position |p_gt - p_est| (left scale)", kPosColour},
               {"rotation |Log(R_gt^T R_est)| (right scale)", kRotColour}});
    std::vector<LegendItem> items;
    const char* names[3] = {"initialising", "degraded", "lost"};
    const cv::Scalar colours[3] = {kInitialising, kDegraded, kLost};
    for (int k = 0; k < 3; ++k) {
      if (seen[k]) items.push_back({names[k], colours[k], LegendItem::kPatch});
    }
    if (!status)
      items.push_back({"no status file", kInk, LegendItem::kText});
    else if (!items.empty())
      items.insert(items.begin(), {"status:", kInk, LegendItem::kText});
    else
      items.push_back({"status: tracking throughout", kInk, LegendItem::kText});
    legendRow(img, {ax.box.x + ax.box.width, ax.box.y - 14}, Align::kRight, items);
  }
  // Panels 2 and 3: ξ = T_gt ⊖ T_est (T = T_c_w), rotation part ω and translation part υ.
  const char* comp[2] = {"omega", "upsilon"};
  const char* unit[2] = {"deg", "mm"};
  for (int p = 1; p < 3; ++p) {
    Axes& ax = axes[p];
    const std::vector<double>* s = p == 1 ? w : v;
    const double m = std::max(maxAbs(s, 3) * 1.08, 0.01);
    ax.ystep = niceStep(2 * m, 6);
    ax.y1 = std::ceil(m / ax.ystep - 1e-9) * ax.ystep;
    ax.y0 = -ax.y1;
    const bool last = p == 2;
    drawFrame(img, ax, last ? "time since the first ground-truth frame [s]" : "",
              std::string(comp[p - 1]) + " [" + unit[p - 1] + "]", last);
    std::vector<LegendItem> items;
    for (int k = 0; k < 3; ++k) {
      plotLine(img, ax, t, s[k], t, gap, kAxisColour[k], 2);
      items.push_back({std::string(comp[p - 1]) + "_" + "xyz"[k], kAxisColour[k]});
    }
    legendRow(img, {ax.box.x, ax.box.y - 14}, Align::kLeft, items);
    legendRow(img, {ax.box.x + ax.box.width, ax.box.y - 14}, Align::kRight,
              {{p == 1 ? "xi = [omega, upsilon] = T_gt (-) T_est = Log(T_gt^-1 T_est), T = T_c_w"
                       : "upsilon ~ p_gt - p_est in w for small rotation errors",
                kInk, LegendItem::kText}});
  }
  if (r.frames == 0) {
    label(img, "no estimated pose matches a ground-truth stamp (within 1 ms)", {kW / 2, kH / 2},
          Align::kCentre, 0.9, kLost, 2);
  }
  save(png, img);
}

void writePlots(const std::string& dir, const Trajectory& gt, const Trajectory& est,
                const EvalResult& r, const std::vector<FrameStatus>* status,
                const std::string& title_text) {
  std::error_code ec;
  std::filesystem::create_directories(dir, ec);
  if (ec) throw InputError(dir + ": cannot create (" + ec.message() + ")");
  writeTrajectoryPlot(dir + "/trajectory.png", gt, est, title_text);
  writeErrorPlot(dir + "/errors.png", gt, r, status, title_text);
}

}  // namespace trocar

namespace trocar {

void writeVariantsPlot(const std::string& png, const Trajectory& gt,
                       const std::vector<std::string>& names, const std::vector<EvalResult>& results,
                       const std::string& title_text) {
  static const cv::Scalar colours[] = {cv::Scalar(40, 40, 200), cv::Scalar(30, 150, 230),
                                       cv::Scalar(60, 160, 40), cv::Scalar(190, 100, 20),
                                       cv::Scalar(140, 60, 150), cv::Scalar(90, 90, 90)};
  cv::Mat img(kH, kW, CV_8UC3, kWhite);
  title(img, title_text, "error against the exact ground truth over time, one line per variant");
  const int64_t t0 = gt.empty() ? 0 : gt.t_ns.front();
  double tmax = gt.empty() ? 1 : (gt.t_ns.back() - t0) * 1e-9;
  double pmax = 0.01, rmax = 0.01;
  std::vector<std::vector<double>> ts(results.size());
  for (size_t v = 0; v < results.size(); ++v) {
    for (int64_t t : results[v].t_ns) ts[v].push_back((t - t0) * 1e-9), tmax = std::max(tmax, ts[v].back());
    for (double x : results[v].pos_err_mm) if (std::isfinite(x)) pmax = std::max(pmax, x);
    for (double x : results[v].rot_err_deg) if (std::isfinite(x)) rmax = std::max(rmax, x);
  }
  const int top = 96, gap_px = 48, bottom = 62, left = 110, right = 60;
  const int h = (kH - top - bottom - gap_px) / 2;
  for (int p = 0; p < 2; ++p) {
    Axes ax;
    ax.box = cv::Rect(left, top + p * (h + gap_px), kW - left - right, h);
    ax.x0 = 0, ax.x1 = tmax, ax.xstep = niceStep(tmax, 12);
    const double m = (p == 0 ? pmax : rmax) * 1.05;
    ax.ystep = niceStep(m, 5);
    ax.y0 = 0, ax.y1 = std::ceil(m / ax.ystep - 1e-9) * ax.ystep;
    drawFrame(img, ax, p == 1 ? "time since the first ground-truth frame [s]" : "",
              p == 0 ? "position error [mm]" : "rotation error [deg]", p == 1);
    std::vector<LegendItem> items;
    for (size_t v = 0; v < results.size(); ++v) {
      const double step = medianStep(ts[v]);
      const double gap = step > 0 ? 3 * step : std::numeric_limits<double>::infinity();
      const cv::Scalar& c = colours[v % 6];
      plotLine(img, ax, ts[v], p == 0 ? results[v].pos_err_mm : results[v].rot_err_deg, ts[v], gap, c, 2);
      items.push_back({names[v] + (p == 0 ? "  ATE " + fmt("%.2f", results[v].ate_rmse_mm) + " mm"
                                          : "  " + fmt("%.2f", results[v].rot_rmse_deg) + " deg"),
                       c});
    }
    legendRow(img, {ax.box.x, ax.box.y - 14}, Align::kLeft, items);
  }
  save(png, img);
}

}  // namespace trocar
