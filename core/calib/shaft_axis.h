#pragma once
// Where the shaft runs in the camera frame, (o_c, d_c), from the camera's poses while the scope
// pivots in its trocar and slides in and out of it (`trocar calibrate shaft`). Every pose of a
// scope in a trocar puts the trocar on the shaft's line (DESIGN.md §2):
//   q_k = T_c_w,k p_w  lies on  { o_c + s d_c },   p_w the trocar in the world
// Alternating two linear steps: the trocar p_w nearest all the lines, given the line
//   Σ_k R_kᵀ P R_k p_w = −Σ_k R_kᵀ P (t_k − o_c),   P = I − d_c d_cᵀ
// and the line through the points q_k, given p_w (their mean and principal direction). The
// start is p_w from q_k taken as one point q (t_k = q − R_k p_w, linear). The pivoting shows
// p_w; the sliding in and out spreads the q_k along the line and so shows its direction:
// without it d_c is unknown, which the spread reported says.
#include <vector>

#include "core/geometry/se3.h"

namespace trocar {

struct ShaftAxisFit {
  Eigen::Vector3d o_c = Eigen::Vector3d::Zero();   ///< the line's point nearest c0's centre
  Eigen::Vector3d d_c = Eigen::Vector3d::UnitZ();  ///< unit, towards the trocar
  Eigen::Vector3d p_w = Eigen::Vector3d::Zero();   ///< the trocar in the poses' world
  double rms_m = 0;                                ///< distance of the q_k from the line
  double spread_m = 0;             ///< RMS of the q_k along the line (the insertion's variation)
  double direction_sigma_rad = 0;  ///< formal 1σ of d_c: rms / (spread √n)
  int poses = 0;
};

/// `T_w_c`: the camera's poses. Throws InputError with fewer than 50 poses or when the trocar
/// cannot be told (the scope did not pivot).
ShaftAxisFit fitShaftAxis(const std::vector<SE3d>& T_w_c);

}  // namespace trocar
