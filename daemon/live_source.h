#pragma once
// The laparoscope's live video as a source: a StereoCapture (drivers/v4l2) on the source
// thread fills the frame pool straight from the mmapped buffers (one conversion to grey, no
// further copy). A device that is missing, unplugged, busy, stalled or offers the wrong format
// is one log line and a fault in health() and the summary; everything is closed and reopened
// with back-off (at most once per reopen_interval_ms) while the daemon stays up. Devices named
// "emulator:..." are served by the in-process V4L2 emulator filming source.simulator's world
// (or a recorded sequence), which also gives the summary its ground truth.
// The MetaMotion boards (source.live.imus, LiveImus) stream beside the camera, each on its own
// thread into its own ring; without them the odometry runs vision only.
#include <atomic>
#include <memory>
#include <mutex>
#include <string>
#include <thread>

#include "daemon/config.h"
#include "daemon/live_imus.h"
#include "daemon/source.h"
#include "drivers/v4l2/stereo_capture.h"

namespace trocar {

class V4l2Emulator;
class LiveImus;

struct CameraCounters {
  std::atomic<uint64_t> attempts{0}, opens{0}, faults{0}, stalls{0};
  std::atomic<int64_t> down_ns{0};  ///< total time without a streaming camera (after the first)
};

class LiveSource : public Source {
 public:
  /// Reads the calibration, builds the emulator (rendering its clip) when the devices are
  /// emulated. Throws InputError. Opening the devices happens on the source thread.
  explicit LiveSource(const LiveSourceConfig& config, const SimulatorSourceConfig& world);
  ~LiveSource() override;

  const SequenceCalibration& calibration() const override { return calib_; }
  bool hasIr() const override { return false; }
  bool hasImu() const override { return !config_.imus.empty(); }
  int boards() const override { return static_cast<int>(config_.imus.size()); }
  int width() const override { return eyeWidth(config_.camera.capture); }
  int height() const override { return eyeHeight(config_.camera.capture); }
  void start(const SourceSinks& sinks) override;
  void stop() override;
  bool finished() const override { return false; }
  bool groundTruth(int64_t t_ns, SE3d* T_w_c) const override;
  bool live() const override { return true; }
  std::string describe() const override;
  std::string health() const override;
  std::string summary() const override;
  bool up() const override { return camera_.attempts.load() > 0; }

  /// The emulator behind "emulator:..." devices (null for real ones): tests inject faults.
  V4l2Emulator* emulator() { return emulator_.get(); }
  LiveImus* imus() { return imus_.get(); }
  const CaptureCounters& captureCounters() const { return capture_->counters(); }
  const CameraCounters& cameraCounters() const { return camera_; }

 private:
  void run(SourceSinks sinks);
  bool tryOpen(int64_t now);
  void fault(V4l2Fault f, const std::string& what, int64_t now);
  void recovered(int64_t now);
  void deliver(const SourceSinks& s, uint64_t* seq);

  LiveSourceConfig config_;
  SequenceCalibration calib_;
  std::unique_ptr<V4l2Emulator> emulator_;
  std::unique_ptr<StereoCapture> capture_;
  std::unique_ptr<LiveImus> imus_;
  std::thread thread_;
  std::atomic<bool> stop_{false};
  CameraCounters camera_;
  // Written on the source thread at fault transitions only (not per frame).
  mutable std::mutex health_mu_;
  std::string fault_message_;  ///< "" while streaming
  V4l2Fault fault_kind_ = V4l2Fault::kNone;
  int64_t fault_since_ns_ = 0;
  bool ever_streamed_ = false, warned_stamps_ = false;
  bool pending_fault_ = true;  ///< source thread: no pair since start or the last fault
  bool stall_fault_ = false;   ///< source thread: that fault is a stall
};

}  // namespace trocar
