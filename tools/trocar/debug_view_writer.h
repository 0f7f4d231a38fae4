#pragma once
// Writes the debug view (core/eval/debug_view.h) of every frame a replay hands it: PNG frames
// into an empty directory, or a video (.mp4 through OpenCV's FFmpeg backend, .avi as MJPEG).
// With a second trajectory (trocar view --est) each frame shows how far it is from the replay.
#include <memory>
#include <string>

#include "core/eval/trajectory.h"
#include "core/io/calibration.h"
#include "core/odometry/frame_inspection.h"

namespace trocar::cli {

struct DebugViewRange {
  double from_s = 0;    ///< seconds after the first frame
  double to_s = 1e300;  ///< ... the last one drawn
  int width = 1920;
};

class DebugViewWriter : public FrameSink {
 public:
  /// Throws InputError naming `out` when it cannot be written (a directory that is not empty,
  /// an extension that is neither .mp4 nor .avi on a file).
  DebugViewWriter(const SequenceCalibration& calib, const std::string& out,
                  const DebugViewRange& range, const Trajectory* other = nullptr);
  ~DebugViewWriter() override;
  void frame(const StereoFrame& f, const FrameInspection& in) override;
  /// Closes the video (moved into place); the frames written.
  int finish();
  /// With a second trajectory: its largest distance from the replay's poses at the same
  /// stamps (mm, deg), the stamp where the translation's was, and the frames compared.
  double otherMaxMm() const;
  double otherMaxDeg() const;
  int64_t otherMaxAtNs() const;
  int otherCompared() const;

 private:
  struct Impl;
  std::unique_ptr<Impl> impl_;
};

}  // namespace trocar::cli
