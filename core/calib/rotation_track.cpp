#include "core/calib/rotation_track.h"

#include <algorithm>
#include <stdexcept>

namespace trocar {
namespace {
constexpr double kNsToS = 1e-9;

void countHoles(const std::vector<int64_t>& t, int64_t max_gap_ns, std::vector<int>* before) {
  before->assign(t.size(), 0);
  for (size_t k = 0; k + 1 < t.size(); ++k)
    (*before)[k + 1] = (*before)[k] + (t[k + 1] - t[k] > max_gap_ns ? 1 : 0);
}
}  // namespace

RotationTrack RotationTrack::fromRates(const std::vector<int64_t>& t_ns,
                                       const std::vector<Eigen::Vector3d>& w, int64_t max_gap_ns) {
  if (t_ns.size() != w.size()) throw std::invalid_argument("RotationTrack: stamps and rates");
  RotationTrack r;
  r.t_ns_ = t_ns;
  countHoles(t_ns, max_gap_ns, &r.hole_before_);
  r.R_.assign(t_ns.size(), SO3d());
  r.rate_.assign(t_ns.empty() ? 0 : t_ns.size() - 1, Eigen::Vector3d::Zero());
  for (size_t k = 0; k + 1 < t_ns.size(); ++k) {
    const int64_t dt = t_ns[k + 1] - t_ns[k];
    // The mean of the two samples, not the first held: holding it would lag by half a sample
    // (2.3 ms at 220 Hz), as much as the offset may be off.
    if (dt <= max_gap_ns) r.rate_[k] = 0.5 * (w[k] + w[k + 1]);
    r.R_[k + 1] = r.R_[k] * SO3d::exp(r.rate_[k] * (static_cast<double>(dt) * kNsToS));
  }
  return r;
}

RotationTrack RotationTrack::fromAttitudes(const std::vector<int64_t>& t_ns,
                                           const std::vector<SO3d>& R_w_s, int64_t max_gap_ns) {
  if (t_ns.size() != R_w_s.size()) throw std::invalid_argument("RotationTrack: stamps, attitudes");
  RotationTrack r;
  r.absolute_ = true;
  r.t_ns_ = t_ns;
  r.R_ = R_w_s;
  countHoles(t_ns, max_gap_ns, &r.hole_before_);
  r.rate_.assign(t_ns.empty() ? 0 : t_ns.size() - 1, Eigen::Vector3d::Zero());
  for (size_t k = 0; k + 1 < t_ns.size(); ++k) {
    const int64_t dt = t_ns[k + 1] - t_ns[k];
    if (dt > 0 && dt <= max_gap_ns)
      r.rate_[k] = (R_w_s[k].inverse() * R_w_s[k + 1]).log() / (static_cast<double>(dt) * kNsToS);
  }
  return r;
}

RotationTrack RotationTrack::smoothed(int half_width) const {
  RotationTrack r = *this;
  const int n = static_cast<int>(t_ns_.size());
  for (int k = 0; k < n; ++k) {
    // Stamps k-h and k+h are joined to k without a hole: segments k-h .. k+h-1.
    int h = half_width;
    while (h > 0 && (k - h < 0 || k + h >= n || hole_before_[k + h] != hole_before_[k - h])) --h;
    Eigen::Vector3d mean = Eigen::Vector3d::Zero();
    for (int j = -h; j <= h; ++j) mean += (R_[k].inverse() * R_[k + j]).log();
    r.R_[k] = R_[k] * SO3d::exp(mean / (2 * h + 1));
  }
  for (int k = 0; k + 1 < n; ++k) {
    const bool hole = hole_before_[k + 1] != hole_before_[k];
    r.rate_[k] = Eigen::Vector3d::Zero();
    if (!hole)
      r.rate_[k] = (r.R_[k].inverse() * r.R_[k + 1]).log() /
                   (static_cast<double>(t_ns_[k + 1] - t_ns_[k]) * kNsToS);
  }
  return r;
}

bool RotationTrack::covers(int64_t a, int64_t b) const {
  if (empty() || a > b || a < t_ns_.front() || b > t_ns_.back()) return false;
  // The segments [a, b] overlaps: the one a starts in up to the one b ends in (b on a stamp
  // ends the segment before it, and does not reach into the next).
  size_t ka = 0;
  at(a, &ka);
  const auto it = std::lower_bound(t_ns_.begin(), t_ns_.end(), b);
  const size_t kb = std::max<size_t>(ka, it == t_ns_.begin() ? 0 : it - t_ns_.begin() - 1);
  return hole_before_[kb + 1] == hole_before_[ka];
}

SO3d RotationTrack::between(int64_t a, int64_t b) const {
  size_t k = 0;
  return at(a, &k).inverse() * at(b, &k);
}

SO3d RotationTrack::at(int64_t t, size_t* segment) const {
  const auto it = std::upper_bound(t_ns_.begin(), t_ns_.end(), t);
  size_t k = it == t_ns_.begin() ? 0 : static_cast<size_t>(it - t_ns_.begin()) - 1;
  k = std::min(k, t_ns_.size() - 2);
  *segment = k;
  return R_[k] * SO3d::exp(rate_[k] * (static_cast<double>(t - t_ns_[k]) * kNsToS));
}

}  // namespace trocar
