#include "core/sim/board.h"

#include <cmath>

namespace trocar {

CalibrationBoard::CalibrationBoard(const BoardOptions& o, uint64_t seed) : o_(o) {
  constexpr double kDeg = M_PI / 180.0;
  uint64_t state = seed * 0x9E3779B97F4A7C15ull + 101;  // apart from the scope's phases
  x_ = SmoothDof(o.x_m, 1.0, state);
  y_ = SmoothDof(o.y_m, 1.0, state);
  z_ = SmoothDof(o.z_m, 1.0, state);
  tilt_x_ = SmoothDof(o.tilt_x_deg, kDeg, state);
  tilt_y_ = SmoothDof(o.tilt_y_deg, kDeg, state);
  spin_ = SmoothDof(o.spin_deg, kDeg, state);
}

SE3d CalibrationBoard::T_w_b(double t) const {
  const Eigen::Vector3d centre_b(o_.squares[0] * o_.square_m / 2, o_.squares[1] * o_.square_m / 2,
                                 0);
  const Eigen::Vector3d centre_w = Eigen::Vector3d(o_.centre_m[0], o_.centre_m[1], o_.centre_m[2]) +
                                   Eigen::Vector3d(x_(t), y_(t), z_(t));
  const SO3d R = SO3d::exp(Eigen::Vector3d::UnitX() * tilt_x_(t)) *
                 SO3d::exp(Eigen::Vector3d::UnitY() * tilt_y_(t)) *
                 SO3d::exp(Eigen::Vector3d::UnitZ() * spin_(t));
  return SE3d(R, centre_w - R * centre_b);
}

}  // namespace trocar
