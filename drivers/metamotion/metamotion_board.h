#pragma once
// One MetaMotion board as a live input. Two layers, as every stage here:
//  - MetaMotionSession: the protocol over one link, synchronous and thread-free. setUp() takes
//    a fresh link to streaming (module discovery, the tear-down of what an earlier connection
//    left, the 7.5 ms connection interval, the sensors' rates and ranges, start); process()
//    turns one notification into samples with regular stamps (StampDejitter per sensor).
//  - MetaMotionBoard: the thin thread around it: connect through a LinkFactory, set up, stream,
//    and on any fault (the board's battery, the radio, the person) one log line, back-off,
//    reconnect, reconfigure, stream again. health() and the counters say which board is
//    missing and for how long.
// Samples leave as ImuSample (gyro with the latest accelerometer sample: the two sensors stream
// separately at the same rate, a notification apart) and MagSample, stamped with
// CLOCK_MONOTONIC de-jittered; the calibration's time_offset_ns takes the link's least latency.
#include <atomic>
#include <cstdint>
#include <functional>
#include <memory>
#include <mutex>
#include <string>
#include <thread>

#include "core/types/messages.h"
#include "drivers/metamotion/metawear_codec.h"
#include "drivers/metamotion/metawear_link.h"
#include "drivers/metamotion/stamp_dejitter.h"

namespace trocar {

struct MetaMotionBoardConfig {
  std::string name = "imu0";  ///< for the log, the status and the summary
  int imu = 0;                ///< index of the board in the calibration
  MwStreamConfig stream;
  double connection_interval_ms = 7.5;
  int reply_timeout_ms = 2'000;     ///< discovery replies
  int stall_timeout_ms = 1'000;     ///< streaming, no notification this long: the link is lost
  int reconnect_min_ms = 250;       ///< back-off after a fault, doubling ...
  int reconnect_max_ms = 2'000;     ///< ... up to this
};

/// Where samples go (the daemon: the board's sensor ring). Called on the board's thread.
class BoardSampleSink {
 public:
  virtual ~BoardSampleSink() = default;
  /// arrival_ns: when the notification carrying the sample arrived (s.t_ns is de-jittered).
  virtual void imu(const ImuSample& s, int64_t arrival_ns) = 0;
  virtual void mag(const MagSample& s, int64_t arrival_ns) = 0;
  /// A notification's samples are all in (up to three): wake the consumer once for them.
  virtual void flush() {}
};

struct BoardIdentity {
  std::string model_number, model, firmware, hardware, serial;
  AccelChip accel = AccelChip::kNone;
  GyroChip gyro = GyroChip::kNone;
  bool mag = false;
};

struct SessionCounters {
  uint64_t notifications = 0, imu = 0, accel = 0, mag = 0, lost = 0, unknown = 0, malformed = 0;
  uint64_t gyro_before_accel = 0;  ///< gyro samples before the first accelerometer's (not sent)
};

class MetaMotionSession {
 public:
  explicit MetaMotionSession(const MetaMotionBoardConfig& config);

  /// Fresh link to streaming. Throws LinkError (kTimeout: no discovery reply; kProtocol: the
  /// board lacks a sensor or refuses the configuration, naming it).
  BoardIdentity setUp(MetaWearLink& link);
  /// One notification: samples to the sink (none for replies, unknown or malformed packets).
  void process(const LinkPacket& p, BoardSampleSink& sink);
  /// Stops the sensors (best effort; a lost link is not an error here).
  void stop(MetaWearLink& link) noexcept;

  const SessionCounters& counters() const { return counters_; }
  const MetaWearCodec& codec() const { return codec_; }

 private:
  void discover(MetaWearLink& link);
  void send(MetaWearLink& link, const std::vector<MwPacket>& packets);
  void emitGyro(const MwSamples& s, int64_t arrival, BoardSampleSink& sink);
  void emitAccel(const MwSamples& s, int64_t arrival);
  void emitMag(const MwSamples& s, int64_t arrival, BoardSampleSink& sink);

  MetaMotionBoardConfig config_;
  MetaWearCodec codec_;
  StampDejitter gyro_dj_, accel_dj_, mag_dj_;
  Eigen::Vector3d accel_latest_ = Eigen::Vector3d::Zero();
  bool have_accel_ = false;
  SessionCounters counters_;
};

using LinkFactory = std::function<std::unique_ptr<MetaWearLink>()>;

struct BoardCounters {
  std::atomic<uint64_t> attempts{0}, connects{0}, faults{0};
  std::atomic<uint64_t> imu{0}, mag{0}, lost{0}, malformed{0}, unknown{0};
  std::atomic<int64_t> down_ns{0};       ///< total time without streaming, after the first stream
  std::atomic<int64_t> last_sample_ns{0};
  std::atomic<int64_t> reconnect_ms{0};  ///< the latest fault to streaming again
};

class MetaMotionBoard {
 public:
  MetaMotionBoard(const MetaMotionBoardConfig& config, LinkFactory connect);
  ~MetaMotionBoard();
  /// Starts the board's thread (normal scheduling: a late IMU sample costs latency, not
  /// correctness, and BlueZ's side is not real-time anyway).
  void start(BoardSampleSink* sink);
  void stop();
  /// Cuts a reconnect back-off short (the board was just plugged in); any thread.
  void wake() { wake_.store(true, std::memory_order_relaxed); }

  const MetaMotionBoardConfig& config() const { return config_; }
  const BoardCounters& counters() const { return counters_; }
  bool streaming() const { return streaming_.load(std::memory_order_relaxed); }
  /// "imu0 (BLE C8:..): disconnected, 3.2 s" while missing; "" while streaming.
  std::string health() const;
  /// One line for trocard's summary.
  std::string summary() const;
  BoardIdentity identity() const;

 private:
  void run();
  bool streamOnce();  ///< one connection, until a fault or stop(); false when none was made
  void fault(const std::string& what);
  SessionCounters totals() const;
  void publish(const SessionCounters& base, const SessionCounters& session);

  MetaMotionBoardConfig config_;
  LinkFactory connect_;
  BoardSampleSink* sink_ = nullptr;
  std::thread thread_;
  std::atomic<bool> stop_{false}, streaming_{false}, wake_{false};
  BoardCounters counters_;
  mutable std::mutex mu_;  // the strings below, written at transitions only
  std::string fault_, link_name_;
  int64_t fault_since_ns_ = 0;
  BoardIdentity identity_;
  bool ever_streamed_ = false;
};

}  // namespace trocar
