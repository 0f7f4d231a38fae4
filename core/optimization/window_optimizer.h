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
#include <array>
#include <string>
#include <vector>

#include "core/models/camera.h"
#include "core/models/trocar_constraint.h"
#include "core/optimization/window.h"

namespace trocar {

enum class ResidualType { kPivot, kGravity, kField, kReprojection, kGyro };
constexpr int kResidualTypeCount = 5;
const char* toString(ResidualType t);  ///< "pivot", "accelerometer", ...

struct WindowOptions {
  /// Var[r_k] per type in the paper's units (Table II, measured on real data): px², rad²,
  /// cm², g², µT² (the table's column is read as variances of one component).
  double var_reprojection = 9.3767;
  double var_gyro = 0.0051;
  double var_pivot = 0.4374;
  double var_gravity = 0.0405;
  double var_field = 4.2801;
  double gamma = 0.4;  ///< gyroscope (γ) vs reprojection (1 - γ), §VI-D; 0.4: all costs fall
  /// Huber threshold, in standard deviations of one reprojection residual (‖r‖ = δ √Var);
  /// on ‖α r‖ that is δ β / N. The paper gives no value; 1.345 is Huber's 95 % efficiency.
  double huber_delta = 1.345;
  bool optimise_landmarks = true;
  bool estimate_gyro_bias = true;
  double gyro_random_walk = 2.0e-5;  ///< rad/s²/√Hz, the calibration's: the bias walk
  /// The magnetometer gate: a keyframe's field whose magnitude is off |m_w| by more than this
  /// fraction, or whose angle to gravity is off the world's by more, is disturbed: dropped.
  double field_magnitude_tolerance = 0.1;
  double field_inclination_tolerance_deg = 5.0;
  /// The accelerometer gate: |g_c| off 9.81 by more than this (m/s²): the scope accelerates.
  double gravity_magnitude_tolerance = 0.5;
  int max_iterations = 10;
  int threads = 1;
};

struct WindowTypeCost {
  int count = 0;                 ///< residual blocks of this type
  double before = 0, after = 0;  ///< its share of the cost (Ceres' ½ Σ ρ(‖α r‖²))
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
