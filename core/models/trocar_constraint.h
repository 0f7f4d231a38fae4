#pragma once
// The trocar (remote centre of motion) constraint, DESIGN.md §2, paper eq. (2) and
// eq_respivot, generalised from the paper's camera x-axis to any shaft line.
//
// In camera c0 the laparoscope shaft is the fixed line {o_c + s d_c}, |d_c| = 1, d_c pointing
// from the camera back towards the trocar. The trocar is the world origin, so
//   p_c_trocar = T_c_w * 0 = t_c_w = o_c + s d_c,   s = insertion depth (m),
// and a constrained pose has 4 DoF: (R_c_w, s). The pivot residual is the part of
// t_c_w - o_c orthogonal to d_c, in a fixed orthonormal basis (b1, b2) of that plane:
//   r_pivot = [b1ᵀ; b2ᵀ] (t_c_w - o_c)        (zero on the constraint)
#include <Eigen/Core>
#include <string>

#include "core/geometry/se3.h"

namespace trocar {

class TrocarConstraint {
 public:
  TrocarConstraint() : TrocarConstraint(Eigen::Vector3d::Zero(), -Eigen::Vector3d::UnitZ()) {}
  /// o_c: a point of the shaft axis in c0; d_c: its direction towards the trocar (normalised).
  TrocarConstraint(const Eigen::Vector3d& o_c, const Eigen::Vector3d& d_c);

  /// The paper's choice: shaft along the camera x-axis through the optical centre.
  static TrocarConstraint paperXAxis();
  /// 0° scope: shaft along the optical axis, its axis `shaft_offset_c` from c0's centre
  /// (for a stereo scope, half the baseline to the right: (b/2, 0, 0)).
  static TrocarConstraint zeroDegree(const Eigen::Vector3d& shaft_offset_c = Eigen::Vector3d::Zero());
  /// Oblique scope: optical axis tilted `angle_rad` from the shaft (30° for the usual oblique),
  /// the shaft forward direction tilted towards +y (down in the image).
  static TrocarConstraint oblique(double angle_rad,
                                  const Eigen::Vector3d& shaft_offset_c = Eigen::Vector3d::Zero());
  /// By name: "paper-x", "zero", "oblique30".
  static TrocarConstraint fromName(const std::string& name, const Eigen::Vector3d& shaft_offset_c);

  const Eigen::Vector3d& o_c() const { return o_c_; }
  const Eigen::Vector3d& d_c() const { return d_c_; }

  /// T_c_w of the constrained pose (R_c_w, s).
  SE3d pose(const SO3d& R_c_w, double s) const { return SE3d(R_c_w, o_c_ + s * d_c_); }
  /// Insertion depth of the closest constrained pose: s = d_cᵀ (t_c_w - o_c).
  double depth(const SE3d& T_c_w) const { return d_c_.dot(T_c_w.translation() - o_c_); }
  /// Projects T_c_w onto the constraint (same rotation, nearest translation on the line).
  SE3d project(const SE3d& T_c_w) const { return pose(T_c_w.so3(), depth(T_c_w)); }
  /// eq_respivot, generalised (metres).
  Eigen::Vector2d pivotResidual(const SE3d& T_c_w) const {
    const Eigen::Vector3d d = T_c_w.translation() - o_c_;
    return Eigen::Vector2d(b1_.dot(d), b2_.dot(d));
  }
  /// Rows b1ᵀ, b2ᵀ: d r_pivot / d t_c_w.
  Eigen::Matrix<double, 2, 3> pivotBasis() const {
    Eigen::Matrix<double, 2, 3> B;
    B.row(0) = b1_.transpose();
    B.row(1) = b2_.transpose();
    return B;
  }
  /// A rotation R_s_c taking d_c to -z of a shaft frame s (z forward into the patient);
  /// the minimal such rotation, so the 0° scope has R_s_c = I.
  SO3d R_s_c() const;

  /// Gyro-only update on the sphere (paper eq. update_imu): keep s, rotate by ΔR_c.
  /// R_c_w(t2) = ΔR_c(t1,t2)ᵀ R_c_w(t1), with ΔR_c = R_c(t1)⁻¹ R_c(t2) in c at t1.
  SE3d propagate(const SE3d& T_c_w_t1, const SO3d& dR_c) const {
    return pose(dR_c.inverse() * T_c_w_t1.so3(), depth(T_c_w_t1));
  }

 private:
  Eigen::Vector3d o_c_, d_c_, b1_, b2_;
};

}  // namespace trocar
