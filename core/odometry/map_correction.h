#pragma once
// What a solved window hands back to the odometry (docs/optimization.md, "Feedback"): the
// corrected landmarks, the gyro biases, and how far the window moved the world of its newest
// keyframe. Reserved once and copied into preallocated buffers (the latest-wins mailbox), so
// applying it on the real-time path does not allocate.
//
// Frames. The odometry's world drifts; every window maps the world its keyframes were recorded
// in to a corrected one. T_total is the product of all windows' maps so far (p_w_new =
// T_total * p_w_odometry_at_start); the odometry keeps the T_total it applied last, so a
// correction it missed (latest wins) is not lost: it applies T_total * T_applied^-1. Each
// keyframe record carries the T_total its pose was taken under, so the window builder can move
// a pose recorded before a correction arrived into the corrected world.
#include <Eigen/Core>
#include <cstdint>
#include <vector>

#include "core/geometry/se3.h"

namespace trocar {

struct CorrectedLandmark {
  uint32_t id = 0;
  Eigen::Vector3d p_w = Eigen::Vector3d::Zero();  ///< in the corrected world
};

struct MapCorrection {
  uint64_t window = 0;  ///< windows solved so far (0: none yet)
  int keyframe = 0;     ///< index of the window's newest keyframe
  SE3d T_total;         ///< every window's world map so far, composed (see above)
  std::vector<CorrectedLandmark> landmarks;  ///< sorted by id
  std::vector<Eigen::Vector3d> gyro_bias;    ///< per board, rad/s in the board's frame
  /// false: the biases alone (feedback_pose off): T_total and landmarks are not the window's,
  /// and the odometry corrects its attitude for the bias change itself (Odometry).
  bool moves_world = true;

  void reserve(size_t n_landmarks, size_t n_boards) {
    landmarks.reserve(n_landmarks);
    gyro_bias.reserve(n_boards);
  }
};

/// What applying a correction did, for the estimate of the frame it was applied on.
struct CorrectionApplied {
  uint64_t window = 0;
  double translation_mm = 0;  ///< how far the camera centre moved (published over a few frames)
  double rotation_deg = 0;
  int landmarks = 0;  ///< live landmarks set from the window
  int moved = 0;      ///< live landmarks the window did not hold, moved with the world
};

}  // namespace trocar
