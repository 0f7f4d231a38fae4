#pragma once
// trocard's wiring (DESIGN.md §6): a source thread fills the frame pool / frame ring and the
// sensor ring; the real-time odometry thread drains them, runs Odometry::track(), publishes the
// pose (shared memory, UDP, the OpenIGTLink server's queue) and, on a keyframe, wakes the
// matcher thread (the keyframe's ORB stereo matching, off the real-time path) and hands the
// keyframe to the low-priority keyframe thread (the optimiser's seam); a low-priority publisher
// thread serves the TCP clients. Rings are the only coupling between threads; nothing on the
// odometry thread allocates, locks or blocks once warmed up (its waits are futex waits for new
// input).
#include <atomic>
#include <memory>
#include <mutex>
#include <string>
#include <thread>
#include <vector>

#include "core/rt/helper.h"
#include "daemon/config.h"
#include "daemon/keyframe_handoff.h"
#include "daemon/latency_histogram.h"
#include "daemon/source.h"

namespace trocar {

class Odometry;
class KeyframeOptimizer;
class PoseShmWriter;
class UdpPublisher;
class IgtlServer;
class IgtlClock;

/// A snapshot of the daemon's counters (any thread).
/// Rejection reasons counted (trocar::kRejectionCount; checked where both are known).
inline constexpr int kDaemonRejections = 9;

struct DaemonStats {
  uint64_t frames_delivered = 0, frames_processed = 0, frames_dropped_ring = 0, frames_no_slot = 0;
  uint64_t sensors_delivered = 0, sensors_dropped = 0;
  uint64_t keyframes_sent = 0, keyframes_dropped = 0, keyframes_received = 0;
  /// The windowed optimisation on the keyframe thread (docs/optimization.md).
  bool optimising = false;
  uint64_t windows = 0, windows_solved = 0, windows_discarded = 0;
  double solve_median_ms = 0, solve_p99_ms = 0, solve_max_ms = 0;
  uint64_t corrections_applied = 0;  ///< by the odometry, between frames
  double largest_correction_mm = 0, largest_correction_deg = 0;
  std::vector<Eigen::Vector3d> gyro_bias;  ///< the last estimate per board, rad/s
  uint64_t optimiser_samples_dropped = 0;  ///< IMU samples the keyframe thread did not get
  uint64_t eyes_on_helper = 0;   ///< right-eye jobs the helper ran
  uint64_t eyes_taken_back = 0;  ///< ... it was late for: the odometry ran them itself
  uint64_t processed_without_imu = 0;  ///< frames the gyro did not reach in time (IMU loss)
  uint64_t status[4] = {0, 0, 0, 0};   ///< by TrackingStatus
  uint64_t shm_published = 0, udp_sent = 0, udp_errors = 0, igtl_published = 0, igtl_queue_full = 0,
           igtl_clients = 0, igtl_refused = 0, igtl_dropped = 0;  ///< refused/dropped: all causes
  uint16_t igtl_port = 0;  ///< the port the OpenIGTLink server listens on (0 when disabled)
  double latency_median_ms = 0, latency_p99_ms = 0, latency_max_ms = 0;
  double step_median_ms = 0, step_p99_ms = 0, step_max_ms = 0;  ///< Odometry::track() alone
  /// Frame stamp -> start of its step: delivery, queueing, waiting for the gyro.
  double before_step_median_ms = 0, before_step_p99_ms = 0;
  /// Frames not tracking, by Rejection (why vision said no).
  uint64_t rejections[kDaemonRejections] = {};
  double rate_hz = 0;  ///< poses per second over the last status interval
  int last_status = 0;
  double seconds = 0;  ///< since start
};

/// Accuracy of the published poses against the source's ground truth (when it has one).
struct DaemonAccuracy {
  size_t poses = 0, tracked = 0;
  double ate_rmse_mm = 0, rot_rmse_deg = 0, max_tracking_err_mm = 0;
  bool aligned_first_pose = false;  ///< vision only: compared after aligning the first pose
};

class Daemon {
 public:
  /// Builds the source (the simulator renders its clip here), the rings and the publishers.
  /// Throws (InputError, std::runtime_error) with a message naming what failed.
  explicit Daemon(const DaemonConfig& config);
  ~Daemon();
  Daemon(const Daemon&) = delete;
  Daemon& operator=(const Daemon&) = delete;

