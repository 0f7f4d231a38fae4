#pragma once
// The scope's motion about the trocar: 3 rotations + insertion depth, each a smooth function
// of time (sines with seeded phases + C2 ramps), mapped through the trocar constraint so the
// camera stays on its shaft line exactly. Derivatives for the IMUs are taken by central
// differences of these analytic functions (error < 1e-6 m/s², far below sensor noise).
#include <Eigen/Core>
#include <cstdint>
#include <vector>

#include "core/geometry/se3.h"
#include "core/models/trocar_constraint.h"
#include "core/sim/dof.h"
#include "core/sim/scenario.h"

namespace trocar {

class ScopeTrajectory {
 public:
  ScopeTrajectory(const MotionOptions& motion, const TrocarConstraint& constraint, uint64_t seed);

  /// Pose of the shaft frame s (origin at the trocar, z along the shaft into the patient).
  SO3d R_w_s(double t) const;
  /// Insertion depth s(t) (m), trocar to camera along the shaft.
  double insertion(double t) const;
  /// Pose of camera c0 in the world at t seconds from the start.
  SE3d T_w_c(double t) const;
  /// Angular velocity of c0 in c0 (rad/s).
  Eigen::Vector3d omega_c(double t) const;
  /// Velocity and acceleration in w of the point p_c fixed in c0 (e.g. an IMU).
  Eigen::Vector3d velocity_w(double t, const Eigen::Vector3d& p_c) const;
  Eigen::Vector3d accel_w(double t, const Eigen::Vector3d& p_c) const;

  const TrocarConstraint& constraint() const { return constraint_; }

 private:
  TrocarConstraint constraint_;
  SO3d R_base_;  ///< shaft frame at zero pivot angles
  SO3d R_s_c_;
  SmoothDof px_, py_, roll_, depth_;
};

}  // namespace trocar
