#pragma once
// What `trocar replay` and `trocar view` both read from their command line: the variant, the
// odometry options, the streams fed and the rig calibration.
#include <memory>

#include "core/odometry/replay.h"
#include "tools/trocar/args.h"

namespace trocar::cli {

struct ReplayRequest {
  OdometryOptions options;
  ReplayStreams streams = ReplayStreams::kAll;
  std::unique_ptr<SequenceCalibration> rig;  ///< --calibration, else the sequence's own
  /// "V1".."V4", "full" or "full-adaptive".
  std::string name() const;
};

/// --variant, --config, --calibration, --frames-only, --no-ir (InputError on bad values).
ReplayRequest replayRequest(const Args& a);

/// The usage lines of those options.
extern const char* const kReplayOptionsUsage;

}  // namespace trocar::cli
