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
  int window = 15;         ///< square patch side, in pixels of the tracked level (odd, 5..31)
  int levels = 3;          ///< pyramid levels above the tracked one
  int max_iterations = 8;  ///< per level
  double epsilon = 0.02;   ///< stop when the update is below this (px of the tracked level)
  /// ... on the coarser levels (px of that level): they only have to start the next level
  /// well within its reach, and at 0.1 they take 1.3-1.7 iterations instead of 2.6-2.8.
  double coarse_epsilon = 0.1;
  double fb_max_px = 0.5;  ///< max |backward(forward(u)) - u|, full-resolution px
  /// Images wider than this are tracked on their half- (quarter-, ...) resolution level, made
  /// straight from the caller's buffer: at 1080p LK needs no full-resolution copy, and the
  /// tracked level's 0.1 px are 0.2 px at full resolution, well under what PnP needs.
  int max_width = 1024;
  double min_contrast = 2.0;  ///< grey-level standard deviation of a patch, at least
  double min_eig = 2e-3;      ///< smallest eigenvalue of the normalised structure tensor / area
  double min_ncc = 0.6;       ///< normalised cross-correlation of the tracked patch, at least
  bool allow_avx2 = true;     ///< use the AVX2+FMA kernel where the CPU has it
};

/// Per point, LK finds the displacement h minimising
///   sum_w ( N[I_cur](u + h + w) - N[I_prev](u + w) )^2 over the window W,
/// coarse to fine from the given initial flow, where N[.] normalises a patch to zero mean and
/// unit variance. The scope carries its light: between frames of a fast swing the shading of a
/// patch changes by up to ~10 grey levels in offset and ~10% in gain, which plain LK (brightness
/// constancy) cannot absorb on the low-contrast tissue. Normalising each patch makes the match
/// invariant to both, at no per-image cost (an earlier version equalised whole images with
/// CLAHE: 5.7 ms per 1080p image). Inverse compositional: the template's gradients and Hessian
/// are computed once per point and level.
///
/// A track is kept only if the backward track (current -> previous, from the tracked point with
/// the reversed *predicted* flow) returns within fb_max_px of u_prev: occluded, deformed or
/// ambiguous patches and most forward passes caught in a wrong minimum fail it. Not all: started
/// beyond the pyramid's reach a few percent stick in the same wrong minimum both ways and pass,
/// so a good prediction matters and RANSAC stays needed.
///
/// No allocation once the first two images of a size have been pushed and the point vectors
/// have reached their size. Not thread-safe; pyramids and scratch buffers are members.
class LkTracker {
 public:
  /// Throws std::invalid_argument for an even or out-of-range window.
  explicit LkTracker(const LkOptions& o = {});
  ~LkTracker();
  LkTracker(const LkTracker&) = delete;
  LkTracker& operator=(const LkTracker&) = delete;

  /// Makes `image` the new current image (builds its pyramid once, so the caller may reuse its
  /// buffer); the previous current becomes `previous`. Returns false (state unchanged) for an
  /// empty image.
  bool push(const ImageU8& image);

  /// Tracks pts_prev (in the previous image) into the current one. pts_cur: on input the
  /// predicted positions (initial flow; if its size differs from pts_prev it is reset to
  /// pts_prev, i.e. zero flow), on output the tracked ones. status[i] = 1 if tracked, inside the
  /// image and forward-backward error < fb_max_px; 0 otherwise (also for all points while fewer
  /// than two images have been pushed).
  void track(const std::vector<Eigen::Vector2f>& pts_prev, std::vector<Eigen::Vector2f>* pts_cur,
             std::vector<uint8_t>* status);

  /// Keeps a copy of the current image's pyramid as the keyframe (allocates only the first
  /// time): new landmarks found on it are tracked from it into a later image.
  void saveKeyframe();
  bool hasKeyframe() const;
  /// The saved keyframe at the tracked level (valid until the next saveKeyframe or reset).
  ImageU8 keyframeImage() const;
  /// As track(), from the saved keyframe instead of the previous image (status 0 without one).
  void trackFromKeyframe(const std::vector<Eigen::Vector2f>& pts_kf,
                         std::vector<Eigen::Vector2f>* pts_cur, std::vector<uint8_t>* status);

  /// Forgets the images and the keyframe; the next push starts a new sequence.
  void reset();

  /// Number of images held (0, 1 or 2).
  int imageCount() const;
  /// The kernel the CPU runs: "avx2" or "baseline".
  const char* kernel() const;
  /// Halvings from the pushed images to the tracked level (0 up to max_width).
  int trackedLevel() const;
  /// The halvings an image `width` px wide is tracked at, for max_width.
  static int trackedLevelFor(int width, int max_width);
  /// The kernel on one level, no pyramid and no backward check: refines *u_to, the position in
  /// `to` of what `from` shows at u_from (pixels of these images; o.window, o.max_iterations,
  /// o.epsilon, o.min_contrast, o.min_eig, o.min_ncc). False, *u_to unchanged, if a patch
  /// leaves its image, is too flat, or converges to one whose NCC is below o.min_ncc.
  static bool refine(const ImageU8& from, const ImageU8& to, const Eigen::Vector2f& u_from,
                     Eigen::Vector2f* u_to, const LkOptions& o);
  /// The current image at the tracked level: a view into the pyramid, valid until the next
  /// push or reset (empty before the first push). Keyframe matching reuses it.
  ImageU8 trackedImage() const;
  const LkOptions& options() const { return opt_; }

 private:
  struct State;
  void trackBetween(bool from_keyframe, const std::vector<Eigen::Vector2f>& pts_prev,
                    std::vector<Eigen::Vector2f>* pts_cur, std::vector<uint8_t>* status);
  LkOptions opt_;
  std::unique_ptr<State> s_;
};

}  // namespace trocar
