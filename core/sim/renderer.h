#pragma once
// Ray-casting renderer of the abdomen scene for a stereo laparoscope.
// Per pixel: the ray of the distorted pixel (precomputed once per camera), the nearest hit
// among the cavity wall, organs and instruments (objects culled per 16×16 tile by bounding
// cones), then shading with the scope's light at the lens: albedo · (cos θ + specular) / d²,
// vignetting, sensor noise, smoke and a fogged lens. Grey 8-bit output, as the odometry uses.
#include <Eigen/Core>
#include <cstdint>
#include <memory>
#include <vector>

#include "core/geometry/se3.h"
#include "core/models/camera.h"
#include "core/sim/scene.h"
#include "core/types/image.h"

namespace trocar {

class StereoRenderer {
 public:
  /// With `helper_thread` and more than one CPU the right eye renders on a thread of its own
  /// while the caller renders the left: the same pixels, in about half the time.
  StereoRenderer(const AbdomenScene& scene, const StereoRig& rig, const RenderOptions& options,
                 bool helper_thread = true);
  ~StereoRenderer();
  StereoRenderer(const StereoRenderer&) = delete;
  StereoRenderer& operator=(const StereoRenderer&) = delete;

  /// Renders c0 (left) and c1 (right) for camera pose T_w_c0. `poses` > 1 entries average a
  /// motion-blurred exposure (all share `state`). `noise_seed` makes the noise per frame.
  void render(const SceneState& state, const std::vector<SE3d>& T_w_c0, uint64_t noise_seed,
              ImageU8& left, ImageU8& right);
  void render(const SceneState& state, const SE3d& T_w_c0, uint64_t noise_seed, ImageU8& left,
              ImageU8& right) {
    render(state, std::vector<SE3d>{T_w_c0}, noise_seed, left, right);
  }

  /// Distance along the unit ray `ray_c` from camera c (pose T_w_c) to the first surface.
  double rayDistance(const SceneState& state, const SE3d& T_w_c, const Eigen::Vector3d& ray_c) const;

 private:
  struct Tile {
    int x0, y0, x1, y1;
    float cx, cy, cz;  ///< centre ray
    float cos_b, sin_b;
  };
  struct Eye {
    int width = 0, height = 0;
    std::vector<float> rx, ry, rz, gain;  ///< unit ray per pixel (camera frame), light gain
    float pixel_angle = 0;                ///< rad per pixel at the centre (1 / fx)
    std::vector<Tile> tiles;
    SE3d T_c0_c;
  };
  void setupEye(Eye& eye, const PinholeRadtan& cam, const SE3d& T_c0_c);
  /// Shades every pixel into accum (added to it when `add`, for motion blur).
  void renderEye(const Eye& eye, const SceneState& state, const SE3d& T_w_c, bool add,
                 float* accum) const;
  void finish(const Eye& eye, const SceneState& state, const float* accum, float scale,
              uint64_t noise_seed, ImageU8& out) const;
  /// Eye e of render(): its exposures accumulated, then finished into `out`.
  void renderOneEye(int e, const SceneState& state, const std::vector<SE3d>& T_w_c0,
                    float exposure, uint64_t noise_seed, ImageU8& out);
  struct RightEye;
  struct EyeFrame;  ///< one eye's view of one frame: objects, culling, the ray cast, shading

  const AbdomenScene& scene_;
  RenderOptions opt_;
  Eye eyes_[2];
  std::vector<float> accum_[2];  ///< per eye: the two may render at once
  std::unique_ptr<RightEye> right_;  ///< the helper thread, with more than one CPU
  std::vector<float> noise_;  ///< pre-drawn sensor noise
};

}  // namespace trocar
