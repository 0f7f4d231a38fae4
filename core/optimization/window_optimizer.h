#pragma once
// The paper's windowed optimisation (§IV-C, eq_min): jointly minimises, over a window of
// keyframe poses (and, beyond the paper, the landmarks and each board's gyro bias),
//   Σ_k ρ_k(‖α_k r_k‖),   α_k = β_k / (N_k √Var_k)                     (§VI-C)
// with r_k the pivot, accelerometer, magnetometer, reprojection and gyroscope residuals
// (pivot_residual.h ... gyro_residual.h), N_k the number of residuals of k's type in its
// keyframe, β = γ for the gyroscope, 1 - γ for reprojection and 1 otherwise, ρ Huber for
// reprojection only. Synchronous: process(window) -> result; the daemon runs it on its
// low-priority thread, `trocar replay --variant full` inline. Ceres stays in the .cpp.
//
// Gauge: the absolute residuals fix the world frame — pivot (2 of the translation), the
// accelerometer (roll and pitch) and the magnetometer (heading) — and stereo landmarks seen in
// their anchor keyframe fix the scale. Keyframes marked fixed (older anchors) are constants.
// What is left free when no field residual survives the gate (heading about gravity) is fixed
// by holding the oldest keyframe constant if the window has no fixed keyframe.
#include <algorithm>
#include <array>
#include <string>
#include <vector>

#include "core/models/camera.h"
#include "core/models/trocar_constraint.h"
#include "core/optimization/optimization_options.h"
#include "core/optimization/window.h"

namespace trocar {

enum class ResidualType { kPivot, kGravity, kField, kReprojection, kGyro };
constexpr int kResidualTypeCount = 5;
const char* toString(ResidualType t);  ///< "pivot", "accelerometer", ...

/// Unit of r for each type as Table II gives it: "cm", "g", "uT", "px", "rad".
const char* unitOf(ResidualType t);

/// Sums over the components r_j of a type's residuals (without α, in Table II's units), for
/// the expectation and variance of Table II: E = sum / n, Var = sum_sq / n - E².
struct ResidualMoments {
  double n = 0, sum = 0, sum_sq = 0;
  void add(double r) { n += 1, sum += r, sum_sq += r * r; }
  void add(const ResidualMoments& m) { n += m.n, sum += m.sum, sum_sq += m.sum_sq; }
  double mean() const { return n > 0 ? sum / n : 0; }
  double variance() const { return n > 1 ? std::max(0.0, sum_sq / n - mean() * mean()) : 0; }
};

struct WindowTypeCost {
  int count = 0;                 ///< residual blocks of this type
  double before = 0, after = 0;  ///< its share of the cost (Ceres' ½ Σ ρ(‖α r‖²))
  /// The same without β and without the loss: ½ Σ ‖r / (N √Var)‖², so that the cost of a type
  /// can be compared across γ (the paper's Δf = after - before, Fig. 6, per type).
  double normalised_before = 0, normalised_after = 0;
  ResidualMoments moments_before, moments_after;  ///< r at the window's input, at its solution
  std::vector<float> samples_before, samples_after;  ///< each r_j, with keep_residuals only
  /// Robust variance of one component of r (without α, in Table II's units) at the solution:
  /// (1.4826 median |r_j|)², a MAD about zero that a few outliers do not move. 0: no residual.
  double variance = 0;
};

struct WindowResult {
  bool ok = false;          ///< false: nothing to apply (see why)
  std::string why;          ///< "", "too few keyframes", "cost rose", "no convergence", ...
  std::vector<SE3d> T_c_w;  ///< per keyframe (fixed ones unchanged)
  std::vector<Eigen::Vector3d> x_c;                ///< per landmark, in its anchor
  std::vector<std::vector<Eigen::Vector3d>> bias;  ///< [keyframe][board], rad/s
  std::array<WindowTypeCost, kResidualTypeCount> cost{};
  int skipped = 0;  ///< inputs with NaN or bad indices, never given to Ceres
  int gated_field = 0, gated_gravity = 0;
  int iterations = 0;
  double solve_ms = 0;
};

class WindowOptimizer {
 public:
  WindowOptimizer(const StereoRig& rig, const TrocarConstraint& constraint,
                  const WindowOptions& options);
  WindowResult process(const Window& window) const;
  const WindowOptions& options() const { return opt_; }

 private:
  StereoRig rig_;
  TrocarConstraint constraint_;
  WindowOptions opt_;
};

}  // namespace trocar
