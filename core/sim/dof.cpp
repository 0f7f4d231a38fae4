#include "core/sim/dof.h"

#include <cmath>
#include <random>

namespace trocar {
namespace {

/// Quintic smootherstep 0→1 on [0, 1].
double smootherstep(double x) {
  if (x <= 0) return 0;
  if (x >= 1) return 1;
  return x * x * x * (x * (x * 6 - 15) + 10);
}

}  // namespace

SmoothDof::SmoothDof(const DofMotion& m, double scale, uint64_t& state)
    : mean_(m.mean), scale_(scale), amp_(m.amplitude), ramps_(m.ramps) {
  std::mt19937_64 rng(state++);
  std::uniform_real_distribution<double> phase(0.0, 2 * M_PI);
  for (double f : m.freq_hz) {
    omega_.push_back(2 * M_PI * f);
    phase_.push_back(phase(rng));
  }
}

double SmoothDof::operator()(double t) const {
  double v = mean_;
  for (size_t k = 0; k < amp_.size(); ++k) v += amp_[k] * std::sin(omega_[k] * t + phase_[k]);
  for (const Ramp& r : ramps_) v += r.delta * smootherstep((t - r.start_s) / r.duration_s);
  return v * scale_;
}

}  // namespace trocar
