#pragma once
// Readings of a vector of known length in a turning sensor, under the paper's models (§V-B)
//   ã = (a − g) / d_a + b_a,   m̃ = m / d_m + b_m,
// lie on a sphere of centre b and radius R / d (R: g = 9.81 m/s², or the local field's
// strength). `fitSphere` finds b and d from readings r_k spread over that sphere:
//   min_{b,d} Σ_k (d |r_k − b| − R)² / σ_k²
// started from the linear fit |r|² = 2 rᵀb + c (c = R²/d² − |b|²) and refined by Gauss-Newton.
// `fitEllipsoid` is the option beyond the paper's model, a symmetric W for the soft iron of a
// board's surroundings (or per-axis scales of an accelerometer):
//   min_{b,W} Σ_k (|W (r_k − b)| − R)² / σ_k²,   W = Wᵀ,   started from the sphere (W = d I).
// Each reports its formal 1σ, scaled up by √(χ²/dof) when the residuals exceed their noise,
// and the spread of the readings' directions, the smallest eigenvalue of 1/n Σ u_k u_kᵀ
// (u_k = (r_k − b) / |r_k − b|): 1/3 when they cover the sphere evenly, 0 when they lie in
// one plane or along one axis, where b along its normal and d cannot be told apart. Before
// fitting, the readings' own cloud must spread (its smallest variance over its mean |r|²,
// 1/3 even, 1/12 a hemisphere): a ring or a cluster would fit a sphere of any centre.
#include <Eigen/Core>
#include <vector>

namespace trocar {

struct SphereFitResult {
  Eigen::Vector3d b = Eigen::Vector3d::Zero();
  double d = 1.0;
  Eigen::Matrix3d W = Eigen::Matrix3d::Identity();  ///< d I for the sphere
  Eigen::Vector3d b_sigma = Eigen::Vector3d::Zero();
  double d_sigma = 0;
  double rms = 0;       ///< of d |r_k − b| − R, in R's units
  double max_abs = 0;   ///< the largest |residual|
  double chi2_dof = 0;  ///< Σ (r/σ)² / (n − parameters): about 1 when the model fits
  double spread = 0;    ///< see above
  std::vector<double> residuals;
};

/// Throws InputError with fewer than 5 readings, mismatched sizes, or a degenerate spread
/// cloud (its spread below `min_spread`), naming `what` ("board 0's accelerometer") in the message.
SphereFitResult fitSphere(const std::vector<Eigen::Vector3d>& r, const std::vector<double>& sigma,
                          double radius, const char* what, double min_spread = 0.02);
/// Starts from `start` (fitSphere's); W's formal 1σ is not reported, b's is.
SphereFitResult fitEllipsoid(const std::vector<Eigen::Vector3d>& r,
                             const std::vector<double>& sigma, double radius,
                             const SphereFitResult& start);

}  // namespace trocar
