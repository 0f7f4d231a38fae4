#pragma once
// The figures `trocar calibrate` writes for a person to check its numbers.
#include <string>
#include <vector>

#include "core/calib/time_offset.h"

namespace trocar {

/// One sensor timed against the cameras: its angular speed beside theirs once shifted by the
/// offset found (the paper's Fig. 2), and the cost over the offsets tried.
struct TimeOffsetPanel {
  std::string name;    ///< "imu0", "ir"
  SpeedSeries speeds;  ///< at the offset found
  TimeOffsetResult result;
};

/// One row per sensor: speeds over the first `seconds` (left), cost against offset (right).
/// Throws InputError if the file cannot be written.
void writeTimeOffsetPlot(const std::string& png, const std::vector<TimeOffsetPanel>& panels,
                         double seconds = 10.0);

}  // namespace trocar
