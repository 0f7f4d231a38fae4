#include "core/sim/trajectory.h"

#include <Eigen/Geometry>
#include <cmath>

namespace trocar {

namespace {
constexpr double kDeg = M_PI / 180.0;

SO3d axisAngle(const Eigen::Vector3d& axis, double angle) { return SO3d::exp(axis * angle); }
}  // namespace

ScopeTrajectory::ScopeTrajectory(const MotionOptions& motion, const TrocarConstraint& constraint,
                                 uint64_t seed)
    : constraint_(constraint), R_s_c_(constraint.R_s_c()) {
  // Shaft z forward: down into the abdomen, tilted towards +x by tilt_deg.
  R_base_ = axisAngle(Eigen::Vector3d::UnitY(), M_PI - motion.tilt_deg * kDeg);
  uint64_t state = seed * 0x9E3779B97F4A7C15ull + 17;
  px_ = SmoothDof(motion.pivot_x_deg, kDeg, state);
  py_ = SmoothDof(motion.pivot_y_deg, kDeg, state);
  roll_ = SmoothDof(motion.roll_deg, kDeg, state);
  depth_ = SmoothDof(motion.insertion_m, 1.0, state);
}

SO3d ScopeTrajectory::R_w_s(double t) const {
  // Pivot swings about world x, then the shaft's own y, then roll about the shaft axis.
  return axisAngle(Eigen::Vector3d::UnitX(), px_(t)) * R_base_ *
         axisAngle(Eigen::Vector3d::UnitY(), py_(t)) *
         axisAngle(Eigen::Vector3d::UnitZ(), roll_(t));
}

double ScopeTrajectory::insertion(double t) const { return depth_(t); }

SE3d ScopeTrajectory::T_w_c(double t) const {
  const SO3d R_c_w = (R_w_s(t) * R_s_c_).inverse();
  return constraint_.pose(R_c_w, insertion(t)).inverse();
}

Eigen::Vector3d ScopeTrajectory::omega_c(double t) const {
  constexpr double h = 1e-5;
  return ominus(T_w_c(t - h).so3(), T_w_c(t + h).so3()) / (2 * h);
}

Eigen::Vector3d ScopeTrajectory::velocity_w(double t, const Eigen::Vector3d& p_c) const {
  constexpr double h = 1e-5;
  return (T_w_c(t + h) * p_c - T_w_c(t - h) * p_c) / (2 * h);
}

Eigen::Vector3d ScopeTrajectory::accel_w(double t, const Eigen::Vector3d& p_c) const {
  constexpr double h = 2e-4;
  return (T_w_c(t + h) * p_c - 2.0 * (T_w_c(t) * p_c) + T_w_c(t - h) * p_c) / (h * h);
}

}  // namespace trocar
