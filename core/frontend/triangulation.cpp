#include "core/frontend/triangulation.h"

#include <algorithm>
#include <cmath>

namespace trocar {

bool triangulate(const Eigen::Vector3d& bearing_c0, const Eigen::Vector3d& bearing_c1,
                 const SE3d& T_c0_c1, Eigen::Vector3d* p_c0, double* parallax_rad) {
  const Eigen::Vector3d b0 = bearing_c0.normalized();
  const Eigen::Vector3d d = T_c0_c1.so3() * bearing_c1.normalized();
  const Eigen::Vector3d& t = T_c0_c1.translation();
  const double c = std::clamp(b0.dot(d), -1.0, 1.0);
  // atan2 of |b0 x d| and b0.d stays accurate for the sub-degree angles of a 4.5 mm baseline,
  // where acos(c) loses half the digits.
  const double parallax = std::atan2(b0.cross(d).norm(), c);
  if (parallax_rad) *parallax_rad = parallax;
  const double det = 1.0 - c * c;
  if (!(parallax > 1e-6) || !(det > 0)) return false;
  const double r0 = b0.dot(t), r1 = -d.dot(t);
  const double l0 = (r0 + c * r1) / det;
  const double l1 = (c * r0 + r1) / det;
  if (!(l0 > 0) || !(l1 > 0)) return false;
  *p_c0 = 0.5 * (l0 * b0 + t + l1 * d);
  return true;
}

double epipolarError(const Eigen::Vector3d& x0, const Eigen::Vector3d& x1,
                     const Eigen::Matrix3d& E) {
  return std::abs(x0.dot(E * x1));
}

}  // namespace trocar