  /// Starts every thread. Warnings (no real-time scheduling) go to spdlog once.
  void start();
  /// Stops the source, lets the odometry drain the rings, stops the rest; idempotent.
  void stop();
  /// A finite source has ended and its samples are processed.
  bool finished() const;
  /// The source is up: it has delivered its first frame, or a live camera reports why it
  /// cannot (systemd's READY=1; STATUS= says what is missing).
  bool streaming() const;
  /// Every thread's heartbeat is younger than max_age_ns.
  bool healthy(int64_t max_age_ns, std::string* stale = nullptr) const;
  DaemonStats stats() const;
  /// One line for systemd's STATUS= and the log.
  std::string statusLine() const;
  /// The summary's OpenIGTLink line ("  igtl clients   accepted ..."), empty when disabled.
  std::string igtlSummary() const;
  DaemonAccuracy accuracy() const;
  /// Writes the published poses (TUM) to path, as path.partial renamed into place; false if
  /// there are none. Throws InputError naming path and why (a failed write or rename),
  /// leaving no .partial behind.
  bool writeTrajectory(const std::string& path) const;
  /// SIGHUP: applies what may change at run time (log level, UDP destinations, the
  /// OpenIGTLink allowlist, the wall-clock offset of OpenIGTLink stamps) and returns the keys
  /// that need a restart. Throws, changing nothing more, if a new destination is invalid.
  std::vector<std::string> reload(const DaemonConfig& fresh);

  Source& source() { return *source_; }
  const Source& source() const { return *source_; }
  /// The variant the odometry runs (V2 when the source has no IMU).
  Variant variant() const { return variant_; }
  /// What the keyframe thread publishes and the odometry applies. One writer: a test may
  /// publish only when the daemon runs no optimiser.
  CorrectionMailbox& corrections() { return corrections_; }

 private:
  struct PoseRecord {
    int64_t t_ns;
    SE3d T_w_c;
    int status;
  };
  void odometryLoop();
  void eyeHelperLoop();
  void drainSensors(SensorRing& ring);  ///< into the odometry, on its thread
  void handOffKeyframe();               ///< the odometry's newest record, on its thread
  void applyCorrection();               ///< the newest solved window, on its thread
  void optimise(const KeyframeRecord& k);  ///< on the keyframe thread
  bool sensorsEmpty() const;
  void keyframeLoop();
  void matcherLoop();
  void publisherLoop();
  void publish(const struct OdometryEstimate& e);
  std::string igtlCounts() const;  ///< igtl_ set

  DaemonConfig config_;
  std::unique_ptr<Source> source_;
  Variant variant_ = Variant::kV4;
  std::unique_ptr<FramePool> pool_;
  std::unique_ptr<FrameRing> frames_;
  std::unique_ptr<SensorRing> sensors_;
  std::vector<std::unique_ptr<SensorRing>> board_rings_;  ///< one per live IMU board
  std::unique_ptr<KeyframeHandoff> handoff_;
  std::unique_ptr<SensorRing> optimiser_sensors_;  ///< the odometry's samples, forwarded
  std::unique_ptr<KeyframeOptimizer> optimiser_;   ///< the keyframe thread's alone
  CorrectionMailbox corrections_;
  Doorbell doorbell_, keyframe_bell_, matcher_bell_;
  std::unique_ptr<Odometry> odometry_;
  std::unique_ptr<PoseShmWriter> shm_;
  std::unique_ptr<UdpPublisher> udp_;             ///< owned; replaced by reload()
  std::atomic<UdpPublisher*> udp_live_{nullptr};  ///< what the odometry thread publishes to
  std::atomic<bool> in_udp_{false};
  std::unique_ptr<IgtlServer> igtl_;
  std::unique_ptr<IgtlClock> clock_;
  std::vector<PoseRecord> poses_;  ///< preallocated: the run's trajectory
  std::atomic<size_t> pose_count_{0};
  LatencyHistogram latency_, step_, before_step_, solve_;
  std::thread odometry_thread_, keyframe_thread_, matcher_thread_, publisher_thread_;
  Helper eye_helper_;  ///< the right eye's LK (threads.eye_helper)
  std::thread eye_helper_thread_;
  std::atomic<bool> stop_{false}, running_{false}, drained_{false};
  std::atomic<int64_t> hb_source_{0}, hb_odometry_{0}, hb_keyframes_{0}, hb_publisher_{0},
      hb_matcher_{0};
  std::atomic<uint64_t> processed_{0}, without_imu_{0}, kf_received_{0}, corrections_applied_{0};
  std::atomic<uint64_t> windows_{0}, windows_solved_{0};
  std::atomic<double> largest_mm_{0}, largest_deg_{0};
  mutable std::mutex bias_mutex_;  ///< the keyframe thread's estimate, for stats()
  std::vector<Eigen::Vector3d> bias_;
  std::atomic<uint64_t> status_count_[4] = {};
  std::atomic<uint64_t> rejection_count_[kDaemonRejections] = {};
  std::atomic<int> last_status_{0};
  int64_t t_start_ = 0;
  mutable std::atomic<int64_t> rate_t_{0};
  mutable std::atomic<uint64_t> rate_n_{0};
  mutable std::atomic<double> rate_hz_{0};
};

}  // namespace trocar
