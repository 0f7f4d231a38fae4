#include "core/optimization/keyframe_optimizer.h"

namespace trocar {

KeyframeOptimizer::KeyframeOptimizer(const SequenceCalibration& calib,
                                     const KeyframeOptimizerOptions& o)
    : builder_(calib, o.window), solver_(calib.rig, calib.constraint, o.solver) {}

bool KeyframeOptimizer::process(const KeyframeRecord& k, MapCorrection* out) {
  builder_.addKeyframe(k);
  ++stats_.keyframes;
  if (!builder_.due()) return false;
  const Window w = builder_.build();
  last_ = solver_.process(w);
  ++stats_.windows;
  stats_.skipped_inputs += static_cast<uint64_t>(last_.skipped);
  stats_.solve_ms.push_back(last_.solve_ms);
  if (!builder_.apply(w, last_)) {
    ++stats_.discarded;
    stats_.last_why = last_.why;
    return false;
  }
  ++stats_.solved;
  builder_.correction(out);
  return true;
}

}  // namespace trocar
