#pragma once
// Writes a simulated sequence to disk in the EuRoC layout (core/io/euroc.h) and summarises it.
#include <atomic>
#include <cstdint>
#include <string>

#include "core/io/calibration.h"
#include "core/sim/scenario.h"

namespace trocar {

class Simulator;
class Progress;

/// The truth the simulator built, as a sequence calibration.
SequenceCalibration calibrationOf(const Simulator& sim);

struct SimulationSummary {
  int64_t frames = 0, imu_samples = 0, mag_samples = 0, ir_poses = 0;
  double duration_s = 0;
  double max_rot_speed_dps = 0, median_rot_speed_dps = 0;
  double min_insertion_m = 1e9, max_insertion_m = 0;
  double min_tissue_m = 1e9, median_tissue_m = 0, max_tissue_m = 0;
  int64_t occluded_frames = 0, smoky_frames = 0;
  double render_ms_per_pair = 0, wall_s = 0;
  uint64_t bytes = 0;
};

/// Simulates `scenario` into `out_dir` (built in out_dir.partial, renamed when complete).
/// `stop`, when set, aborts cleanly (nothing left that looks complete). Throws InputError.
SimulationSummary simulateToEuroc(const Scenario& scenario, const std::string& out_dir,
                                  bool overwrite, Progress* progress = nullptr,
                                  const std::atomic<bool>* stop = nullptr);

}  // namespace trocar
