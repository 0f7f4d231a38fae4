#pragma once
// ReprojectionResidual (reprojection_residual.h, eq_res2D_new) with analytic Jacobians: the
// window's most numerous residual, where automatic differentiation (17-wide Jets) took 80 % of
// a solve. Same value as the functor; Jacobians w.r.t. the ambient pose blocks (quaternion
// x, y, z, w and t, pose_block.h), which Ceres maps to the tangent through the manifold.
//   p_w = R_aᵀ (x - t_a),  p_c = R p_w + t,  p_e = R_e p_c + t_e,  r = w (Π_e(p_e) - u)
//   ∂r/∂t = w J_Π R_e,  ∂r/∂x = w J_Π R_e R R_aᵀ,  ∂r/∂t_a = -∂r/∂x,
//   ∂r/∂q = w J_Π R_e ∂(R(q) p_w)/∂q,  ∂r/∂q_a = w J_Π R_e R ∂(R(q_a)ᵀ y)/∂q_a,  y = x - t_a
// with, for q = (v, w) on the unit sphere and the normalisation's (I - q qᵀ):
//   ∂(R(q) p)/∂v = 2 (v pᵀ + (v·p) I - 2 p vᵀ) - 2 w [p]×,   ∂(R(q) p)/∂w = 2 v × p
// Checked against the functor's automatic differentiation in tests/unit/test_optimization.cpp.
#include <ceres/sized_cost_function.h>

#include "core/optimization/reprojection_residual.h"

namespace trocar {

class ReprojectionCost : public ceres::SizedCostFunction<2, 7, 7, 3> {
 public:
  explicit ReprojectionCost(const ReprojectionResidual& r) : r_(r) {}
  bool Evaluate(double const* const* parameters, double* residuals,
                double** jacobians) const override;

 private:
  ReprojectionResidual r_;
};

/// ∂(R(q) p)/∂q for the quaternion storage (x, y, z, w), q unit, normalisation included (3x4).
Eigen::Matrix<double, 3, 4> rotatedPointJacobian(const Eigen::Quaterniond& q,
                                                 const Eigen::Vector3d& p);

}  // namespace trocar
