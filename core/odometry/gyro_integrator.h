#pragma once
// Gyroscope integration between two frame times (paper eq_g):
//   ΔR_c(t1,t2) = Π Exp(ω_c(t') Δt),  ω_c = R_c_i (ω̃_i - b_g),
// over the samples of every IMU board, each re-timed by its calibrated offset
// (true time = stamp - time_offset_ns) and integrated piecewise-constant over exactly
// [t1, t2]; the boards' results are averaged on SO(3).
#include <cstdint>
#include <vector>

#include "core/geometry/so3.h"
#include "core/io/calibration.h"
#include "core/types/messages.h"

namespace trocar {

class GyroIntegrator {
 public:
  explicit GyroIntegrator(const std::vector<ImuCalibration>& imus);

  /// Adds a raw sample (stamp as reported). Non-finite and out-of-order samples are dropped and
  /// counted.
  void add(const ImuSample& s);
  /// True time up to which every present board has data (INT64_MIN while no board has any):
  /// a board lagging the newest by more than boardLag() is missing, not waited for.
  int64_t coveredUntil() const;
  void setBoardLag(int64_t ns) { board_lag_ns_ = ns; }
  /// True time of the oldest sample held (INT64_MAX when none).
  int64_t oldest() const;
  int64_t boardLag() const { return board_lag_ns_; }
  /// ΔR_c over [t1, t2] (true times); false if a board lacks data over the interval.
  bool integrate(int64_t t1, int64_t t2, SO3d* dR_c) const;
  /// Mean corrected specific force in c (m/s²) over [t - window, t]; false without samples.
  bool meanSpecificForce(int64_t t, int64_t window_ns, Eigen::Vector3d* f_c) const;
  /// Forgets samples older than t (true time) minus a margin.
  void prune(int64_t t);
  int64_t dropped() const { return dropped_; }
  /// integrate() may run past a board's last sample by this much, holding its rate.
  void setMaxExtrapolation(int64_t ns) { max_extrapolation_ns_ = ns; }
  bool empty() const { return imus_.empty(); }
  /// A new estimate of a board's gyro bias (rad/s, its frame): samples added from now on are
  /// corrected with it.
  Eigen::Vector3d gyroBias(int board) const { return imus_[board].intrinsics.b_g; }
  const ImuCalibration& board(int b) const { return imus_[b]; }
  int boards() const { return static_cast<int>(imus_.size()); }
  void setGyroBias(int board, const Eigen::Vector3d& b_g) {
    if (board >= 0 && board < static_cast<int>(imus_.size())) imus_[board].intrinsics.b_g = b_g;
  }

 private:
  struct Sample {
    int64_t t;  ///< true time
    Eigen::Vector3d w_c, f_c;
  };
  bool integrateBoard(const std::vector<Sample>& q, int64_t t1, int64_t t2, SO3d* dR) const;

  std::vector<ImuCalibration> imus_;
  // Per board, oldest first; capacity reserved once (kCapacity), so adding and pruning never
  // allocate. Full (no frame processed for ~18 s): the oldest quarter is forgotten.
  static constexpr size_t kCapacity = 4096;
  std::vector<std::vector<Sample>> q_;
  int64_t dropped_ = 0;
  int64_t max_extrapolation_ns_ = 0;
  /// Two BLE boards' deliveries differ by up to a packed notification and a connection
  /// interval (~25 ms); a stall of one is 50 ms or more.
  int64_t board_lag_ns_ = 40'000'000;
};

}  // namespace trocar
