#pragma once
// A sensor's attitude over time, queried between any two instants it covers: from a gyro's
// rates (integrated) or from attitudes (a camera's trajectory, an IR tracker's poses,
// interpolated on the geodesic). Only relative rotations are asked for, so the track's own
// frame and its world frame never matter: the angle of R(a)ᵀ R(b) is the same in any frame
// the two attitudes are conjugated into, which is what lets `calibrate time` compare a board
// with the camera before their extrinsics are known.
#include <cstdint>
#include <vector>

#include "core/geometry/so3.h"

namespace trocar {

class RotationTrack {
 public:
  /// Gyro samples (rad/s, the sensor's frame), stamps increasing; the rate of a sample holds
  /// until the next one. A pause longer than `max_gap_ns` is a hole nothing is integrated over.
  static RotationTrack fromRates(const std::vector<int64_t>& t_ns,
                                 const std::vector<Eigen::Vector3d>& w, int64_t max_gap_ns);
  /// Attitudes R_w_s at increasing stamps, constant rate between two of them; neighbours more
  /// than `max_gap_ns` apart leave a hole (a camera that lost track, an occluded marker).
  static RotationTrack fromAttitudes(const std::vector<int64_t>& t_ns,
                                     const std::vector<SO3d>& R_w_s, int64_t max_gap_ns);

  /// Each attitude replaced by the mean of the 2h+1 around it, the window narrowed
  /// symmetrically near a hole or an end: white attitude noise falls by √(2h+1) with no shift
  /// in time, and a smooth motion is kept to second order (a 2 Hz swing loses 4.5 % at h = 2
  /// and 60 Hz).
  RotationTrack smoothed(int half_width) const;

  /// True if [a, b] lies within the track and crosses no hole.
  bool covers(int64_t a, int64_t b) const;
  /// The attitude at t (within the track): as given for attitudes, integrated from the first
  /// stamp's identity for rates.
  SO3d attitude(int64_t t) const {
    size_t k = 0;
    return at(t, &k);
  }
  /// Whether the track was made from attitudes (an absolute sensor: camera, IR tracker).
  bool absolute() const { return absolute_; }
  /// R(a)ᵀ R(b); [a, b] must be covered.
  SO3d between(int64_t a, int64_t b) const;
  /// The angle of between(a, b), rad.
  double angle(int64_t a, int64_t b) const { return between(a, b).log().norm(); }

  const std::vector<int64_t>& stamps() const { return t_ns_; }
  bool empty() const { return t_ns_.size() < 2; }

 private:
  SO3d at(int64_t t, size_t* segment) const;

  std::vector<int64_t> t_ns_;
  std::vector<SO3d> R_;                ///< attitude at each stamp
  std::vector<Eigen::Vector3d> rate_;  ///< body rate over [t_k, t_k+1] (rad/s)
  std::vector<int> hole_before_;       ///< holes among segments 0..k-1, for covers()
  bool absolute_ = false;
};

}  // namespace trocar
