#pragma once
// What an emulated stereo camera films: a clip of the built-in simulator (played back and
// forth without end, as the live simulator source does) or a recorded sequence (played once,
// then the stream ends), with the exact pose of every frame.
#include <atomic>
#include <cstdint>
#include <memory>
#include <string>
#include <vector>

#include "core/io/calibration.h"
#include "core/sim/clip.h"
#include "core/types/messages.h"

namespace trocar {

class EmulatorFeed {
 public:
  virtual ~EmulatorFeed() = default;
  virtual const SequenceCalibration& calibration() const = 0;
  /// Frame size of each eye, and the rate the frames were taken at.
  int width() const { return calibration().rig.cam0.width; }
  int height() const { return calibration().rig.cam0.height; }
  double rateHz() const { return calibration().camera_rate_hz; }
  /// The feed's frame shown k frame periods after the rig's start, or -1 once it has ended.
  virtual int64_t indexAt(int64_t k) const = 0;
  virtual const StereoFrame& frame(int64_t index) const = 0;
  virtual int64_t frames() const = 0;
  /// The exact T_w_c0 of a frame, when the feed knows it.
  virtual bool truth(int64_t index, SE3d* T_w_c) const = 0;
  virtual std::string describe() const = 0;
};

/// A clip of the simulator, rendered now (seconds at 1080p). Throws InputError.
std::unique_ptr<EmulatorFeed> simulatorFeed(const ClipSpec& spec);
/// A clip rendered already (its sensor samples may have been taken for emulated IMU boards).
std::unique_ptr<EmulatorFeed> simulatorFeed(SimClip clip, const std::string& scenario);
/// A recorded sequence (our EuRoC layout), loaded into memory now: keep it short at 1080p
/// (~75 ms a frame). Throws InputError naming the file, Cancelled once *cancel is set (checked
/// at every frame).
std::unique_ptr<EmulatorFeed> sequenceFeed(const std::string& dir,
                                           const std::atomic<bool>* cancel = nullptr);

}  // namespace trocar
