#pragma once
// Accuracy of an estimated trajectory against ground truth (`trocar eval`).
//
// Association: each estimated pose is paired with the ground-truth pose of nearest stamp if
// |dt| <= 1 ms; unpaired poses are skipped (no interpolation: the simulator gives ground truth
// at every frame, and the odometry stamps poses with frame stamps). i = 1..N are the pairs.
//
// Poses are T_w_c (camera c0 in the world w); the paper writes T = T_C_T = T_w_c^-1 (its T is
// our w). With p_i = translation(T_w_c), R_i = rotation(T_w_c):
//   position error   e_i = |p_gt,i - p_est,i|                      (mm; camera centres in w)
//   rotation error   r_i = |Log(R_gt,i^T R_est,i)|                  (deg)
//   ATE              rmse = sqrt(mean e_i^2), median, max of e_i. Unaligned: w is fixed by the
//                    trocar (origin) and gravity/magnetic field (axes), which the method
//                    estimates, so an offset of the whole trajectory is an error to report.
//   ATE aligned      the same after est positions are mapped by the SE(3) (no scale) that
//                    best fits them to gt (umeyamaAlignment): the shape error alone.
//   rot rmse         sqrt(mean r_i^2)
//   ξ_i = [ω, υ]     T_gt ⊖ T_est = Log(T_gt^-1 T_est) with T = T_c_w, the paper's Fig. 4
//                    error: Log(T_w_c,gt T_w_c,est^-1), ω [rad] then υ [m]; for small errors
//                    ω ≈ the rotation error and υ ≈ p_gt - p_est, both in w.
//   RPE (Δ)          over pairs (i, j), j the pair nearest t_i + Δ and |t_j - t_i - Δ| <=
//                    min(Δ/2, max(1 ms, half the median frame spacing)), i.e. on time to
//                    within half a frame (no pair where no frame is near t_i + Δ: past
//                    the end, in a gap):
//                    E_ij = (T_gt,i^-1 T_gt,j)^-1 (T_est,i^-1 T_est,j) (relative motions in
//                    c_i); rpe_trans = sqrt(mean |trans(E_ij)|^2) mm, rpe_rot = sqrt(mean
//                    |Log(rot(E_ij))|^2) deg. A constant offset of the whole trajectory in w
//                    gives 0; a drift of v m/s gives |v| Δ.
//   tracked fraction rows of the status file with status "tracking" / all its rows.
//   max tracking err max e_i over pairs whose status row (stamp within 1 ms) says "tracking":
//                    the error the odometry was confident about.
#include <Eigen/Core>
#include <cstdint>
#include <string>
#include <utility>
#include <vector>

#include "core/eval/trajectory.h"
#include "core/geometry/se3.h"

namespace trocar {

inline constexpr int64_t kAssociationToleranceNs = 1'000'000;

/// Pairs (gt index, est index), est stamps in order; see the header comment.
std::vector<std::pair<size_t, size_t>> associate(const Trajectory& gt, const Trajectory& est,
                                                 int64_t tolerance_ns = kAssociationToleranceNs);

/// T (rotation and translation, no scale) minimising sum |dst_i - T src_i|^2, closed form
/// (Umeyama 1991): mu = centroids, C = 1/n sum (dst_i - mu_dst)(src_i - mu_src)^T = U D V^T,
/// S = diag(1, 1, det(U V^T)), R = U S V^T, t = mu_dst - R mu_src. Unique for >= 3
/// non-collinear points; identity for none. Throws std::invalid_argument on unequal sizes.
SE3d umeyamaAlignment(const std::vector<Eigen::Vector3d>& src,
                      const std::vector<Eigen::Vector3d>& dst);

struct EvalOptions {
  double rpe_delta_s = 1.0;  ///< Δ of the RPE pairs
  /// [begin, end] stamps of full occlusions (a fogged or wiped lens), e.g. from the sequence's
  /// scenario (occlusionsOf): no pose can be supported by vision there, so
  /// tracked_fraction_visible leaves those frames out.
  std::vector<std::pair<int64_t, int64_t>> occluded_ns;
};

/// The full occlusions of a simulated sequence (its scenario.yaml), empty if it has none.
std::vector<std::pair<int64_t, int64_t>> occlusionsOf(const std::string& sequence_dir);

/// Metrics (see the header comment). NaN where undefined (no pairs; no RPE pair); -1 for the
/// status figures when there is no status (or, for max_tracking_error_mm, no "tracking" pair).
struct EvalResult {
  int frames = 0;       ///< matched pairs N
  int est_poses = 0;    ///< poses in the estimate
  int gt_poses = 0;     ///< poses in the ground truth
  int rpe_pairs = 0;    ///< pairs behind the RPE
  int status_rows = 0;  ///< rows of the status file (0 if none)
  double rpe_delta_s = 0;
  double ate_rmse_mm = 0, ate_median_mm = 0, ate_max_mm = 0;
  double ate_aligned_rmse_mm = 0;
  double rot_rmse_deg = 0;
  double rpe_trans_mm = 0, rpe_rot_deg = 0;
  double tracked_fraction = -1;
  double tracked_fraction_visible = -1;  ///< among status rows outside occluded_ns
  int occluded_frames = 0;               ///< status rows inside occluded_ns
  double max_tracking_error_mm = -1;
  SE3d T_gt_est;  ///< the alignment behind ate_aligned_rmse_mm (p_gt ≈ T_gt_est p_est)
  // Per pair, in est stamp order.
  std::vector<int64_t> t_ns;
  std::vector<Eigen::Matrix<double, 6, 1>> xi;  ///< [ω rad, υ m]
  std::vector<double> pos_err_mm, rot_err_deg;
};

EvalResult evaluate(const Trajectory& gt, const Trajectory& est,
                    const std::vector<FrameStatus>* status, const EvalOptions& options = {});

/// One JSON object with every scalar of EvalResult (no per-frame arrays); NaN as null.
std::string toJson(const EvalResult& r);

}  // namespace trocar
