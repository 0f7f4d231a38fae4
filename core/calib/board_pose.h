#pragma once
// The camera's pose against a chessboard seen whole in one image: the board's corners
// (core/calib/chessboard.h), undistorted with the eye's model, then planar PnP (IPPE) refined
// by Levenberg-Marquardt on the reprojection error. On known geometry it is good to hundredths
// of a millimetre where vision's poses of tissue drift by tenths (`trocar calibrate shaft
// --board`).
//
// The detector's first corner can be any of the board's four corners. Two of the four orders
// put the board's face away from the camera; they are the board seen from behind, and are
// refused. The other two differ by a half-turn in the board's plane. `near` (the previous
// frame's rotation) picks the one that continues a recording's motion.
#include <vector>

#include "core/calib/chessboard.h"
#include "core/geometry/se3.h"
#include "core/models/camera.h"
#include "core/types/image.h"

namespace trocar {

struct BoardPose {
  SE3d T_c_b;         ///< p_c = T_c_b p_b, the board's frame as ChessboardSpec::corner
  double rms_px = 0;  ///< the corners' reprojection RMS
};

/// From corners found (OpenCV's order). False when PnP fails or the face is turned away in
/// every order. `R_c_b_near` null: of the two, the one nearer the detector's own order.
bool boardPose(const std::vector<Eigen::Vector2d>& corners, const PinholeRadtan& cam,
               const ChessboardSpec& spec, const SO3d* R_c_b_near, BoardPose* out);

/// detectChessboard, then the pose.
bool boardPose(const ImageU8& img, const PinholeRadtan& cam, const ChessboardSpec& spec,
               const SO3d* R_c_b_near, BoardPose* out);

}  // namespace trocar
