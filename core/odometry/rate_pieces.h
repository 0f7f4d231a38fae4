#pragma once
// The gyroscope's rate over [t1, t2] as pieces to integrate (paper eq_g), shared by the
// odometry's GyroIntegrator and the window's preintegration so that both integrate alike.
//
// Each sample is the rate at its instant (what a MEMS gyro's output register holds, and what
// the simulator writes). Between two samples the rate is linear; a piece [a, b] inside one
// sample interval is integrated with the rate at its midpoint, exact for a linear rate. After
// the last sample the rate is held. Holding each sample until the next instead (zero-order
// hold) integrates the rate half a sample period late: 2.3 ms at 220 Hz, 0.14° at 60 °/s
// (measured: V1 on a fast-lateral sweep 0.10° -> 0.02° off after 3 s).
#include <Eigen/Core>
#include <algorithm>
#include <cstdint>
#include <iterator>

namespace trocar {

/// Calls piece(rate, dt_s) for each piece of [t1, t2] in order. `q` is sorted by time (member
/// `t`, ns) and `rate(sample)` gives a sample's rate. False if q does not start by t1, ends
/// more than `extrapolation_ns` before t2, or has a gap longer than `max_gap_ns` inside.
template <class Queue, class Rate, class Piece>
bool forEachRatePiece(const Queue& q, int64_t t1, int64_t t2, int64_t extrapolation_ns,
                      int64_t max_gap_ns, Rate&& rate, Piece&& piece) {
  if (q.empty() || q.front().t > t1 || q.back().t < t2 - extrapolation_ns) return false;
  auto it =
      std::upper_bound(q.begin(), q.end(), t1, [](int64_t t, const auto& s) { return t < s.t; });
  --it;  // the sample at or before t1
  for (int64_t t = t1; t < t2;) {
    const auto next = std::next(it);
    if (next != q.end() && next->t - it->t > max_gap_ns) return false;  // data missing
    const int64_t end = next == q.end() ? t2 : std::min(t2, next->t);
    Eigen::Vector3d w = rate(*it);
    if (next != q.end()) {
      const double s = (0.5 * static_cast<double>(t + end) - static_cast<double>(it->t)) /
                       static_cast<double>(next->t - it->t);
      w += s * (rate(*next) - w);
    }
    piece(w, static_cast<double>(end - t) * 1e-9);
    t = end;
    if (next == q.end()) break;
    it = next;
  }
  return true;
}

}  // namespace trocar
