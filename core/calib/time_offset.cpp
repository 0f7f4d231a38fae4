#include "core/calib/time_offset.h"

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <string>

#include "core/util/error.h"

namespace trocar {
namespace {

struct Interval {
  int64_t a, b;
};

// The mean spacing of a track's stamps.
double spacing(const RotationTrack& r) {
  const auto& t = r.stamps();
  return static_cast<double>(t.back() - t.front()) / static_cast<double>(t.size() - 1);
}

// The offset's problem: intervals on the slower track, the faster one shifted by δ against it.
class Matcher {
 public:
  Matcher(const RotationTrack& ref, const RotationTrack& sensor, const TimeOffsetOptions& o)
      : ref_(ref), sensor_(sensor), sensor_slower_(spacing(sensor) > spacing(ref)) {
    const int64_t lo = o.guess_ns - o.search_ns, hi = o.guess_ns + o.search_ns;
    const RotationTrack& slow = sensor_slower_ ? sensor : ref;
    const RotationTrack& fast = sensor_slower_ ? ref : sensor;
    // The fast track's time is the slow one's plus δ (sensor faster) or minus δ.
    const int64_t shift_lo = sensor_slower_ ? -hi : lo, shift_hi = sensor_slower_ ? -lo : hi;
    const auto& t = slow.stamps();
    const size_t span = static_cast<size_t>(
        std::max(1.0, std::ceil(static_cast<double>(o.window_ns) / spacing(slow) - 1e-6)));
    for (size_t k = 0; k + span < t.size(); ++k) {
      if (slow.covers(t[k], t[k + span]) && fast.covers(t[k] + shift_lo, t[k + span] + shift_hi))
        intervals_.push_back({t[k], t[k + span]});
    }
  }

  size_t size() const { return intervals_.size(); }

  // Angular speeds (rad/s) of the reference and the sensor over interval j at offset δ.
  void speeds(size_t j, int64_t delta, double* ref, double* sensor) const {
    const Interval& i = intervals_[j];
    const double dt = static_cast<double>(i.b - i.a) * 1e-9;
    if (sensor_slower_) {
      *sensor = sensor_.angle(i.a, i.b) / dt;
      *ref = ref_.angle(i.a - delta, i.b - delta) / dt;
    } else {
      *ref = ref_.angle(i.a, i.b) / dt;
      *sensor = sensor_.angle(i.a + delta, i.b + delta) / dt;
    }
  }
  // The middle of interval j on the reference's clock.
  int64_t middle(size_t j, int64_t delta) const {
    return (intervals_[j].a + intervals_[j].b) / 2 - (sensor_slower_ ? delta : 0);
  }

  double cost(int64_t delta) const {
    double sum = 0;
    for (size_t j = 0; j < intervals_.size(); ++j) {
      double r = 0, s = 0;
      speeds(j, delta, &r, &s);
      sum += (r - s) * (r - s);
    }
    return sum / static_cast<double>(intervals_.size());
  }

  double referenceSpeedRms() const {
    double sum = 0;
    for (size_t j = 0; j < intervals_.size(); ++j) {
      double r = 0, s = 0;
      speeds(j, 0, &r, &s);
      sum += sensor_slower_ ? s * s : r * r;  // the slow track's own interval, δ-free
    }
    return std::sqrt(sum / static_cast<double>(intervals_.size()));
  }

