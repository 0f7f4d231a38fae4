#pragma once
// The built-in live source: the synthetic laparoscopy, delivered as a camera and two IMU boards
// would deliver it. Rendering and PNG coding cannot keep up with 1080p60 on two cores (and are
// not the daemon's cost in the operating room), so a clip is rendered once at start and held in
// memory; it is played forwards, then backwards, and so on: the motion stays continuous (no
// jump at a loop) and every sample stays consistent with the frames — on a backward pass the
// gyro's rates change sign, the specific force and the field do not. Stamps are CLOCK_MONOTONIC
// at delivery (plus each sensor's calibrated time offset), so latency is measured from them.
#include <atomic>
#include <memory>
#include <thread>
#include <vector>

#include "daemon/config.h"
#include "daemon/source.h"

namespace trocar {

class Simulator;

/// Set by trocard when it is asked to stop while it starts: a clip being rendered for a source
/// (this one's, or the V4L2 emulator's in LiveSource), a sequence being loaded into the
/// emulator and a replay's ground truth being read are abandoned at their next frame or row
/// (Cancelled, core/util/error.h). Process-wide because the sources are built inside Daemon's
/// constructor, which takes only the configuration.
std::atomic<bool>& startupStopRequested();

class SimulatorSource : public Source {
 public:
  /// Renders the clip (seconds at 1080p). Throws InputError for a bad scenario.
  explicit SimulatorSource(const SimulatorSourceConfig& config);
  ~SimulatorSource() override;

  const SequenceCalibration& calibration() const override { return calib_; }
  bool hasIr() const override { return true; }
  int width() const override { return width_; }
  int height() const override { return height_; }
  void start(const SourceSinks& sinks) override;
  void stop() override;
  bool finished() const override { return false; }
  bool groundTruth(int64_t t_ns, SE3d* T_w_c) const override;
  bool live() const override { return true; }
  std::string describe() const override;

  /// Test hooks (the faults the daemon must survive): frames stop arriving / sensor samples
  /// stop arriving while set.
  void setCameraStalled(bool yes) { camera_stalled_ = yes; }
  void setImuLost(bool yes) { imu_lost_ = yes; }

 private:
  struct Event {
    int64_t tau = 0;  ///< true time in the clip
    SensorMsg msg;
    int64_t offset_ns = 0;  ///< stamp - true time
  };
  void run(SourceSinks sinks);
  /// Clip time of output time t (ping-pong).
  int64_t clipTime(int64_t t_ns) const;
  void deliverFrame(const SourceSinks& s, int clip_index, int64_t t_ns, uint64_t seq);

  SimulatorSourceConfig config_;
  std::unique_ptr<Simulator> sim_;
  SequenceCalibration calib_;
  int width_ = 0, height_ = 0;
  std::vector<StereoFrame> clip_;
  std::vector<int64_t> clip_tau_;
  std::vector<Event> events_;
  int64_t tau0_ = 0, period_ = 1;  ///< clip start (true time) and length D
  int64_t t0_ = 0;                 ///< output time of the clip's start
  std::thread thread_;
  std::atomic<bool> stop_{false}, camera_stalled_{false}, imu_lost_{false};
};

}  // namespace trocar
