#pragma once
// Evaluation figures, drawn with OpenCV (no Python needed on the machine that runs eval):
//   trajectory.png  camera centres, estimate vs ground truth, top (x-y) and side (x-z) views
//                   of w in mm at equal scale; the trocar (origin of w) marked or pointed at.
//   errors.png      position error [mm] and rotation error [deg] over time; the components of
//                   ξ = [ω, υ] (metrics.h; the paper's Fig. 4) in deg and mm; the odometry's
//                   status as background bands (initialising grey, degraded yellow, lost red).
#include <string>
#include <vector>

#include "core/eval/metrics.h"
#include "core/eval/trajectory.h"

namespace trocar {

/// Writes `png`; throws InputError if it cannot be written.
void writeTrajectoryPlot(const std::string& png, const Trajectory& gt, const Trajectory& est,
                         const std::string& title);

/// Writes `png` from evaluate()'s per-frame errors; time axis in s from gt's first stamp.
/// `status` may be null (no bands). Throws InputError if it cannot be written.
void writeErrorPlot(const std::string& png, const Trajectory& gt, const EvalResult& r,
                    const std::vector<FrameStatus>* status, const std::string& title);

/// Both figures into `dir` (created if missing) as trajectory.png and errors.png.
void writePlots(const std::string& dir, const Trajectory& gt, const Trajectory& est,
                const EvalResult& r, const std::vector<FrameStatus>* status,
                const std::string& title);

/// Position and rotation error over time of several estimates of the same sequence (the paper's
/// Fig. 4 for variants V1–V4). Throws InputError if it cannot be written.
void writeVariantsPlot(const std::string& png, const Trajectory& gt,
                       const std::vector<std::string>& names, const std::vector<EvalResult>& results,
                       const std::string& title);

}  // namespace trocar
