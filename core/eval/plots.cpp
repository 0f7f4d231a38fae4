#include "core/eval/plots.h"

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <filesystem>
#include <limits>
#include <opencv2/imgcodecs.hpp>
#include <opencv2/imgproc.hpp>

#include "core/eval/plot_canvas.h"
#include "core/util/error.h"

namespace trocar {

using namespace plot;  // NOLINT: the figures' own drawing kit

namespace {

// Camera centres per axis, in mm.
std::vector<double> coords(const Trajectory& t, int k) {
  std::vector<double> v;
  for (const SE3d& T : t.T_w_c) v.push_back(T.translation()[k] * 1e3);
  return v;
}

std::vector<double> times(const Trajectory& t) {
  std::vector<double> v;
  for (int64_t x : t.t_ns) v.push_back((x - t.t_ns.front()) * 1e-9);
  return v;
}

// A line is broken where samples are more than three steps apart.
double gapOf(const std::vector<double>& t) {
  const double step = medianStep(t);
  return step > 0 ? 3 * step : std::numeric_limits<double>::infinity();
}

// View box: gt and est, but est only up to one gt extent beyond gt, so a diverged estimate
// cannot shrink the ground truth to a dot (its line runs off the panel instead).
void viewBox(const std::vector<double>* g, const std::vector<double>* e, double* lo, double* hi) {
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
}

// The trocar (origin of w): marked if in view, else an arrow at the edge pointing to it,
// labelled with its distance from the view's centre.
void drawTrocar(cv::Mat& img, const Axes& ax, double dist_mm) {
  const int width = ax.box.width, height = ax.box.height;
  cv::Mat roi = img(ax.box);
  const cv::Point2d o = ax.pixel(0, 0), c(0.5 * width, 0.5 * height);
  const cv::Point off(ax.box.x, ax.box.y);
  if (o.x >= 0 && o.x < width && o.y >= 0 && o.y < height) {
    const cv::Point po(static_cast<int>(o.x), static_cast<int>(o.y));
    cv::drawMarker(roi, po, kInk, cv::MARKER_TILTED_CROSS, 16, 2, cv::LINE_AA);
    label(img, "trocar", po + off + cv::Point(12, -12), Align::kLeft, 0.5, kInk);
    return;
  }
  const cv::Point2d d = o - c;
  const double s = std::min(std::abs((0.5 * width - 30) / (d.x == 0 ? 1e-9 : d.x)),
                            std::abs((0.5 * height - 30) / (d.y == 0 ? 1e-9 : d.y)));
  const cv::Point2d u = d / std::hypot(d.x, d.y);
  const cv::Point2d tip = c + s * d, tail = tip - 50 * u;
  cv::arrowedLine(roi, tail, tip, kInk, 2, cv::LINE_AA, 0, 0.3);
  const cv::Point at =
      cv::Point(static_cast<int>(tail.x - 20 * u.x), static_cast<int>(tail.y - 20 * u.y)) + off;
  label(img, "trocar " + fmt("%.0f", dist_mm) + " mm", at,
        u.x > 0.3    ? Align::kRight
        : u.x < -0.3 ? Align::kLeft
                     : Align::kCentre,
        0.5, kInk);
}

}  // namespace

void writeTrajectoryPlot(const std::string& png, const Trajectory& gt, const Trajectory& est,
                         const std::string& title_text) {
  cv::Mat img(kH, kW, CV_8UC3, kWhite);
  title(img, title_text, "camera centres in the world frame w (origin at the trocar, z up)");
  std::vector<double> g[3], e[3];
  for (int k = 0; k < 3; ++k) g[k] = coords(gt, k), e[k] = coords(est, k);
  double lo[3], hi[3];
  viewBox(g, e, lo, hi);
  const std::vector<double> tg = times(gt), te = times(est);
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
    drawTrocar(img, ax, dist);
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

namespace {

// Status bands behind the error lines: each status row holds until the next one.
struct Band {
  double a, b;
  cv::Scalar colour;
};

std::vector<Band> statusBands(const std::vector<FrameStatus>& status, int64_t t0, bool* seen) {
  std::vector<Band> bands;
  std::vector<double> ts;
  for (const FrameStatus& s : status) ts.push_back((s.t_ns - t0) * 1e-9);
  const double last_step = medianStep(ts);
  for (size_t k = 0; k < status.size(); ++k) {
    const std::string& s = status[k].status;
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
  return bands;
}

double maxAbs(const std::vector<double>* s, int n) {
  double m = 0;
  for (int k = 0; k < n; ++k) {
    for (double x : s[k]) {
      if (std::isfinite(x)) m = std::max(m, std::abs(x));
    }
  }
  return m;
}

// Panel 1: |position error| (left scale) and rotation error (right scale, same grid), with the
// legend of the status bands.
void errorPanel(cv::Mat& img, Axes& ax, const std::vector<double>& t, const EvalResult& r,
                double gap, const bool* seen, bool have_status) {
  const std::vector<double>& pos = r.pos_err_mm;
  const std::vector<double>& rot = r.rot_err_deg;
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
  if (!have_status)
    items.push_back({"no status file", kInk, LegendItem::kText});
  else if (!items.empty())
    items.insert(items.begin(), {"status:", kInk, LegendItem::kText});
  else
    items.push_back({"status: tracking throughout", kInk, LegendItem::kText});
  legendRow(img, {ax.box.x + ax.box.width, ax.box.y - 14}, Align::kRight, items);
}

// Panels 2 and 3: ξ = T_gt ⊖ T_est (T = T_c_w), rotation part ω (p 1) and translation part υ.
void componentPanel(cv::Mat& img, Axes& ax, int p, const std::vector<double>& t,
                    const std::vector<double>* s, double gap) {
  const char* comp[2] = {"omega", "upsilon"};
  const char* unit[2] = {"deg", "mm"};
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
  legendRows(img, {ax.box.x, ax.box.y - 14}, items);
  legendRow(img, {ax.box.x + ax.box.width, ax.box.y - 14}, Align::kRight,
            {{p == 1 ? "xi = [omega, upsilon] = T_gt (-) T_est = Log(T_gt^-1 T_est), T = T_c_w"
                     : "upsilon ~ p_gt - p_est in w for small rotation errors",
              kInk, LegendItem::kText}});
}

}  // namespace

void writeErrorPlot(const std::string& png, const Trajectory& gt, const EvalResult& r,
                    const std::vector<FrameStatus>* status, const std::string& title_text) {
  cv::Mat img(kH, kW, CV_8UC3, kWhite);
  title(img, title_text, summary(r));
  const int64_t t0 = !gt.empty() ? gt.t_ns.front() : !r.t_ns.empty() ? r.t_ns.front() : 0;
  const auto sec = [t0](int64_t t) { return (t - t0) * 1e-9; };

  std::vector<double> t, w[3], v[3];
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
  const double gap = gapOf(t);
  bool seen[3] = {false, false, false};
  const std::vector<Band> bands = status ? statusBands(*status, t0, seen) : std::vector<Band>{};

  const int top = 96, gap_px = 38, bottom = 62, left = 110, right = 110;
  const int h = (kH - top - bottom - 2 * gap_px) / 3;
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
  errorPanel(img, axes[0], t, r, gap, seen, status != nullptr);
  componentPanel(img, axes[1], 1, t, w, gap);
  componentPanel(img, axes[2], 2, t, v, gap);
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
                       const std::vector<std::string>& names,
                       const std::vector<EvalResult>& results, const std::string& title_text) {
  cv::Mat img(kH, kW, CV_8UC3, kWhite);
  title(img, title_text, "error against the exact ground truth over time, one line per variant");
  const int64_t t0 = gt.empty() ? 0 : gt.t_ns.front();
  double tmax = gt.empty() ? 1 : (gt.t_ns.back() - t0) * 1e-9;
  double pmax = 0.01, rmax = 0.01;
  std::vector<std::vector<double>> ts(results.size());
  for (size_t v = 0; v < results.size(); ++v) {
    for (int64_t t : results[v].t_ns)
      ts[v].push_back((t - t0) * 1e-9), tmax = std::max(tmax, ts[v].back());
    for (double x : results[v].pos_err_mm)
      if (std::isfinite(x)) pmax = std::max(pmax, x);
    for (double x : results[v].rot_err_deg)
      if (std::isfinite(x)) rmax = std::max(rmax, x);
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
      const cv::Scalar c = seriesColour(v, results.size());
      plotLine(img, ax, ts[v], p == 0 ? results[v].pos_err_mm : results[v].rot_err_deg, ts[v], gap,
               c, 2);
      items.push_back({names[v] + (p == 0 ? "  ATE " + fmt("%.2f", results[v].ate_rmse_mm) + " mm"
                                          : "  " + fmt("%.2f", results[v].rot_rmse_deg) + " deg"),
                       c});
    }
    legendRows(img, {ax.box.x, ax.box.y - 14}, items);
  }
  save(png, img);
}

}  // namespace trocar
