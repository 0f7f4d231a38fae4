#pragma once
// The windowed optimisation as one stage (docs/optimization.md): keyframe records and IMU
// samples in, a MapCorrection out whenever a window was due and solved. Synchronous:
// `trocar replay --variant full` calls it inline after each keyframe, trocard on its
// low-priority keyframe thread; both get the same corrections from the same input. Allocates
// (the builder and Ceres): never on the real-time path.
#include <array>
#include <cstdint>
#include <memory>
#include <string>
#include <vector>

#include "core/io/calibration.h"
#include "core/odometry/keyframe_record.h"
#include "core/odometry/map_correction.h"
#include "core/optimization/optimization_options.h"
#include "core/optimization/window_builder.h"
#include "core/optimization/window_optimizer.h"

namespace trocar {

/// One residual type over every window built: Table II's statistics and Fig. 6's Δf.
struct ResidualTotals {
  ResidualMoments before, after;  ///< r at the windows' inputs (the odometry's), at solutions
  double delta_f = 0;             ///< Σ over windows of normalised_after - normalised_before
  uint64_t windows = 0;           ///< windows that had this type
  std::vector<float> samples_before, samples_after;  ///< with keep_residuals only
  double meanDeltaF() const { return windows ? delta_f / static_cast<double>(windows) : 0; }
};

struct KeyframeOptimizerStats {
  uint64_t keyframes = 0;
  uint64_t windows = 0;          ///< due and built
  uint64_t solved = 0;           ///< applied (ok)
  uint64_t discarded = 0;        ///< cost rose, no convergence, too small: the odometry went on
  uint64_t skipped_inputs = 0;   ///< NaN or bad indices in windows, never given to Ceres
  std::vector<double> solve_ms;  ///< per window
  std::string last_why;          ///< why the last discarded window was
  std::array<ResidualTotals, kResidualTypeCount> residuals{};
};

class KeyframeOptimizer {
 public:
  KeyframeOptimizer(const SequenceCalibration& calib, const KeyframeOptimizerOptions& options);

  void addImu(const ImuSample& s) { builder_.addImu(s); }
  void addMag(const MagSample& s) { builder_.addMag(s); }
  /// Adds a keyframe; if that makes a window due, solves it. True when *out holds a new
  /// correction (reserve it like the odometry's records and copying into it does not allocate
  /// once warm).
  bool process(const KeyframeRecord& k, MapCorrection* out);
  const KeyframeOptimizerStats& stats() const { return stats_; }
  const WindowResult& lastResult() const { return last_; }
  const WindowBuilder& builder() const { return builder_; }
  /// The options the next window is solved with (with adaptive_weights, its variances).
  const WindowOptions& solverOptions() const { return solver_.options(); }

 private:
  void adaptWeights(const WindowResult& r);
  void addResidualTotals(const WindowResult& r);

  WindowBuilder builder_;
  WindowOptimizer solver_;
  StereoRig rig_;
  TrocarConstraint constraint_;
  KeyframeOptimizerStats stats_;
  bool feedback_pose_ = true;
  WindowResult last_;
};

}  // namespace trocar
