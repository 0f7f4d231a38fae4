#include "core/calib/time_offset.h"

#include <Eigen/Eigenvalues>
#include <algorithm>
#include <cmath>
#include <cstdio>
#include <string>

#include "core/calib/procrustes.h"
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

  // Mean angular velocities (rad/s, each track's own frame) over interval j at offset δ.
  void velocities(size_t j, int64_t delta, Eigen::Vector3d* ref, Eigen::Vector3d* sensor) const {
    const Interval& i = intervals_[j];
    const double dt = static_cast<double>(i.b - i.a) * 1e-9;
    const int64_t r = sensor_slower_ ? -delta : 0, s = sensor_slower_ ? 0 : delta;
    *ref = ref_.between(i.a + r, i.b + r).log() / dt;
    *sensor = sensor_.between(i.a + s, i.b + s).log() / dt;
  }
  // Their norms, the angular speeds.
  void speeds(size_t j, int64_t delta, double* ref, double* sensor) const {
    Eigen::Vector3d r, s;
    velocities(j, delta, &r, &s);
    *ref = r.norm(), *sensor = s.norm();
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

  // min over R of 1/n Σ |ω_s,j − R ω_ref,j|², and the R (R_s_ref: Kabsch, by SVD).
  double vectorCost(int64_t delta, Eigen::Matrix3d* R_s_ref) const {
    std::vector<Eigen::Vector3d> r(intervals_.size()), s(intervals_.size());
    Eigen::Matrix3d H = Eigen::Matrix3d::Zero();
    for (size_t j = 0; j < intervals_.size(); ++j) {
      velocities(j, delta, &r[j], &s[j]);
      H += r[j] * s[j].transpose();
    }
    const Eigen::Matrix3d R = nearestRotation(H.transpose());  // H = Σ r sᵀ
    double sum = 0;
    for (size_t j = 0; j < intervals_.size(); ++j) sum += (s[j] - R * r[j]).squaredNorm();
    if (R_s_ref) *R_s_ref = R;
    return sum / static_cast<double>(intervals_.size());
  }

  // Σ_j ω_ref,j ω_ref,jᵀ at δ: how many directions the motion turned about.
  Eigen::Matrix3d referenceScatter(int64_t delta) const {
    Eigen::Matrix3d S = Eigen::Matrix3d::Zero();
    for (size_t j = 0; j < intervals_.size(); ++j) {
      Eigen::Vector3d r, s;
      velocities(j, delta, &r, &s);
      S += r * r.transpose();
    }
    return S;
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

namespace {

// The minimum of f over [lo, hi]: a grid of `step`, then golden section between the best
// point's neighbours. `at_edge` says whether the grid's best was an end point.
template <typename F>
int64_t minimise(const F& f, int64_t lo, int64_t hi, int64_t step, bool* at_edge) {
  int64_t best = lo;
  double f_best = f(lo);
  for (int64_t d = lo + step; d <= hi; d += step) {
    const double v = f(d);
    if (v < f_best) best = d, f_best = v;
  }
  *at_edge = best == lo || best + step > hi;
  return goldenMinimum(f, best - step, best + step);
}

// Formal 1σ of the minimum δ̂ of f = 1/n Σ r_j²: f ≈ f0 + ½ f'' (δ − δ̂)² and Σ J² = n f''/2
// for J = ∂r_j/∂δ, so σ² = f0 / (n f''/2) (white residuals; overlapping windows are not).
template <typename F>
double sigmaAt(const F& f, int64_t d, int n, int64_t h) {
  const double f0 = f(d);
  const double f2 = (f(d + h) - 2 * f0 + f(d - h)) / (static_cast<double>(h) * h);
  return f2 > 0 ? std::sqrt(f0 / (n * f2 / 2)) : INFINITY;
}

// Stage 1, speeds alone: the grid over the whole search, its checks, the refined minimum.
void bySpeeds(const Matcher& m, const TimeOffsetOptions& o, TimeOffsetResult* r) {
  size_t best = 0;
  for (int64_t d = o.guess_ns - o.search_ns; d <= o.guess_ns + o.search_ns; d += o.step_ns) {
    r->grid_offset_s.push_back(static_cast<double>(d) * 1e-9);
    r->grid_cost.push_back(m.cost(d));
    if (r->grid_cost.back() < r->grid_cost[best]) best = r->grid_cost.size() - 1;
  }
  // Flat first (it has valleys everywhere), then two valleys, then one outside the search.
  std::vector<double> sorted = r->grid_cost;
  std::nth_element(sorted.begin(), sorted.begin() + sorted.size() / 2, sorted.end());
  r->contrast = sorted[sorted.size() / 2] / std::max(r->grid_cost[best], 1e-300);
  if (r->contrast < o.min_contrast) {
    throw InputError("the cost hardly depends on the offset (median/best " +
                     std::to_string(r->contrast) + "): too little or too uniform rotation");
  }
  checkSingleValley(*r, best, o);
  if (best == 0 || best + 1 == r->grid_cost.size()) {
    throw InputError("the best offset is at the edge of the search (" +
                     ms(r->grid_offset_s[best] * 1e9) + "): widen it or move its centre");
  }
  const int64_t d_best = std::llround(r->grid_offset_s[best] * 1e9);
  const auto f = [&](int64_t d) { return m.cost(d); };
  r->speed_offset_ns = goldenMinimum(f, d_best - o.step_ns, d_best + o.step_ns);
  r->speed_sigma_ns = sigmaAt(f, r->speed_offset_ns, r->intervals, o.step_ns / 2);
}

// Stage 2, the velocities with the rotation between the frames solved at each δ, around
// stage 1's answer. Directions carry timing that speeds lose: a sweep at a steady speed still
// turns its axis.
void byVelocities(const Matcher& m, TimeOffsetResult* r) {
  const auto f = [&](int64_t d) { return m.vectorCost(d, nullptr); };
  int64_t reach =
      std::clamp<int64_t>(static_cast<int64_t>(5 * r->speed_sigma_ns), 10'000'000, 50'000'000);
  bool at_edge = false;
  int64_t d =
      minimise(f, r->speed_offset_ns - reach, r->speed_offset_ns + reach, 1'000'000, &at_edge);
  if (at_edge && reach < 50'000'000) {
    reach = 50'000'000;
    d = minimise(f, r->speed_offset_ns - reach, r->speed_offset_ns + reach, 1'000'000, &at_edge);
  }
  if (at_edge) {
    throw InputError("speeds put the offset at " + ms(static_cast<double>(r->speed_offset_ns)) +
                     ", velocities more than " + ms(static_cast<double>(reach)) +
                     " away: the rotation between the two frames does not hold still");
  }
  r->offset_ns = d;
  Eigen::Matrix3d R;
  r->residual_rms_rad_s = std::sqrt(m.vectorCost(d, &R));
  r->R_s_ref = SO3d::fromMatrix(R);
  r->sigma_ns = sigmaAt(f, d, r->intervals, 500'000);
  // The rotation's worst axis e has variance σ²/(eᵀ(tr S − S)e) for S = Σ ω ωᵀ and σ² the
  // per-axis residual; the worst is about S's largest eigenvector: σ²/(λ2 + λ3).
  const Eigen::Vector3d lambda =
      Eigen::SelfAdjointEigenSolver<Eigen::Matrix3d>(m.referenceScatter(d)).eigenvalues();
  r->excitation = lambda(2) > 0 ? lambda(1) / lambda(2) : 0;
  r->rotation_sigma_rad =
      lambda(0) + lambda(1) > 0
          ? std::sqrt(r->residual_rms_rad_s * r->residual_rms_rad_s / 3 / (lambda(0) + lambda(1)))
          : INFINITY;
}

// Stage 3, for a sensor of attitudes (an IR tracker): A_j = X B_j(δ) Y with A_j its attitude
// at its stamp s_j, B_j = R_ref(s_j − δ), X between the two worlds and Y = R_ref_s, both
// solved at each δ by alternating Procrustes steps from stage 2's Y. Each pose counts once,
// where a difference over a window counts two and divides by the window: for a tracker's
// 0.1° at 20 Hz and a scope turning at 6.5°/s that is the difference between 1 and 6 ms.
class AttitudeMatcher {
 public:
  AttitudeMatcher(const RotationTrack& ref, const RotationTrack& sensor, int64_t lo, int64_t hi,
                  const SO3d& Y0)
      : ref_(ref), Y0_(Y0.matrix()) {
    for (int64_t s : sensor.stamps()) {
      if (!ref.covers(s - hi, s - lo)) continue;
      t_.push_back(s);
      A_.push_back(sensor.attitude(s).matrix());
    }
  }
  size_t size() const { return t_.size(); }

  // Mean squared angle of (X B_j Y)ᵀ A_j at the X, Y solved for δ.
  double cost(int64_t delta, Eigen::Matrix3d* Y_out = nullptr) const {
    std::vector<Eigen::Matrix3d> B(t_.size());
    for (size_t j = 0; j < t_.size(); ++j) B[j] = ref_.attitude(t_[j] - delta).matrix();
    // One X for the whole recording: an X per few seconds (against a reference whose world
    // drifts) took part of the timing with it, 2.1 → 3.9 ms off on a 20 s sweep.
    Eigen::Matrix3d X, Y = Y0_;
    for (int it = 0; it < 8; ++it) {
      Eigen::Matrix3d Mx = Eigen::Matrix3d::Zero(), My = Eigen::Matrix3d::Zero();
      for (size_t j = 0; j < t_.size(); ++j) Mx += A_[j] * Y.transpose() * B[j].transpose();
      X = nearestRotation(Mx);
      for (size_t j = 0; j < t_.size(); ++j) My += B[j].transpose() * X.transpose() * A_[j];
      Y = nearestRotation(My);
    }
    double sum = 0;
    for (size_t j = 0; j < t_.size(); ++j)
      sum += SO3d::fromMatrix((X * B[j] * Y).transpose() * A_[j]).log().squaredNorm();
    if (Y_out) *Y_out = Y;
    return sum / static_cast<double>(t_.size());
  }

 private:
  const RotationTrack& ref_;
  Eigen::Matrix3d Y0_;
  std::vector<int64_t> t_;
  std::vector<Eigen::Matrix3d> A_;
};

void byAttitudes(const RotationTrack& ref, const RotationTrack& sensor, const TimeOffsetOptions& o,
                 TimeOffsetResult* r) {
  const int64_t reach =
      std::clamp<int64_t>(static_cast<int64_t>(5 * r->sigma_ns), 10'000'000, 50'000'000);
  const AttitudeMatcher m(ref, sensor, r->offset_ns - reach - 1'000'000,
                          r->offset_ns + reach + 1'000'000, r->R_s_ref.inverse());
  if (static_cast<int>(m.size()) < o.min_intervals) return;  // stage 2's answer stands
  const auto f = [&](int64_t d) { return m.cost(d); };
  bool at_edge = false;
  const int64_t d = minimise(f, r->offset_ns - reach, r->offset_ns + reach, 1'000'000, &at_edge);
  if (at_edge) return;  // not near stage 2's answer: a drifting reference; keep stage 2's
  r->velocity_offset_ns = r->offset_ns;
  r->offset_ns = d;
  Eigen::Matrix3d Y;
  r->attitude_rms_rad = std::sqrt(m.cost(d, &Y));
  r->R_s_ref = SO3d::fromMatrix(Y.transpose());
  r->sigma_ns = sigmaAt(f, d, static_cast<int>(m.size()), 500'000);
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
  bySpeeds(m, o, &r);
  byVelocities(m, &r);
  r.velocity_offset_ns = r.offset_ns;
  if (o.match_attitudes && ref.absolute() && sensor.absolute()) byAttitudes(ref, sensor, o, &r);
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
