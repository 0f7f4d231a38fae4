#pragma once
// The chessboard of a camera calibration (scenario.h's BoardOptions) as it moves: its pose
// T_w_b over time and where its inner corners are on it, the truth `trocar calibrate camera`
// is tested against.
#include <vector>

#include "core/geometry/se3.h"
#include "core/sim/dof.h"
#include "core/sim/scenario.h"

namespace trocar {

class CalibrationBoard {
 public:
  CalibrationBoard(const BoardOptions& o, uint64_t seed);

  bool present() const { return o_.squares[0] > 0; }
  const BoardOptions& options() const { return o_; }
  /// The board's frame b in the world at t seconds.
  SE3d T_w_b(double t) const;
  /// Inner corner (i, j), i < columns − 1, j < rows − 1, in b: OpenCV's chessboard order is
  /// i fastest.
  Eigen::Vector3d corner_b(int i, int j) const {
    return {o_.square_m * (i + 1), o_.square_m * (j + 1), 0.0};
  }

 private:
  BoardOptions o_;
  SmoothDof x_, y_, z_, tilt_x_, tilt_y_, spin_;
};

}  // namespace trocar
