#pragma once
// Pyramidal Lucas-Kanade tracking of points between consecutive images of one camera (paper
// Algorithm 1, line 3), with a forward-backward check. One instance per camera.
#include <Eigen/Core>
#include <cstdint>
#include <memory>
#include <vector>

#include "core/types/image.h"

namespace trocar {

struct LkOptions {
  int window = 21;          ///< square patch side (px, odd)
  int levels = 3;           ///< pyramid levels above full resolution (OpenCV's maxLevel)
  int max_iterations = 20;  ///< per level
  double epsilon = 0.03;    ///< stop when the update is below this (px)
  double fb_max_px = 0.5;   ///< max |backward(forward(u)) - u|
  double min_eig = 1e-4;    ///< OpenCV's minEigThreshold (structure tensor / window area)
  /// Contrast-limited histogram equalisation (8x8 tiles) of each image before its pyramid; 0
  /// disables. The scope carries its light: shading changes by up to ~10 grey levels between
  /// frames of a fast swing, which plain LK (brightness constancy) cannot absorb on the
  /// low-contrast tissue; equalising restores > 95% of the tracks there (45-55% without).
  double clahe_clip = 3.0;
};

/// Per point, LK finds the displacement h minimising sum_W (I_cur(u + h + w) - I_prev(u + w))^2
/// over the window W, coarse to fine from the given initial flow. A track is kept only if the
/// backward track (current -> previous, from the tracked point with the reversed *predicted*
/// flow) returns within fb_max_px of u_prev: occluded, deformed or ambiguous patches and
/// most forward passes caught in a wrong minimum fail it. Not all: started beyond the pyramid's
/// reach (on this tissue at 640x360 and 3 levels, 26 px of flow from zero still tracks 99%,
/// 50 px only 13%), a few percent stick in the same wrong minimum both ways and pass, so a good
/// prediction matters and PnP-RANSAC stays needed.
///
/// Not thread-safe; pyramids and scratch buffers are members, reused across calls.
class LkTracker {
 public:
  explicit LkTracker(const LkOptions& o = {});
  ~LkTracker();
  LkTracker(const LkTracker&) = delete;
  LkTracker& operator=(const LkTracker&) = delete;

  /// Makes `image` the new current image (builds its pyramid once, copying the pixels, so the
  /// caller may reuse its buffer); the previous current becomes `previous`. Returns false (state
  /// unchanged) for an empty image.
  bool push(const ImageU8& image);

  /// Tracks pts_prev (in the previous image) into the current one. pts_cur: on input the
  /// predicted positions (initial flow; if its size differs from pts_prev it is reset to
  /// pts_prev, i.e. zero flow), on output the tracked ones. status[i] = 1 if tracked, inside the
  /// image and forward-backward error < fb_max_px; 0 otherwise (also for all points while fewer
  /// than two images have been pushed).
  void track(const std::vector<Eigen::Vector2f>& pts_prev, std::vector<Eigen::Vector2f>* pts_cur,
             std::vector<uint8_t>* status);

  /// Forgets both images (e.g. after an occlusion); the next push starts a new sequence.
  void reset();

  /// Number of images held (0, 1 or 2).
  int imageCount() const;
  const LkOptions& options() const { return opt_; }

 private:
  struct State;
  LkOptions opt_;
  std::unique_ptr<State> s_;
};

}  // namespace trocar