 private:
  const RotationTrack& ref_;
  const RotationTrack& sensor_;
  bool sensor_slower_;
  std::vector<Interval> intervals_;
};

std::string ms(double ns) {
  char b[32];
  std::snprintf(b, sizeof b, "%.1f ms", ns * 1e-6);
  return b;
}

// Golden-section search for the minimum of f over [lo, hi], to 1 µs.
template <typename F>
int64_t goldenMinimum(const F& f, int64_t lo, int64_t hi) {
  const double g = (std::sqrt(5.0) - 1) / 2;
  double a = static_cast<double>(lo), b = static_cast<double>(hi);
  double c = b - g * (b - a), d = a + g * (b - a);
  double fc = f(std::llround(c)), fd = f(std::llround(d));
  while (b - a > 1000.0) {
    if (fc < fd) {
      b = d, d = c, fd = fc;
      c = b - g * (b - a), fc = f(std::llround(c));
    } else {
      a = c, c = d, fc = fd;
      d = a + g * (b - a), fd = f(std::llround(d));
    }
  }
  return std::llround((a + b) / 2);
}

// A second valley of the grid's cost, far from the best and nearly as deep, as an error.
void checkSingleValley(const TimeOffsetResult& r, size_t best, const TimeOffsetOptions& o) {
  const std::vector<double>& c = r.grid_cost;
  for (size_t i = 1; i + 1 < c.size(); ++i) {
    const double far = std::abs(r.grid_offset_s[i] - r.grid_offset_s[best]) * 1e9;
    if (far > static_cast<double>(o.valley_ns) && c[i] <= c[i - 1] && c[i] <= c[i + 1] &&
        c[i] <= o.ambiguity_ratio * c[best]) {
      throw InputError("the offset is ambiguous: valleys at " + ms(r.grid_offset_s[best] * 1e9) +
                       " and " + ms(r.grid_offset_s[i] * 1e9) +
                       " (periodic motion? narrow the search around the right one)");
    }
  }
}

}  // namespace

TimeOffsetResult estimateTimeOffset(const RotationTrack& reference, const RotationTrack& sensor,
                                    const TimeOffsetOptions& o) {
  if (reference.empty() || sensor.empty()) throw InputError("a track has fewer than two stamps");
  if (o.search_ns <= 0 || o.step_ns <= 0 || o.step_ns > o.search_ns)
    throw InputError("the search needs 0 < step <= search");
  const RotationTrack ref = reference.smoothed(o.smooth_half_width);
  const Matcher m(ref, sensor, o);
  TimeOffsetResult r;
  r.intervals = static_cast<int>(m.size());
  if (r.intervals < o.min_intervals) {
    throw InputError("only " + std::to_string(r.intervals) + " intervals are covered by both " +
                     "tracks at every offset tried (at least " + std::to_string(o.min_intervals) +
                     " needed): the recordings barely overlap, or the search is too wide");
  }
  r.speed_rms_rad_s = m.referenceSpeedRms();
  if (r.speed_rms_rad_s < o.min_speed_rad_s) {
    throw InputError("too little rotation to time it: RMS angular speed " +
                     std::to_string(r.speed_rms_rad_s) + " rad/s (turn the scope about)");
  }
  size_t best = 0;
  for (int64_t d = o.guess_ns - o.search_ns; d <= o.guess_ns + o.search_ns; d += o.step_ns) {
    r.grid_offset_s.push_back(static_cast<double>(d) * 1e-9);
    r.grid_cost.push_back(m.cost(d));
    if (r.grid_cost.back() < r.grid_cost[best]) best = r.grid_cost.size() - 1;
  }
  // Flat first (it has valleys everywhere), then two valleys, then one outside the search.
  std::vector<double> sorted = r.grid_cost;
  std::nth_element(sorted.begin(), sorted.begin() + sorted.size() / 2, sorted.end());
  r.contrast = sorted[sorted.size() / 2] / std::max(r.grid_cost[best], 1e-300);
  if (r.contrast < o.min_contrast) {
    throw InputError("the cost hardly depends on the offset (median/best " +
                     std::to_string(r.contrast) + "): too little or too uniform rotation");
  }
  checkSingleValley(r, best, o);
  if (best == 0 || best + 1 == r.grid_cost.size()) {
    throw InputError("the best offset is at the edge of the search (" +
                     ms(r.grid_offset_s[best] * 1e9) + "): widen it or move its centre");
  }
  const int64_t d_best = std::llround(r.grid_offset_s[best] * 1e9);
  r.offset_ns =
      goldenMinimum([&](int64_t d) { return m.cost(d); }, d_best - o.step_ns, d_best + o.step_ns);
  const double f0 = m.cost(r.offset_ns);
  r.residual_rms_rad_s = std::sqrt(f0);
  // f ≈ f0 + ½ f'' (δ − δ̂)², and Σ J² = n f''/2 for J = ∂(r_j)/∂δ: σ² = f0 / (n f''/2).
  const int64_t h = std::max<int64_t>(o.step_ns / 2, 100'000);
  const double f2 = (m.cost(r.offset_ns + h) - 2 * f0 + m.cost(r.offset_ns - h)) /
                    (static_cast<double>(h) * static_cast<double>(h));
  r.sigma_ns = f2 > 0 ? std::sqrt(f0 / (r.intervals * f2 / 2)) : INFINITY;
  return r;
}

SpeedSeries angularSpeeds(const RotationTrack& reference, const RotationTrack& sensor,
                          const TimeOffsetOptions& options, int64_t offset_ns) {
  const RotationTrack ref = reference.smoothed(options.smooth_half_width);
  const Matcher m(ref, sensor, options);
  SpeedSeries s;
  const int64_t t0 = reference.stamps().front();
  for (size_t j = 0; j < m.size(); ++j) {
    double r = 0, v = 0;
    m.speeds(j, offset_ns, &r, &v);
    s.t_s.push_back(static_cast<double>(m.middle(j, offset_ns) - t0) * 1e-9);
    s.reference_rad_s.push_back(r);
    s.sensor_rad_s.push_back(v);
  }
  return s;
}

}  // namespace trocar
