#include "drivers/metamotion/stamp_dejitter.h"

#include <algorithm>
#include <cmath>
#include <limits>

namespace trocar {

StampDejitter::StampDejitter(const DejitterOptions& options) : opt_(options) {
  nominal_ = 1e9 / std::max(options.rate_hz, 1e-3);
  period_ = nominal_;
}

void StampDejitter::reset() {
  count_ = 0;
  head_ = 0;
  next_k_ = 0;
  period_ = nominal_;
}

void StampDejitter::push(const Point& p) {
  ring_[head_] = p;
  head_ = (head_ + 1) % kCapacity;
  count_ = std::min(count_ + 1, kCapacity);
}

void StampDejitter::dropOlderThan(int64_t t) {
  while (count_ > 2 && point(0).a < t) --count_;
}

double StampDejitter::envelope(size_t first, size_t* at) const {
  double best = std::numeric_limits<double>::infinity();
  *at = first;
  for (size_t i = first; i < count_; ++i) {
    const Point& p = point(i);
    const double r = static_cast<double>(p.a) - static_cast<double>(p.k) * period_;
    if (r < best) {
      best = r;
      *at = i;
    }
  }
  return best;
}

// The board's true period: the slope of the lower convex hull of (index, arrival) where it
// spans the middle of the window. The hull touches only the arrivals with the least latency,
// and with two crystals beating (the board's sample clock against the radio's connection
// events) those come in runs a second or more apart: a hull edge joins such runs, where the
// minima of fixed sub-windows would not.
void StampDejitter::estimatePeriod() {
  if (count_ < 8) return;
  const Point& p0 = point(0);
  const int64_t span = point(count_ - 1).k - p0.k;
  if (span < 100) return;  // half a second at 200 Hz: shorter baselines are mostly jitter
  size_t n = 0;
  for (size_t i = 0; i < count_; ++i) {
    const double x = static_cast<double>(point(i).k - p0.k);
    const double y = static_cast<double>(point(i).a - p0.a);
    while (n >= 2) {
      const Hull &a = hull_[n - 2], &b = hull_[n - 1];
      if ((b.x - a.x) * (y - a.y) - (b.y - a.y) * (x - a.x) > 0) break;  // a left turn
      --n;
    }
    hull_[n++] = {x, y};
  }
  const double mid = 0.5 * static_cast<double>(span);
  size_t e = 1;
  while (e + 1 < n && hull_[e].x < mid) ++e;
  if (n < 2 || hull_[e].x - hull_[e - 1].x < 0.1 * static_cast<double>(span)) return;
  const double slope = (hull_[e].y - hull_[e - 1].y) / (hull_[e].x - hull_[e - 1].x);
  period_ += 0.3 * (slope - period_);
  const double lo = nominal_ * (1 - opt_.max_rate_error), hi = nominal_ * (1 + opt_.max_rate_error);
  period_ = std::clamp(period_, lo, hi);
}

// Every arrival of the last loss window sits most of a period or more above the envelope of
// the window before it: samples were lost in between. (Adjacent windows, so that what is left
// of an error in the period estimate adds little.) *periods: how many, not yet rounded.
bool StampDejitter::lossDetected(int packet, double* periods) {
  const int64_t newest = point(count_ - 1).a;
  if (newest - point(0).a < 2 * opt_.loss_window_ns) return false;
  size_t recent = count_, before_first = 0;
  while (recent > 0 && point(recent - 1).a >= newest - opt_.loss_window_ns) --recent;
  while (before_first < recent && point(before_first).a < newest - 2 * opt_.loss_window_ns)
    ++before_first;
  if (before_first == recent || recent == count_) return false;
  const auto residual = [&](size_t i) {
    return static_cast<double>(point(i).a) - static_cast<double>(point(i).k) * period_;
  };
  double before = std::numeric_limits<double>::infinity();
  for (size_t i = before_first; i < recent; ++i) before = std::min(before, residual(i));
  size_t at = 0;
  const double after = envelope(recent, &at);
  if (after - before < opt_.latency_spread_ns) return false;
  // The gap began after the last point still on the old envelope.
  size_t gap = recent;
  while (gap > before_first && residual(gap - 1) - before >= opt_.latency_spread_ns) --gap;
  // After the gap the least latency of a window lies anywhere in [0, spread]: take the middle.
  // Boards lose whole notifications: a multiple of the packet's samples.
  const double excess = (after - before - 0.5 * opt_.latency_spread_ns) / period_;
  const int64_t m = packet * std::max<int64_t>(1, std::llround(excess / packet));
  *periods = static_cast<double>(m);
  for (size_t i = gap; i < count_; ++i)
    ring_[(head_ + kCapacity - count_ + i) % kCapacity].k += m;
  return true;
}

// A stall (no packet for longer than normal delivery ever leaves) drains in a burst of
// back-to-back packets. The first packet after the burst at normal spacing left the board at
// normal latency, so where it sits above the envelope by more than the link's spread, whole
// notifications were lost in the stall (a board queue that overflowed): counted now, rather
// than a loss window later.
int StampDejitter::afterStall(int64_t arrival_ns, int n, double expected) {
  const double packet = static_cast<double>(n) * period_;
  const double gap = static_cast<double>(arrival_ns - point(count_ - 1).a);
  if (gap > 2.0 * packet + opt_.latency_spread_ns) {
    draining_ = true;
    confirmed_ = 0;
    least_excess_ = std::numeric_limits<double>::infinity();
    return 0;
  }
  if (!draining_ || (confirmed_ == 0 && gap < 0.75 * packet)) return 0;
  // The backlog is over. Three packets in a row above the spread: one late packet is the host
  // (a busy machine delays a read by milliseconds), three are the board's lost samples.
  least_excess_ = std::min(least_excess_, static_cast<double>(arrival_ns) - expected);
  if (++confirmed_ < kConfirmPackets) return 0;
  draining_ = false;
  const double excess = least_excess_;
  if (excess <= opt_.latency_spread_ns) return 0;
  const int64_t m = n * std::llround((excess - 0.5 * opt_.latency_spread_ns) / packet);
  if (m <= 0) return 0;
  next_k_ += m;
  counters_.lost += static_cast<uint64_t>(m);
  ++counters_.gaps;
  return static_cast<int>(m);
}

int StampDejitter::process(int64_t arrival_ns, int n, int64_t* out) {
  if (n <= 0) return 0;
  int lost = 0;
  if (count_ > 0) {
    size_t at = 0;
    const double o = envelope(0, &at);
    const double expected = o + static_cast<double>(next_k_ + n - 1) * period_;
    if (static_cast<double>(arrival_ns) < expected - 2.0 * period_) {  // the stream restarted
      ++counters_.relocks;
      count_ = 0;
      next_k_ = 0;
    } else if (arrival_ns - point(count_ - 1).a > opt_.loss_window_ns) {
      // Silence longer than any stall that drains: the board sampled on, nothing came.
      const double excess = (static_cast<double>(arrival_ns) - expected) / period_;
      const int64_t m = n * std::llround(std::max(0.0, excess) / n);
      next_k_ += m;
      lost += static_cast<int>(m);
      counters_.lost += static_cast<uint64_t>(m);
      counters_.gaps += m > 0;
    } else {
      lost += afterStall(arrival_ns, n, expected);
    }
  }
  push({next_k_ + n - 1, arrival_ns});
  dropOlderThan(arrival_ns - opt_.window_ns);
  estimatePeriod();
  double periods = 0;
  if (lossDetected(n, &periods)) {
    const int m = static_cast<int>(std::llround(periods));
    next_k_ += m;
    lost += m;
    counters_.lost += static_cast<uint64_t>(m);
    ++counters_.gaps;
  }
  size_t at = 0;
  const double o = envelope(0, &at);
  for (int j = 0; j < n; ++j) {
    int64_t s = std::llround(o + static_cast<double>(next_k_ + j) * period_);
    s = std::min(s, arrival_ns);
    if (counters_.samples > 0) s = std::max(s, last_stamp_ + 1);
    out[j] = s;
    last_stamp_ = s;
    ++counters_.samples;
  }
  next_k_ += n;
  return lost;
}

}  // namespace trocar
