#pragma once
// Nonlinear refinement of one camera pose T_c_w (c = c0) from 3-D/2-D matches in both eyes,
// with the trocar constraint and the gyro prediction as priors (Gauss-Newton on SE(3), left
// perturbation T ← Exp(δ) T, δ = [ω, υ]):
//   E(T) = Σ_j ρ_H(‖Π_k(T_ck_c0 T p_w,j) - u_j‖ / σ_px)²                      (eq_res2D)
//        + ‖B (t_c_w - o_c) / σ_pivot‖²            (eq_respivot; only with a trocar)
//        + ‖Log(R_c_w R_pred⁻¹) / σ_rot‖²          (gyro prior; only with a prediction)
// ρ_H is Huber on the normalised reprojection error. dp_c/dδ = [-[p_c]×, I].
#include <Eigen/Core>
#include <cstdint>
#include <vector>

#include "core/geometry/se3.h"
#include "core/models/camera.h"
#include "core/models/trocar_constraint.h"

namespace trocar {

struct Observation {
  Eigen::Vector3d p_w;
  Eigen::Vector2d u;
  int cam = 0;  ///< 0 left, 1 right
};

struct PoseRefinerOptions {
  int iterations = 8;
  double sigma_px = 1.0;
  double huber = 2.0;             ///< on the normalised error
  double sigma_pivot_m = 0.0005;  ///< how tightly the constraint holds
  double sigma_rot_rad = 0.0005;  ///< trust in the gyro prediction per frame (0.03°)
};

class PoseRefiner {
 public:
  PoseRefiner(const StereoRig& rig, const PoseRefinerOptions& o = {});

  /// Refines T_c_w in place. `constraint` (with the trocar at p_w_trocar) and `R_pred` may be
  /// null. Returns the final RMS reprojection error (px) of the observations, and fills
  /// `inlier` (normalised error below the Huber threshold).
  /// sigma_rot_rad > 0 overrides the options' (a tiny one holds the rotation at R_pred).
  double refine(const std::vector<Observation>& obs, const TrocarConstraint* constraint,
                const Eigen::Vector3d& p_w_trocar, const SO3d* R_pred, SE3d* T_c_w,
                std::vector<uint8_t>* inlier, double sigma_rot_rad = 0) const;

 private:
  using Mat6 = Eigen::Matrix<double, 6, 6>;
  using Vec6 = Eigen::Matrix<double, 6, 1>;
  // One Gauss-Newton iteration's normal equations H δ = -g, term by term (the three of E).
  void addReprojection(const std::vector<Observation>& obs, const SE3d& T, Mat6* H, Vec6* g) const;
  void addPivot(const TrocarConstraint& cs, const SE3d& T_c_t, Mat6* H, Vec6* g) const;
  static void addRotationPrior(const SO3d& R, const SO3d& R_pred, double sigma_rot, Mat6* H,
                               Vec6* g);
  /// RMS reprojection error (px) at T, and which observations are within the Huber threshold.
  double finalErrors(const std::vector<Observation>& obs, const SE3d& T,
                     std::vector<uint8_t>* inlier) const;

  StereoRig rig_;
  SE3d T_c1_c0_;
  PoseRefinerOptions opt_;
};

}  // namespace trocar
