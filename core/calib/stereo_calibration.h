#pragma once
// The stereo rig from views of a chessboard (`trocar calibrate camera`, the paper's §V-A):
// each eye by Zhang's method (cv::calibrateCamera: pinhole and radial-tangential k1 k2 p1 p2,
// k3 as an option), views whose reprojection RMS is far above the others' dropped and the eye
// calibrated again, then both eyes and T_c0_c1 refined together (cv::stereoCalibrate from the
// eyes' intrinsics) over the views both eyes saw. Each intrinsic's formal 1σ is reported.
#include <Eigen/Core>
#include <cstdint>
#include <vector>

#include "core/calib/chessboard.h"
#include "core/models/camera.h"

namespace trocar {

struct BoardView {
  int64_t t_ns = 0;
  std::vector<Eigen::Vector2d> left, right;  ///< empty where that eye missed the board
};

struct StereoCalibrationOptions {
  bool k3 = false;
  /// A view whose RMS is above this many times the median view's (and above 0.5 px) is dropped.
  double outlier_ratio = 3.0;
};

struct ViewResidual {
  int64_t t_ns = 0;
  double left_px = -1, right_px = -1;  ///< RMS per eye; −1 where unseen
  bool dropped = false;                ///< in either eye (its RMS then the one it was dropped at)
};

struct StereoCalibrationResult {
  StereoRig rig;
  double rms_left_px = 0, rms_right_px = 0, rms_stereo_px = 0;
  /// 1σ of fx fy cx cy k1 k2 p1 p2 k3 per eye.
  Eigen::Matrix<double, 9, 1> sigma_left, sigma_right;
  int views_left = 0, views_right = 0, views_stereo = 0;
  std::vector<ViewResidual> views;
};

/// Throws InputError (naming what is missing) with fewer than 6 views in either eye or in both.
StereoCalibrationResult calibrateStereo(const std::vector<BoardView>& views,
                                        const ChessboardSpec& spec, int width, int height,
                                        const StereoCalibrationOptions& o = {});

}  // namespace trocar
