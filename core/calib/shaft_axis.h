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
//
// A roll about the shaft shows the direction better, from rotations alone: the camera then
// turns about the shaft, so the axis of its relative rotation, in c, is d_c itself, whatever
// vision's errors in depth. `rollAxis` takes the axes a_j of the rotations R_kᵀ R_{k+stride},
// weighted by their angles θ_j: the top eigenvector of Σ θ_j² a_j a_jᵀ, then again over the
// pairs whose axis lies within 15°, 8°, 4° and 2° of it, until those are the same pairs (a
// turn about the trocar along any other axis is a pivot with a part roll, and would pull it). Over
// the whole recording the roll must dominate (`dominance`, the top eigenvalue over the next). Given
// d_c, the trocar and o_c follow from the first step alone (the line through the q_k with its
// direction held).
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

struct RollAxis {
  Eigen::Vector3d d_c = Eigen::Vector3d::UnitZ();  ///< up to sign
  double dominance = 0;     ///< top eigenvalue over the next: how much the roll outweighs the rest
  double roll_rms_rad = 0;  ///< RMS angle about d_c of the rotations used (the roll's)
  double sigma_rad = 0;     ///< formal 1σ of the direction: the axes' spread about it / √pairs
  int pairs = 0;
};

/// The rotations R_w_c (poses in time order), `stride` apart. Throws InputError with fewer than
/// 20 pairs.
RollAxis rollAxis(const std::vector<SO3d>& R_w_c, int stride);

/// `T_w_c`: the camera's poses. With `d_c` given (from rollAxis), only o_c and the trocar are
/// fitted and d_c is turned to point towards the trocar. Throws InputError with fewer than 50
/// poses or when the trocar cannot be told (the scope did not pivot).
ShaftAxisFit fitShaftAxis(const std::vector<SE3d>& T_w_c, const Eigen::Vector3d* d_c = nullptr);

}  // namespace trocar
