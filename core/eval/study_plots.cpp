#include "core/eval/study_plots.h"

#include <algorithm>
#include <cmath>

#include "core/eval/plot_canvas.h"

namespace trocar {

using namespace plot;  // NOLINT: the figures' own drawing kit

namespace {

const cv::Scalar kBefore(150, 150, 150), kAfter(200, 110, 30), kTable2(40, 40, 200);

/// |r| below which 99 % of both sample sets lie (at least a tiny positive range).
double range99(const HistogramPanel& p) {
  std::vector<float> a;
  for (float x : p.before) a.push_back(std::abs(x));
  for (float x : p.after) a.push_back(std::abs(x));
  if (a.empty()) return 1;
  const auto at = a.begin() + static_cast<std::ptrdiff_t>(0.99 * static_cast<double>(a.size() - 1));
  std::nth_element(a.begin(), at, a.end());
  return std::max(static_cast<double>(*at), 1e-12);
}

std::vector<double> density(const std::vector<float>& s, double lo, double hi, int bins) {
  std::vector<double> d(static_cast<size_t>(bins), 0.0);
  if (s.empty()) return d;
  const double w = (hi - lo) / bins;
  for (float x : s) {
    const int b = static_cast<int>(std::floor((x - lo) / w));
    if (b >= 0 && b < bins) d[static_cast<size_t>(b)] += 1;
  }
  for (double& v : d) v /= static_cast<double>(s.size()) * w;  // a probability density
  return d;
}

std::string moments(const std::vector<float>& s) {
  double m = 0, v = 0;
  for (float x : s) m += x;
  m /= std::max<size_t>(s.size(), 1);
  for (float x : s) v += (x - m) * (x - m);
  v /= std::max<size_t>(s.size(), 1);
  return "E " + fmt("%.3g", m) + "  Var " + fmt("%.3g", v);
}

void histogramPanel(cv::Mat& img, const Axes& frame, const HistogramPanel& p) {
  const int bins = 41;
  const double r = range99(p) * 1.1;
  std::vector<double> db = density(p.before, -r, r, bins), da = density(p.after, -r, r, bins);
  // Scaled to the highest bin: units as far apart as µT and rad share one tick format.
  double top = 1e-300;
  for (size_t i = 0; i < db.size(); ++i) top = std::max({top, db[i], da[i]});
  for (size_t i = 0; i < db.size(); ++i) db[i] /= top, da[i] /= top;
  Axes ax = frame;
  ax.x0 = -r, ax.x1 = r, ax.xstep = niceStep(2 * r, 4);
  ax.y0 = 0, ax.y1 = 1.1, ax.ystep = 0.2;
  drawFrame(img, ax, p.name + " [" + p.unit + "]", "density / its peak", true);
  std::vector<double> x(bins), t(bins);
  for (int i = 0; i < bins; ++i) x[i] = -r + (i + 0.5) * 2 * r / bins, t[i] = i;
  plotLine(img, ax, x, db, t, 2, kBefore, 2);
  plotLine(img, ax, x, da, t, 2, kAfter, 2);
  if (p.table2_variance > 0) {  // the paper's Var as a zero-mean Gaussian
    std::vector<double> xs, g, ts;
    for (int i = 0; i <= 200; ++i) {
      const double v = -r + i * 2 * r / 200;
      xs.push_back(v), ts.push_back(i);
      g.push_back(std::exp(-0.5 * v * v / p.table2_variance) /
                  std::sqrt(2 * M_PI * p.table2_variance) / top);
    }
    plotLine(img, ax, xs, g, ts, 2, kTable2, 1);
  }
  label(img, "input: " + moments(p.before), {ax.box.x + 8, ax.box.y + 14}, Align::kLeft, 0.45,
        kBefore);
  label(img, "solution: " + moments(p.after), {ax.box.x + 8, ax.box.y + 32}, Align::kLeft, 0.45,
        kAfter);
}

}  // namespace

void writeHistogramPlot(const std::string& png, const std::vector<HistogramPanel>& panels,
                        const std::string& title_text) {
  cv::Mat img(kH, kW, CV_8UC3, kWhite);
  title(img, title_text,
        "each residual type's components: the odometry's keyframes (input) "
        "and the windows' solutions");
  legendRow(img, {kW / 2, 80}, Align::kCentre,
            {{"at the windows' inputs", kBefore},
             {"at their solutions", kAfter},
             {"Table II's Var as a Gaussian", kTable2, LegendItem::kLine, 1}});
  const int cols = 3, top = 110, left = 100, gap_x = 110, gap_y = 110, bottom = 70;
  const int w = (kW - left - 40 - (cols - 1) * gap_x) / cols;
  const int rows = (static_cast<int>(panels.size()) + cols - 1) / cols;
  const int h = (kH - top - bottom - (rows - 1) * gap_y) / std::max(rows, 1);
  for (size_t k = 0; k < panels.size(); ++k) {
    Axes ax;
    const int c = static_cast<int>(k) % cols, r = static_cast<int>(k) / cols;
    ax.box = cv::Rect(left + c * (w + gap_x), top + r * (h + gap_y), w, h);
    histogramPanel(img, ax, panels[k]);
  }
  save(png, img);
}

void writeCurvesPlot(const std::string& png, const std::vector<double>& x,
                     const std::vector<Curve>& curves, const std::string& xlabel,
                     const std::string& ylabel, const std::string& title_text,
                     const std::string& subtitle) {
  cv::Mat img(kH, kW, CV_8UC3, kWhite);
  title(img, title_text, subtitle);
  double lo = 0, hi = 0;
  for (const Curve& c : curves)
    for (double y : c.y)
      if (std::isfinite(y)) lo = std::min(lo, y), hi = std::max(hi, y);
  if (hi - lo < 1e-12) hi = lo + 1;
  Axes ax;
  ax.box = cv::Rect(130, 110, kW - 130 - 60, kH - 110 - 90);
  ax.x0 = x.empty() ? 0 : x.front(), ax.x1 = x.empty() ? 1 : x.back();
  if (ax.x1 <= ax.x0) ax.x1 = ax.x0 + 1;
  ax.xstep = niceStep(ax.x1 - ax.x0, 10);
  ax.ystep = niceStep((hi - lo) * 1.1, 6);
  ax.y0 = std::floor(lo * 1.05 / ax.ystep + 1e-9) * ax.ystep;
  ax.y1 = std::ceil(hi * 1.05 / ax.ystep - 1e-9) * ax.ystep;
  drawFrame(img, ax, xlabel, ylabel, true);
  std::vector<LegendItem> items;
  cv::Mat roi = img(ax.box);
  for (size_t k = 0; k < curves.size(); ++k) {
    const cv::Scalar c = seriesColour(k, curves.size());
    plotLine(img, ax, x, curves[k].y, x, std::numeric_limits<double>::infinity(), c, 2);
    for (size_t i = 0; i < x.size() && i < curves[k].y.size(); ++i)
      if (std::isfinite(curves[k].y[i]))
        cv::circle(roi, ax.fixed(x[i], curves[k].y[i]), 5 << kShift, c, cv::FILLED, cv::LINE_AA,
                   kShift);
    items.push_back({curves[k].name, c});
  }
  legendRows(img, {ax.box.x, ax.box.y - 14}, items);
  save(png, img);
}

}  // namespace trocar
