#pragma once
// A stereo laparoscope as Linux sees it: two capture devices, one per eye (paired by
// timestamp within a tolerance; unpaired frames are counted and dropped), or one device whose
// frame holds both eyes side by side, top and bottom, or on alternating lines. wait() returns
// the next pair and holds its buffers; convert() writes each eye's grey image (one pass from
// the mmapped buffers); release() gives the buffers back to the driver. Nothing after open()
// allocates, blocks beyond the timeout given, or throws.
#include <atomic>
#include <cstdint>
#include <memory>
#include <string>

#include "core/types/image.h"
#include "drivers/v4l2/v4l2_device.h"

namespace trocar {

enum class StereoLayout { kTwoDevices, kSideBySide, kTopBottom, kLineInterleaved };
/// "two-devices", "side-by-side", "top-bottom", "line-interleaved".
const char* toString(StereoLayout l);
bool parseStereoLayout(const std::string& s, StereoLayout* l);

struct StereoCaptureConfig {
  StereoLayout layout = StereoLayout::kTwoDevices;
  std::string left, right;  ///< device paths (right: two-devices only)
  PixelFormat format = PixelFormat::kYuyv;
  int width = 1920, height = 1080;  ///< of each device's frame
  double fps = 60;
  int buffers = 4;
  int64_t pair_tolerance_ns = 4'000'000;
  int64_t exposure_ns = 0;  ///< for the mid-exposure stamp (0: unknown)
};

/// The size of one eye's image for a configuration.
int eyeWidth(const StereoCaptureConfig& c);
int eyeHeight(const StereoCaptureConfig& c);

struct CaptureCounters {
  std::atomic<uint64_t> pairs{0};
  std::atomic<uint64_t> unpaired{0};       ///< frames dropped for want of a partner
  std::atomic<uint64_t> sequence_gaps{0};  ///< frames the drivers skipped
  std::atomic<uint64_t> damaged{0};        ///< V4L2_BUF_FLAG_ERROR, empty or undecodable
};

class StereoCapture {
 public:
  StereoCapture(V4l2Sys& sys, const StereoCaptureConfig& config);
  ~StereoCapture();

  /// Opens, configures and starts every device. Throws V4l2Error naming the device; what was
  /// opened is closed again.
  void open();
  void close();
  bool isOpen() const { return dev_[0]->isOpen(); }

  enum class Next { kPair, kTimeout, kFault };
  /// Waits at most timeout_ms for the next stereo pair. kFault: a device failed (fault(),
  /// faultMessage()); close() and open() again.
  Next wait(int timeout_ms);
  /// The held pair's stamp (the left eye's, CLOCK_MONOTONIC) and the left device's sequence.
  int64_t pairTime() const { return held_[0].t_ns; }
  uint32_t pairSequence() const { return held_[0].sequence; }
  /// Writes the held pair into left and right (each eyeWidth x eyeHeight). False for data
  /// that cannot be converted (a short buffer, a corrupt JPEG): counted as damaged.
  bool convert(ImageU8& left, ImageU8& right);
  /// Requeues the held pair's buffers.
  void release();

  V4l2Fault fault() const { return fault_; }
  const char* faultMessage() const { return fault_message_; }
  const CaptureCounters& counters() const { return counters_; }
  const StereoCaptureConfig& config() const { return config_; }
  /// The first device, for what it negotiated.
  const V4l2Device& device(int i) const { return *dev_[i]; }
  bool stampedAtDequeue() const;

 private:
  int devices() const { return config_.layout == StereoLayout::kTwoDevices ? 2 : 1; }
  Next faulted(int device, const char* what, int err);
  void drop(int device);
  void syncCounters();
  bool convertEye(int eye, ImageU8& dst);

  V4l2Sys& sys_;
  StereoCaptureConfig config_;
  std::unique_ptr<V4l2Device> dev_[2];
  V4l2Buffer held_[2];
  bool has_[2] = {false, false};
  std::unique_ptr<MjpegDecoder> jpeg_;
  ImageU8 composite_;  ///< a one-device MJPEG frame, decoded whole before it is split
  V4l2Fault fault_ = V4l2Fault::kNone;
  char fault_message_[256] = "";
  CaptureCounters counters_;
  uint64_t gaps_seen_[2] = {0, 0}, damaged_seen_[2] = {0, 0};
};

}  // namespace trocar
