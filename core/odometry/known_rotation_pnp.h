#pragma once
// Camera translation from 3-D/2-D matches when the rotation is known: the gyro's prediction
// (paper Algorithm 1, line 4: "PnP in RANSAC ... initialised by the gyro"). With R_c_w fixed, a
// landmark p_w seen at the undistorted normalised point x = (u, v, 1) gives, for a = R_c_w p_w,
//   (a + t) ∥ x   ⇔   t_x - u t_z = u a_z - a_x,   t_y - v t_z = v a_z - a_y,
// two linear equations in t. Two matches determine t (least squares of four equations), so
// RANSAC needs ~17 samples for 99% confidence at 50% outliers where a general P3P needs ~35, and
// the rotation, which the gyro measures better than a few matches can, is not re-estimated from
// outliers. Rotation errors the gyro prediction carries are left to the refinement that follows
// (PoseRefiner), which frees all six degrees of freedom.
//
// Allocation-free once the inlier vector has reached its size; deterministic (own RNG).
#include <Eigen/Core>
#include <cstdint>
#include <vector>

#include "core/geometry/se3.h"

namespace trocar {

struct KnownRotationPnpOptions {
  int iterations = 60;
  double threshold = 2e-3;  ///< reprojection error in the normalised plane (~ px / focal length)
  double min_depth = 1e-3;  ///< m, in front of the camera
};

class KnownRotationPnp {
 public:
  explicit KnownRotationPnp(const KnownRotationPnpOptions& o = {}) : opt_(o) {}

  /// p_w[j] seen at x_n[j] (undistorted normalised coordinates). On success T_c_w = (R_c_w, t)
  /// with t refitted on the inliers, inlier[j] set, and the inlier count returned; 0 if fewer
  /// than two matches or no sample gives a valid solution.
  int solve(const std::vector<Eigen::Vector3d>& p_w, const std::vector<Eigen::Vector2d>& x_n,
            const SO3d& R_c_w, SE3d* T_c_w, std::vector<uint8_t>* inlier);

  /// Sizes the buffers for up to n matches (then solve() allocates nothing up to n).
  void reserve(size_t n) { a_.reserve(n); }
  const KnownRotationPnpOptions& options() const { return opt_; }
  void setThreshold(double t) { opt_.threshold = t; }
  void setIterations(int n) { opt_.iterations = n; }

 private:
  uint64_t next();  // xorshift64*
  KnownRotationPnpOptions opt_;
  uint64_t rng_ = 0x9E3779B97F4A7C15ull;
  std::vector<Eigen::Vector3d> a_;  // R_c_w p_w, reused
};

}  // namespace trocar
