#pragma once
// What a keyframe hands the windowed optimisation (docs/optimization.md): its pose, every live
// landmark it observed (by id, in both eyes), and the landmarks its stereo pair created, which
// are anchored in it (eq_res2D_new) and observed by it in both eyes. Pixels are distorted and at
// full resolution. Vectors are reserved once (max_landmarks, max_features): filling a record
// and handing it over (swap) do not allocate.
#include <Eigen/Core>
#include <cstdint>
#include <vector>

#include "core/geometry/se3.h"

namespace trocar {

struct KeyframeObservation {
  uint32_t landmark = 0;  ///< id, stable for the landmark's life
  Eigen::Vector2f u[2];
  bool seen[2] = {false, false};
};

struct KeyframeLandmark {
  uint32_t id = 0;
  Eigen::Vector3d x_c = Eigen::Vector3d::Zero();  ///< in the keyframe's c0, metres
};

struct KeyframeRecord {
  int index = 0;  ///< keyframes so far (0: the first)
  int64_t t_ns = 0;
  SE3d T_c_w;             ///< the odometry's pose of the keyframe's frame
  bool tracking = false;  ///< vision supported that pose
  /// The corrections the odometry had applied when it took T_c_w (map_correction.h).
  SE3d T_total;
  /// The odometry's own world moves so far (the IR alignment: p_w = T_align p_w_before), and
  /// whether its world is settled: no window is solved over a world that is still to move.
  SE3d T_align;
  bool world_settled = true;
  Eigen::Vector3d p_w_trocar = Eigen::Vector3d::Zero();  ///< the trocar the odometry pivots about
  bool trocar_known = false;                             ///< given, or estimated and trusted (V4)
  std::vector<KeyframeObservation> observed;      ///< older landmarks seen in the keyframe's frame
  std::vector<KeyframeLandmark> created;          ///< anchored here
  std::vector<KeyframeObservation> created_seen;  ///< their stereo pixels here, same order

  void reserve(size_t n) {
    observed.reserve(n);
    created.reserve(n);
    created_seen.reserve(n);
  }
  void clear() {
    observed.clear();
    created.clear();
    created_seen.clear();
  }
};

}  // namespace trocar
