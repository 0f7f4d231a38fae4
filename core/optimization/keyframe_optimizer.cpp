#include "core/optimization/keyframe_optimizer.h"

#include <algorithm>
#include <cmath>

namespace trocar {

KeyframeOptimizer::KeyframeOptimizer(const SequenceCalibration& calib,
                                     const KeyframeOptimizerOptions& o)
    : builder_(calib, o.window),
      solver_(calib.rig, calib.constraint, o.solver),
      rig_(calib.rig),
      constraint_(calib.constraint),
      feedback_pose_(o.feedback_pose) {}

// Adaptive weights: each type's Var moves towards the robust variance of its residuals at the
// last solution, so a term that fits the data better than Table II says weighs more and one
// that does not (a disturbed field that passed the gate, an accelerating scope) less. Floored
// so a type that fits exactly cannot take over (1e-6 of Table II's value).
void KeyframeOptimizer::adaptWeights(const WindowResult& r) {
  WindowOptions o = solver_.options();
  const WindowOptions table2;
  double* var[kResidualTypeCount] = {&o.var_pivot, &o.var_gravity, &o.var_field,
                                     &o.var_reprojection, &o.var_gyro};
  const double ref[kResidualTypeCount] = {table2.var_pivot, table2.var_gravity, table2.var_field,
                                          table2.var_reprojection, table2.var_gyro};
  for (int t = 0; t < kResidualTypeCount; ++t) {
    const double v = r.cost[t].variance;
    if (!(v > 0) || !std::isfinite(v)) continue;
    const double next = (1 - o.adaptive_rate) * *var[t] + o.adaptive_rate * v;
    *var[t] = std::max(next, 1e-6 * ref[t]);
  }
  solver_ = WindowOptimizer(rig_, constraint_, o);
}

void KeyframeOptimizer::addResidualTotals(const WindowResult& r) {
  for (int t = 0; t < kResidualTypeCount; ++t) {
    const WindowTypeCost& c = r.cost[t];
    if (c.count == 0) continue;
    ResidualTotals& s = stats_.residuals[t];
    s.before.add(c.moments_before);
    s.after.add(c.moments_after);
    s.delta_f += c.normalised_after - c.normalised_before;
    ++s.windows;
    s.samples_before.insert(s.samples_before.end(), c.samples_before.begin(),
                            c.samples_before.end());
    s.samples_after.insert(s.samples_after.end(), c.samples_after.begin(), c.samples_after.end());
  }
}

bool KeyframeOptimizer::process(const KeyframeRecord& k, MapCorrection* out) {
  builder_.addKeyframe(k);
  ++stats_.keyframes;
  if (!builder_.due()) return false;
  const Window w = builder_.build();
  last_ = solver_.process(w);
  ++stats_.windows;
  stats_.skipped_inputs += static_cast<uint64_t>(last_.skipped);
  stats_.solve_ms.push_back(last_.solve_ms);
  addResidualTotals(last_);
  if (!builder_.apply(w, last_)) {
    ++stats_.discarded;
    stats_.last_why = last_.why;
    return false;
  }
  ++stats_.solved;
  if (solver_.options().adaptive_weights) adaptWeights(last_);
  builder_.correction(out);
  if (!feedback_pose_) {
    // The biases alone: the odometry's world stays its own, and so does the builder's.
    out->landmarks.clear();
    out->T_total = SE3d();
    out->moves_world = false;
    builder_.resetWorldMap();
  }
  return true;
}

}  // namespace trocar
