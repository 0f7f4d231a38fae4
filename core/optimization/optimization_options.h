#pragma once
// The windowed optimisation's options (docs/optimization.md), apart from its code so that the
// odometry's options can carry them (one key table for trocard and `trocar replay --config`,
// core/odometry/odometry_options_yaml.h) without including the solver.
#include <cstdint>

namespace trocar {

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
  /// Levenberg-Marquardt's first trust region (Ceres' default is 1e4). A window's biases
  /// are tied from keyframe to keyframe by the random walk (σ ≈ 1e-5 rad/s over 0.2 s) and
  /// pulled together only by the gyro terms, ~1e4 times weaker: after Jacobi scaling their
  /// common move has a curvature ~1e-8 of the rest, and a damping of 1/1e4 let it move 3 % in
  /// 10 iterations. At 1e10 the first steps are Gauss-Newton's and a window converges in
  /// 3-6 iterations, bias included (WindowOptimizer.RecoversTheGyroBiasWithinTheIterationBudget).
  double initial_trust_region_radius = 1e10;
  int threads = 1;
  /// Beyond the paper (its conclusion asks for it): each type's Var from the residuals of the
  /// windows solved so far (a robust estimate, see KeyframeOptimizer) instead of Table II's.
  bool adaptive_weights = false;
  /// The paper's 1/N_k in α: each type weighs as one residual per keyframe, however many it
  /// has. false: each residual whitened on its own (α = β / √Var), a maximum-likelihood
  /// weighting under which a keyframe's hundreds of pixels outweigh one magnetometer mean.
  bool normalise_counts = true;
  /// Hold the window's oldest keyframe where the previous windows (or the odometry) put it
  /// when no older anchor is fixed: the window then refines the trajectory's shape and keeps
  /// its place. false: only the absolute terms (pivot, gravity, field) place it (the paper).
  bool hold_oldest = false;
  /// How much each window's estimate moves the variance (an exponential average).
  double adaptive_rate = 0.5;
  /// Keep every residual component before and after each solve (for `trocar study
  /// residuals`' histograms): allocates per window, never in trocard.
  bool keep_residuals = false;
};

struct WindowBuilderOptions {
  int window = 10;   ///< keyframes optimised together
  int trigger = 10;  ///< a window every this many keyframes
  int64_t imu_mean_ns = 100'000'000;
  /// σ of the bias prior each window starts from (rad/s). Next to no prior: the gyro's own
  /// residuals, weighed with Table II's variance and the paper's 1/N, carry little, and at
  /// σ 1 rad/s the prior still held a window 5 % of the way to a calibration 0.47 °/s off
  /// (WindowBuilder.KeyframeObservationsFitTheTruePoses).
  double bias_prior_sigma = 100.0;
  int kept_keyframes = 40;  ///< history kept for anchors (older ones' landmarks are dropped)
};

struct KeyframeOptimizerOptions {
  WindowOptions solver;
  WindowBuilderOptions window;
  /// What a solved window feeds back: the gyro biases always; with feedback_pose also the
  /// world map of its newest keyframe and its landmarks (map_correction.h). Without, the
  /// odometry keeps its own pose and attitude filter and only integrates with the new biases.
  bool feedback_pose = true;
};

}  // namespace trocar
