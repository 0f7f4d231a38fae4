#pragma once
// One degree of freedom of a simulated motion over time (scenario.h's DofMotion):
//   scale · (mean + Σ_k amplitude_k sin(2π freq_k t + φ_k) + Σ ramps),
// the phases φ_k drawn from a seed state that each new one advances (so the scope's four and
// a board's six draw in a fixed order), a ramp a quintic smootherstep (C2, so an IMU on it
// stays physical).
#include <cstdint>
#include <vector>

#include "core/sim/scenario.h"

namespace trocar {

class SmoothDof {
 public:
  SmoothDof() = default;
  /// Advances `state` by one.
  SmoothDof(const DofMotion& m, double scale, uint64_t& state);
  double operator()(double t) const;

 private:
  double mean_ = 0, scale_ = 1;
  std::vector<double> amp_, omega_, phase_;
  std::vector<Ramp> ramps_;
};

}  // namespace trocar
