#pragma once
// Not in the paper (its conclusion asks for the gyro bias online): a board's gyro bias is a
// random walk, so consecutive keyframes' biases differ by a whitened step, and the window's
// first bias keeps what the previous windows learnt:
//   r_walk  = (b_k+1 - b_k) / (σ_bw √Δt)       σ_bw: gyro random walk, rad/s²/√Hz
//   r_prior = (b_0 - b_prior) / σ_prior
// Both dimensionless (already whitened, unlike the paper's residuals).
#include <Eigen/Core>

namespace trocar {

struct BiasWalkResidual {
  static constexpr int kSize = 3;
  double inv_sigma = 1;  ///< 1 / (σ_bw √Δt)

  template <typename T>
  bool operator()(const T* b1, const T* b2, T* r) const {
    for (int k = 0; k < 3; ++k) r[k] = T(inv_sigma) * (b2[k] - b1[k]);
    return true;
  }
};

struct BiasPriorResidual {
  static constexpr int kSize = 3;
  Eigen::Vector3d b_prior = Eigen::Vector3d::Zero();
  double inv_sigma = 1;

  template <typename T>
  bool operator()(const T* b, T* r) const {
    for (int k = 0; k < 3; ++k) r[k] = T(inv_sigma) * (b[k] - T(b_prior[k]));
    return true;
  }
};

}  // namespace trocar
