#pragma once
// ORB stereo matching on a keyframe, guided by the calibration (paper Algorithm 1, lines 6-7):
// new landmarks as triangulated c0/c1 correspondences.
#include <Eigen/Core>
#include <memory>
#include <vector>

#include "core/models/camera.h"
#include "core/types/image.h"

namespace trocar {

struct StereoMatcherOptions {
  int max_features = 600;            ///< left image, split evenly over the grid cells (3x right)
  int grid_cols = 8, grid_rows = 5;  ///< detection grid (spreads features over the view)
  int fast_threshold = 12;           ///< halved in cells that get too few corners
  int max_hamming = 64;              ///< of 256 bits
  double ratio = 0.85;               ///< best / second-best Hamming distance
  /// Distance from the epipolar line in the undistorted normalized plane (x0^T E x1 with E of
  /// unit baseline, ~ pixels / focal length), checked before and after sub-pixel refinement.
  double epipolar_max = 2e-3;
  double min_depth_m = 0.015, max_depth_m = 0.30;  ///< z in c0
  double min_parallax_deg = 0.5;
  double mask_radius_px = 12;  ///< around occupied_u0
};

class Helper;  // core/rt/helper.h

struct StereoPoint {
  Eigen::Vector2d u0, u1;  ///< distorted pixels in c0 (a FAST corner) and c1 (sub-pixel)
  Eigen::Vector3d p_c0;
  double parallax_rad = 0;
};

/// Steps:
///  1. FAST corners per grid cell, strongest first (max_features / cells per cell in c0, three
///     times that in c1 where repeatability, not count, is what matters; left corners within
///     mask_radius_px of occupied_u0 do not count), unoriented single-scale ORB
///     descriptors: the two views differ by 4.5 mm and ~0.15 deg, so rotation and scale
///     invariance would only cost distinctiveness.
///  2. Keypoints undistorted (cam.undistort); a left point x0 at depth z in [min_depth, max_depth]
///     maps to a segment of c1's normalized plane. Candidates are the right corners within
///     epipolar_max of that segment (including its ends).
///  3. Best Hamming distance <= max_hamming, best < ratio * second best, and left-right
///     consistency (the left point is also the best of all left candidates of its right match).
///  4. u1 refined to sub-pixel by Lucas-Kanade (LkTracker::refine: the tracker's normalised
///     patches on one level; integer corners alone would cost ~3% depth at 20 cm and 640 px
///     width), epipolar check repeated, midpoint triangulation; kept if
///     z in [min_depth, max_depth] and parallax >= min_parallax.
///
/// Depth error grows as z^2 / (f b): with b = 4.5 mm and f = 417 px (640 px, 75 deg) a 0.1 px
/// disparity error is 0.5% at 10 cm and 1% at 20 cm.
///
/// Not thread-safe; detection and matching buffers are members, reused across calls.
class StereoMatcher {
 public:
  StereoMatcher(const StereoRig& rig, const StereoMatcherOptions& o = {});
  ~StereoMatcher();
  StereoMatcher(const StereoMatcher&) = delete;
  StereoMatcher& operator=(const StereoMatcher&) = delete;

  /// Matches a stereo pair; left/right must have the sizes of rig.cam0/cam1 (else: no points).
  /// Features closer than mask_radius_px to any of occupied_u0 (live tracks in c0) are skipped.
  /// With a helper (idle, serving, posted to by this thread only) the left image's detection
  /// runs on its thread while the right's runs here; the points are the same bit for bit.
  std::vector<StereoPoint> match(const ImageU8& left, const ImageU8& right,
                                 const std::vector<Eigen::Vector2d>& occupied_u0 = {},
                                 Helper* helper = nullptr);

  const StereoMatcherOptions& options() const { return opt_; }

 private:
  struct State;
  // The steps above, in order; each works on State's buffers.
  void detectBoth(const ImageU8& left, const ImageU8& right,
                  const std::vector<Eigen::Vector2d>& occupied_u0, Helper* helper);  // 1
  void searchAlongEpipolars();                                                       // 2, 3
  bool refineConsistentPairs(const ImageU8& left, const ImageU8& right);             // 3, 4
  void triangulateRefined(std::vector<StereoPoint>* out) const;                      // 4

  StereoRig rig_;
  Eigen::Matrix3d E_;  ///< the rig's essential matrix over its baseline (normalized coordinates)
  StereoMatcherOptions opt_;
  std::unique_ptr<State> s_;
};

}  // namespace trocar
