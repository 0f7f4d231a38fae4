#include "core/odometry/gyro_integrator.h"

#include <algorithm>
#include <limits>

#include "core/odometry/rate_pieces.h"

namespace trocar {

GyroIntegrator::GyroIntegrator(const std::vector<ImuCalibration>& imus)
    : imus_(imus), q_(imus.size()) {
  for (auto& q : q_) q.reserve(kCapacity);
}

void GyroIntegrator::add(const ImuSample& s) {
  if (s.imu < 0 || s.imu >= static_cast<int>(imus_.size()) || !s.gyro_i.allFinite() ||
      !s.accel_i.allFinite()) {
    ++dropped_;
    return;
  }
  const ImuCalibration& c = imus_[s.imu];
  const int64_t t = s.t_ns - c.time_offset_ns;
  auto& q = q_[s.imu];
  if (!q.empty() && t <= q.back().t) {
    ++dropped_;
    return;
  }
  if (q.size() == kCapacity) q.erase(q.begin(), q.begin() + kCapacity / 4);
  const SO3d& R_c_i = c.T_c_i.so3();
  q.push_back({t, R_c_i * c.intrinsics.correctGyro(s.gyro_i),
               R_c_i * c.intrinsics.correctAccel(s.accel_i)});
}

// A board whose data lags the newest board's by more than board_lag_ns_ (out of range, a
// stalled link) is not waited for: the others carry on, and integrate() takes it back as soon
// as it covers an interval again.
int64_t GyroIntegrator::coveredUntil() const {
  constexpr int64_t kNone = std::numeric_limits<int64_t>::min();
  int64_t newest = kNone;
  for (const auto& q : q_)
    if (!q.empty()) newest = std::max(newest, q.back().t);
  if (newest == kNone) return kNone;
  int64_t t = std::numeric_limits<int64_t>::max();
  for (const auto& q : q_)
    if (!q.empty() && q.back().t >= newest - board_lag_ns_) t = std::min(t, q.back().t);
  return t;
}

int64_t GyroIntegrator::oldest() const {
  int64_t t = std::numeric_limits<int64_t>::max();
  for (const auto& q : q_)
    if (!q.empty()) t = std::min(t, q.front().t);
  return t;
}

bool GyroIntegrator::integrateBoard(const std::vector<Sample>& q, int64_t t1, int64_t t2,
                                    SO3d* dR) const {
  SO3d R;
  // Gaps longer than 50 ms are not integrated through: the data is missing.
  const bool ok = forEachRatePiece(
      q, t1, t2, max_extrapolation_ns_, 50'000'000, [](const Sample& s) { return s.w_c; },
      [&](const Eigen::Vector3d& w, double dt) { R = R * SO3d::exp(w * dt); });
  if (ok) *dR = R;
  return ok;
}

bool GyroIntegrator::integrate(int64_t t1, int64_t t2, SO3d* dR_c) const {
  if (q_.empty() || t2 < t1) return false;
  SO3d mean;
  int n = 0;
  for (const auto& q : q_) {
    SO3d R;
    if (!integrateBoard(q, t1, t2, &R)) continue;
    // Running mean on SO(3): geodesic step of 1/(n+1) towards the new board's result.
    mean = n == 0 ? R : SO3d::interpolate(mean, R, 1.0 / (n + 1));
    ++n;
  }
  if (n == 0) return false;
  *dR_c = mean;
  return true;
}

bool GyroIntegrator::meanSpecificForce(int64_t t, int64_t window_ns, Eigen::Vector3d* f_c) const {
  Eigen::Vector3d sum = Eigen::Vector3d::Zero();
  int n = 0;
  for (const auto& q : q_)
    for (const Sample& s : q)
      if (s.t <= t && s.t >= t - window_ns) sum += s.f_c, ++n;
  if (n == 0) return false;
  *f_c = sum / n;
  return true;
}

void GyroIntegrator::prune(int64_t t) {
  for (auto& q : q_) {
    // Keep one sample before t - 1 s so integration from the previous frame still works.
    size_t k = 0;
    while (q.size() - k > 2 && q[k + 1].t < t - 1'000'000'000) ++k;
    q.erase(q.begin(), q.begin() + static_cast<ptrdiff_t>(k));
  }
}

}  // namespace trocar
