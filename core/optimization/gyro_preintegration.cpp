#include "core/optimization/gyro_preintegration.h"

namespace trocar {

GyroPreintegration::GyroPreintegration(const SO3d& R_c_i, const Eigen::Vector3d& b0,
                                       double noise_density)
    : R_c_i_(R_c_i), b0_(b0), sigma2_(noise_density * noise_density) {}

void GyroPreintegration::add(const Eigen::Vector3d& w_i, double dt_s) {
  if (!(dt_s > 0)) return;
  const Eigen::Matrix3d R_c_i = R_c_i_.matrix();
  const Eigen::Vector3d phi = R_c_i * (w_i - b0_) * dt_s;
  const SO3d step = SO3d::exp(phi);
  const Eigen::Matrix3d step_T = step.inverse().matrix();
  const Eigen::Matrix3d Jr = SO3d::rightJacobian(phi);
  J_b_ = step_T * J_b_ - Jr * R_c_i * dt_s;
  // Discrete white noise of density σ_g: the rate's variance over dt is σ_g² / dt, so the
  // angle's is σ_g² dt.
  cov_ = step_T * cov_ * step_T.transpose() + Jr * (sigma2_ * dt_s) * Jr.transpose();
  dR_ = dR_ * step;
  dt_sum_ += dt_s;
}

}  // namespace trocar
