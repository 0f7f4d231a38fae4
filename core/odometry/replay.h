#pragma once
// Runs the odometry over a recorded or simulated sequence (EuRoC layout) as fast as it can,
// feeding sensors in stamp order; a frame is processed once the late-stamped IMU data up to
// its time has arrived. Writes the TUM trajectory and `<stem>.status.csv` beside it.
#include <map>
#include <string>
#include <vector>

#include "core/odometry/odometry.h"
#include "core/optimization/keyframe_optimizer.h"

namespace trocar {

struct ReplaySummary {
  int64_t frames = 0;
  std::map<std::string, int> status_counts;
  double median_ms = 0, p99_ms = 0;  ///< process() per frame
  std::string tum_path, status_path;
  /// With the windowed optimisation (--variant full): what it did.
  bool optimised = false;
  KeyframeOptimizerStats windows;
  double largest_correction_mm = 0, largest_correction_deg = 0;
  std::vector<Eigen::Vector3d> gyro_bias;  ///< the last estimate per board, rad/s
  WindowOptions solver;  ///< what the next window would be solved with (adaptive: its Vars)
  std::array<double, kResidualTypeCount> variance{};  ///< robust, at the last solution
};

/// Which of a sequence's streams a replay feeds the odometry: all of them, or what a live rig
/// sees (trocard's live source has no IR tracker; without IMU boards it has frames alone).
enum class ReplayStreams : uint8_t { kAll, kWithoutIr, kFramesOnly };

/// `tum_path` ".tum" → status beside it as ".status.csv". Both are written as *.partial and
/// renamed when complete; a failed replay removes them. Throws InputError on bad input (a
/// sequence without frames included) and when the outputs cannot be written.
/// With options.optimise, the windowed optimisation runs inline after every keyframe and its
/// corrections are applied before the next frame: deterministic, same input same output.
/// The images are decoded ahead on `decode_threads` workers (core/io/frame_decoder.h; 0: on
/// the tracker's thread), which changes the wall time and nothing else. Two suit a 2-core
/// machine: a 1080p pair is ~35 ms of their CPU against the tracker's ~7 ms.
/// `rig`, when given, is the calibration the odometry runs with instead of the sequence's own
/// (a rig calibrated apart from the recording); with IMU streams it must have as many boards.
/// `sink`, when given, receives every frame with the odometry's inspection of it (the debug
/// view), after its estimate and before the next frame; the estimates are the same without.
ReplaySummary replaySequence(const std::string& sequence_dir, const OdometryOptions& options,
                             const std::string& tum_path,
                             ReplayStreams streams = ReplayStreams::kAll, int decode_threads = 2,
                             const SequenceCalibration* rig = nullptr, FrameSink* sink = nullptr);

}  // namespace trocar
