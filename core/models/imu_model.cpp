#include "core/models/imu_model.h"

#include <algorithm>
#include <cmath>

namespace trocar {

MagneticField MagneticField::earth(double field_ut, double inclination_rad) {
  MagneticField f;
  f.m_w = field_ut * Eigen::Vector3d(std::cos(inclination_rad), 0.0, -std::sin(inclination_rad));
  return f;
}

Eigen::Vector3d MagneticField::at(const Eigen::Vector3d& p_w) const {
  if (dipole_moment_w.isZero()) return m_w;
  const Eigen::Vector3d r = p_w - dipole_p_w;
  const double d = r.norm();
  if (d < 1e-3) return m_w;  // inside the source: the model does not apply
  const Eigen::Vector3d u = r / d;
  // B = µ0/4π (3 (m·û) û - m) / d³, µ0/4π = 1e-7 T·m/A, in µT.
  const Eigen::Vector3d B_t = 1e-7 * (3.0 * dipole_moment_w.dot(u) * u - dipole_moment_w) / (d * d * d);
  return m_w + 1e6 * B_t;
}

ImuSampler::ImuSampler(const ImuIntrinsics& initial, const ImuNoise& noise, double rate_hz,
                       double duration_s, uint64_t seed)
    : x0_(initial), noise_(noise), dt_(1.0 / rate_hz), rng_imu_(seed), rng_mag_(seed ^ 0xA5A5A5A5ull) {
  std::mt19937_64 rng_bias(seed * 31 + 7);
  const size_t knots = static_cast<size_t>(duration_s / kKnot) + 3;
  bg_.resize(knots);
  ba_.resize(knots);
  bg_[0] = initial.b_g;
  ba_[0] = initial.b_a;
  const double sq = std::sqrt(kKnot);
  for (size_t k = 1; k < knots; ++k) {
    bg_[k] = bg_[k - 1] + noise.gyro_random_walk * sq * gauss3(rng_bias);
    ba_[k] = ba_[k - 1] + noise.accel_random_walk * sq * gauss3(rng_bias);
  }
}

Eigen::Vector3d ImuSampler::gauss3(std::mt19937_64& rng) {
  const double a = n01_(rng), b = n01_(rng), c = n01_(rng);
  return Eigen::Vector3d(a, b, c);
}

ImuIntrinsics ImuSampler::intrinsicsAt(double t_s) const {
  ImuIntrinsics x = x0_;
  const double f = std::clamp(t_s / kKnot, 0.0, static_cast<double>(bg_.size() - 1));
  const size_t k = std::min(static_cast<size_t>(f), bg_.size() - 2);
  const double w = f - static_cast<double>(k);
  x.b_g = (1 - w) * bg_[k] + w * bg_[k + 1];
  x.b_a = (1 - w) * ba_[k] + w * ba_[k + 1];
  return x;
}

ImuSample ImuSampler::sample(double t_s, int64_t t_ns, int imu, const Eigen::Vector3d& omega_i,
                             const Eigen::Vector3d& f_i) {
  const ImuIntrinsics x = intrinsicsAt(t_s);
  const double sq = std::sqrt(dt_);
  ImuSample s;
  s.t_ns = t_ns;
  s.imu = imu;
  s.gyro_i = omega_i + x.b_g + (noise_.gyro_noise_density / sq) * gauss3(rng_imu_);
  s.accel_i = f_i / x.d_a + x.b_a + (noise_.accel_noise_density / sq) * gauss3(rng_imu_);
  return s;
}

MagSample ImuSampler::sampleMag(int64_t t_ns, int imu, const Eigen::Vector3d& m_i) {
  MagSample s;
  s.t_ns = t_ns;
  s.imu = imu;
  s.mag_i = m_i / x0_.d_m + x0_.b_m + noise_.mag_noise_ut * gauss3(rng_mag_);
  return s;
}

}  // namespace trocar
