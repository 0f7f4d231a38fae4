#pragma once
// The IR tracker's marker on the scope, T_c_m, from the tracker's poses of the marker and the
// cameras' poses from vision, once the tracker's time offset δ is known (`calibrate time`):
//   T_v_m(s_j) = Z · T_w_c(s_j − δ) · X,     X = T_c_m,  Z = T_v_w
// with v the tracker's world and w the cameras'. This is the robot-world/hand-eye form
// (AX = ZB): it uses every pose once, against one Z, rather than differences of poses.
// Rotations first, by alternating Procrustes steps (R_Z given R_X, then R_X given R_Z) from a
// start out of the relative rotations; then
// the translations, linear once the rotations are known:
//   p_v_m,j − R_Z p_w_c,j = t_Z + R_Z R_w_c,j t_X
// six unknowns by least squares. The marker's lever arm is seen through the camera's
// rotations, so a scope that only slides along one direction leaves t_X unknown: the formal
// 1σ of t_X says how well it is known, and the caller refuses what is too loose.
#include <cstdint>
#include <vector>

#include "core/geometry/se3.h"

namespace trocar {

struct HandEyeResult {
  SE3d T_c_m;                     ///< X: the marker in the camera frame
  SE3d T_v_w;                     ///< Z: the cameras' world in the tracker's
  double rms_m = 0, rms_rad = 0;  ///< residuals of |p| and of the angle over the pairs
  double sigma_t_m = 0;           ///< formal 1σ of t_X along its worst direction
  int pairs = 0;
};

/// `ir_t_ns`/`T_v_m`: the tracker's stamps and poses; `cam_t_ns`/`T_w_c`: the cameras' (true
/// time), interpolated where neighbours are at most `max_gap_ns` apart. The rotations start
/// from the relative rotations' (Kabsch on their rotation vectors), which needs no guess.
/// Throws InputError with fewer than 20 pairs.
HandEyeResult solveHandEye(const std::vector<int64_t>& ir_t_ns, const std::vector<SE3d>& T_v_m,
                           const std::vector<int64_t>& cam_t_ns, const std::vector<SE3d>& T_w_c,
                           int64_t offset_ns, int64_t max_gap_ns);

}  // namespace trocar
