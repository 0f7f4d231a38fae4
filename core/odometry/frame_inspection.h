#pragma once
// What one frame of the odometry did with each landmark, for a person to look at (the paper's
// debug view, Fig. 3; core/eval/debug_view.h draws it). Odometry::inspect() attaches one; every
// track() then fills it. Offline only: filling it allocates.
#include <Eigen/Core>
#include <cstdint>
#include <vector>

#include "core/geometry/se3.h"

namespace trocar {

struct StereoFrame;
enum class TrackingStatus;
enum class Rejection;

/// What became of a landmark in this frame, in the order of Algorithm 1's steps.
enum class PointFate : uint8_t {
  kTracked,        ///< tracked by LK; the frame's pose was not refined on it (vision said no
                   ///< before, or only the right eye saw it)
  kInlier,         ///< supported the refined pose (left eye)
  kNew,            ///< joined from the keyframe's ORB stereo matches this frame
  kLost,           ///< LK lost it in both eyes (drawn where it was)
  kRansacOutlier,  ///< PnP-RANSAC rejected it; dropped
  kRefineOutlier,  ///< the refinement with the priors rejected it; dropped
};
constexpr int kPointFateCount = static_cast<int>(PointFate::kRefineOutlier) + 1;
/// "tracked", "inlier", "new", "lost", "ransac-outlier", "refine-outlier".
const char* toString(PointFate f);

struct FrameInspection {
  struct Point {
    uint32_t id = 0;
    Eigen::Vector2f u[2];  ///< full-resolution pixels, left and right
    bool seen[2] = {false, false};
    PointFate fate = PointFate::kTracked;
    Eigen::Vector3d p_w = Eigen::Vector3d::Zero();
  };
  int64_t t_ns = 0;
  TrackingStatus status{};
  Rejection rejection{};
  bool keyframe = false;  ///< this frame asked for a keyframe
  bool refined = false;   ///< the pose was refined on the landmarks (fates are judged)
  /// The landmarks fitted no sane pose frame after frame: the map was dropped and is rebuilt
  /// from a keyframe at this pose (its landmarks are here as lost).
  bool map_refreshed = false;
  int tracked = 0;  ///< landmarks supporting the pose
  double rms_px = 0;
  SE3d T_w_c;  ///< the published pose
  Eigen::Vector3d p_w_trocar = Eigen::Vector3d::Zero();
  bool trocar_trusted = false;
  bool trocar_estimated = false;  ///< V4: from the keyframes' shaft lines (V3: given)
  int trocar_lines = 0;
  /// The keyframe whose stereo matches joined this frame (0: none), and how many it matched.
  int64_t keyframe_t_ns = 0;
  int keyframe_matches = 0;
  std::vector<Point> points;

  void clear();
  int count(PointFate f) const;
};

/// Receives every frame of a replay with its inspection (trocar replay --debug-view).
class FrameSink {
 public:
  virtual ~FrameSink() = default;
  virtual void frame(const StereoFrame& f, const FrameInspection& inspection) = 0;
};

}  // namespace trocar
