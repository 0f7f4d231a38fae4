#include "core/models/trocar_constraint.h"

#include <Eigen/Geometry>
#include <cmath>

#include "core/util/error.h"

namespace trocar {

TrocarConstraint::TrocarConstraint(const Eigen::Vector3d& o_c, const Eigen::Vector3d& d_c) {
  if (!(d_c.norm() > 1e-9)) throw InputError("trocar constraint: shaft direction d_c is zero");
  d_c_ = d_c.normalized();
  // Keep o_c as the point of the line closest to the optical centre, so s is the distance
  // along the shaft and o_c ⟂ d_c.
  o_c_ = o_c - d_c_ * d_c_.dot(o_c);
  // A basis of the plane ⟂ d_c: start from the camera axis least aligned with d_c.
  Eigen::Vector3d a = Eigen::Vector3d::UnitX();
  if (std::abs(d_c_.x()) > 0.6) a = Eigen::Vector3d::UnitY();
  b1_ = (a - d_c_ * d_c_.dot(a)).normalized();
  b2_ = d_c_.cross(b1_);
}

TrocarConstraint TrocarConstraint::paperXAxis() {
  return TrocarConstraint(Eigen::Vector3d::Zero(), Eigen::Vector3d::UnitX());
}

TrocarConstraint TrocarConstraint::zeroDegree(const Eigen::Vector3d& shaft_offset_c) {
  return TrocarConstraint(shaft_offset_c, -Eigen::Vector3d::UnitZ());
}

TrocarConstraint TrocarConstraint::oblique(double angle_rad, const Eigen::Vector3d& shaft_offset_c) {
  const Eigen::Vector3d forward(0.0, std::sin(angle_rad), std::cos(angle_rad));
  return TrocarConstraint(shaft_offset_c, -forward);
}

TrocarConstraint TrocarConstraint::fromName(const std::string& name,
                                            const Eigen::Vector3d& shaft_offset_c) {
  if (name == "paper-x") return paperXAxis();
  if (name == "zero") return zeroDegree(shaft_offset_c);
  if (name == "oblique30") return oblique(30.0 * M_PI / 180.0, shaft_offset_c);
  throw InputError("unknown scope type '" + name + "' (expected zero, oblique30 or paper-x)");
}

SO3d TrocarConstraint::R_s_c() const {
  const Eigen::Quaterniond q =
      Eigen::Quaterniond::FromTwoVectors(d_c_, -Eigen::Vector3d::UnitZ());
  return SO3d(q);
}

}  // namespace trocar
