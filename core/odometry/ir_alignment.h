#pragma once
// The world map D with T_w_c(IR) ≈ D T_w_c, from the IR tracker's poses of the first
// ir_align_s paired with the odometry's (docs/odometry.md, "The world aligned to the IR
// tracker over its first breath").
//
// Rotation: the mean of the pairs' logs of R_w_c(IR) R_c_w (all within a few hundredths of a
// degree of each other). Translation: the one that puts the mean camera centre on the IR's,
// the mean of d_i = c_IR,i - R c_i. The odometry starts on the first IR pose, so d is that
// pose's noise plus whatever moves the odometry's world from the IR's: drift, and tissue that
// the odometry reads as the scope's motion (a breath lifts it by millimetres). Over one breath
// the mean of the latter is the tissue's mean height, wherever the breath was at the start.
// The odometry uses it in two steps (Odometry::settleIrAlignment): the whole map over the
// first second, then the translation alone over the breath.
//
// Sums only (no storage): add() runs on the real-time path, once per tracking frame.
#include <Eigen/Core>
#include <cstdint>

#include "core/geometry/se3.h"

namespace trocar {

class IrAlignment {
 public:
  /// A pair: the IR pose and the odometry's at (nearly) the same time.
  void add(const SE3d& T_w_c_ir, const SE3d& T_w_c) {
    if (n_ == 0) ref_ir_ = T_w_c_ir.translation(), ref_ = T_w_c.translation();
    sum_log_ += (T_w_c_ir.so3() * T_w_c.so3().inverse()).log();
    // Centres relative to the first pair's, so that sums over minutes keep their digits.
    sum_c_ir_ += T_w_c_ir.translation() - ref_ir_;
    sum_c_ += T_w_c.translation() - ref_;
    ++n_;
  }

  int pairs() const { return n_; }

  /// The odometry's world moved by D (p_w_new = D p_w: a window's correction) while pairs are
  /// held: its poses in them move too. Centres exactly; the rotations' logs to first order
  /// (corrections are tenths of a degree).
  void moveOdometryWorld(const SE3d& D) {
    if (n_ == 0) return;
    sum_c_ = D.so3() * sum_c_;
    ref_ = D * ref_;
    sum_log_ -= static_cast<double>(n_) * D.so3().log();
  }

  /// The translation alone that puts the mean camera centre on the IR's.
  Eigen::Vector3d solveTranslation() const {
    if (n_ == 0) return Eigen::Vector3d::Zero();
    return (sum_c_ir_ - sum_c_) / static_cast<double>(n_) + ref_ir_ - ref_;
  }

  /// The map D; identity without pairs.
  SE3d solve() const {
    if (n_ == 0) return SE3d();
    const double n = static_cast<double>(n_);
    const SO3d R = SO3d::exp(sum_log_ / n);
    return SE3d(R, sum_c_ir_ / n + ref_ir_ - R * (sum_c_ / n + ref_));
  }

 private:
  int n_ = 0;
  Eigen::Vector3d ref_ir_ = Eigen::Vector3d::Zero(), ref_ = Eigen::Vector3d::Zero();
  Eigen::Vector3d sum_log_ = Eigen::Vector3d::Zero();  ///< of R_w_c(IR) R_c_w, world frame
  Eigen::Vector3d sum_c_ir_ = Eigen::Vector3d::Zero(), sum_c_ = Eigen::Vector3d::Zero();
};

}  // namespace trocar
