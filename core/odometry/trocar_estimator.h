#pragma once
// Online trocar estimation (the paper's variant V4, DESIGN.md §4). Every keyframe's shaft is a
// line in the world, a_k + λ u_k with a_k = T_w_c(o_c), u_k = R_w_c d_c. The trocar is the point
// closest to all lines in the least-squares sense:
//   A p = b,  A = Σ (I - u_k u_kᵀ),  b = Σ (I - u_k u_kᵀ) a_k.
// A's smallest eigenvalue grows with the angular spread of the lines; the estimate is trusted
// once it is large enough and the lines meet well (RMS distance to p small). Its covariance is
// σ² A⁻¹ with σ² the mean squared line distance. A trocar that moves (the scope went through
// another port) shows up as residuals far above the fit: the estimator then starts over.
#include <Eigen/Core>
#include <deque>

#include "core/geometry/se3.h"
#include "core/models/trocar_constraint.h"

namespace trocar {

struct TrocarEstimatorOptions {
  int min_lines = 8;
  double min_eigenvalue = 0.02;  ///< of A / N: (≈ sin² of the spread, ~8°)
  double max_rms_m = 0.003;      ///< lines must meet within 3 mm to be trusted
  double moved_m = 0.015;        ///< a new line this far from a trusted trocar: it moved
  int moved_count = 5;           ///< consecutive far lines before starting over
  int window = 200;              ///< lines kept
};

class TrocarEstimator {
 public:
  explicit TrocarEstimator(const TrocarConstraint& shaft, const TrocarEstimatorOptions& o = {});

  /// Adds the shaft line of camera pose T_w_c. Returns true if the estimate changed.
  bool add(const SE3d& T_w_c);
  bool trusted() const { return trusted_; }
  const Eigen::Vector3d& p_w_trocar() const { return p_; }
  /// 3x3 covariance (m²) of p_w_trocar.
  const Eigen::Matrix3d& covariance() const { return cov_; }
  double rms() const { return rms_; }
  int lines() const { return static_cast<int>(lines_.size()); }
  int restarts() const { return restarts_; }

  /// The world moved (p_w_new = D p_w: a window's correction, the IR alignment): every line and
  /// the estimate move with it.
  void transform(const SE3d& D);

  /// Distance of the shaft line of T_w_c from a point (m).
  double distance(const SE3d& T_w_c, const Eigen::Vector3d& p_w) const;

 private:
  void solve();
  struct Line {
    Eigen::Vector3d a, u;
  };
  TrocarConstraint shaft_;
  TrocarEstimatorOptions opt_;
  std::deque<Line> lines_;
  Eigen::Vector3d p_ = Eigen::Vector3d::Zero();
  Eigen::Matrix3d cov_ = Eigen::Matrix3d::Identity();
  double rms_ = 0;
  bool trusted_ = false, has_trusted_ = false;
  Eigen::Vector3d p_trusted_ = Eigen::Vector3d::Zero();
  int far_ = 0, restarts_ = 0;
};

}  // namespace trocar
