#pragma once
// A short clip of the synthetic laparoscopy, rendered once and held in memory: what the live
// simulator source and the V4L2 emulator play back and forth (rendering 1080p stereo cannot
// keep up with 60 Hz on two cores, and is not the daemon's cost in the operating room).
#include <atomic>
#include <cstdint>
#include <memory>
#include <stdexcept>
#include <string>
#include <vector>

#include "core/io/calibration.h"
#include "core/types/messages.h"
#include "core/util/error.h"

namespace trocar {

class Simulator;

struct ClipSpec {
  std::string scenario = "sweep";  ///< built-in name or a scenario YAML file
  std::vector<std::string> overrides;
  int width = 1920, height = 1080;
  uint64_t seed = 1;
  double seconds = 4.0;
  /// Set (by another thread, e.g. a stop request): the render is abandoned at its next frame.
  const std::atomic<bool>* cancel = nullptr;
};

/// Thrown by renderClip when its spec's `cancel` was set.
class ClipCancelled : public Cancelled {
 public:
  ClipCancelled() : Cancelled("the clip's render abandoned") {}
};

struct SimClip {
  SimClip();
  ~SimClip();
  SimClip(SimClip&&) noexcept;
  SimClip& operator=(SimClip&&) noexcept;

  std::unique_ptr<Simulator> sim;  ///< the world (for its sensor events and ground truth)
  SequenceCalibration calib;
  std::vector<StereoFrame> frames;
  std::vector<int64_t> tau;  ///< true time of each frame
};

/// Renders the clip (at least 2 frames; 1080p takes ~0.1 s a frame on one core). Throws
/// InputError for a bad scenario, ClipCancelled when `spec.cancel` is set.
SimClip renderClip(const ClipSpec& spec);

/// Index of the clip frame shown k frame periods after the start when played forwards, then
/// backwards, and so on (n frames: period 2(n-1); the reversal frames are not repeated).
inline int64_t pingPongIndex(int64_t k, int64_t n) {
  if (n < 2) return 0;
  const int64_t j = k % (2 * (n - 1));
  return j < n ? j : 2 * (n - 1) - j;
}

}  // namespace trocar
