#pragma once
// Where the daemon's inputs come from. Every source — the live simulator and recorded sequences
// now; V4L2 grabbers, MetaMotion boards over BLE or USB with the drivers — delivers into the
// same sinks: stereo frames through a preallocated pool and a ready ring, IMU / magnetometer /
// IR samples through a sensor ring. Each ring has exactly one producing thread (the source's)
// and one consumer (the odometry thread).
#include <linux/futex.h>
#include <sys/syscall.h>
#include <time.h>
#include <unistd.h>

#include <array>
#include <atomic>
#include <cstdint>
#include <functional>
#include <memory>
#include <string>
#include <thread>

#include "core/io/calibration.h"
#include "core/rt/frame_pool.h"
#include "core/rt/spsc_ring.h"
#include "core/types/messages.h"

namespace trocar {

/// One non-image sample, in the sensor ring.
struct SensorMsg {
  enum class Kind : uint8_t { kImu, kMag, kIr };
  Kind kind = Kind::kImu;
  ImuSample imu;
  MagSample mag;
  PoseStamped ir;
};

using FrameRing = SpscRing<FramePool::Index, Overflow::kDropOldest>;
using SensorRing = SpscRing<SensorMsg, Overflow::kDropNewest>;

/// Wakes a consumer thread when a producer has pushed: a futex on a counter, so the waiter
/// sleeps in the kernel rather than polling, and never misses a ring between its last look at
/// the rings and its wait (it waits only while the counter still holds the value it read).
class Doorbell {
 public:
  void ring() {
    seq_.fetch_add(1, std::memory_order_release);
    syscall(SYS_futex, word(), FUTEX_WAKE_PRIVATE, 1, nullptr, nullptr, 0);
  }
  uint32_t value() const { return seq_.load(std::memory_order_acquire); }
  /// Returns once value() != seen, or after timeout_ns (spurious returns are allowed).
  void wait(uint32_t seen, int64_t timeout_ns) const {
    const timespec ts{static_cast<time_t>(timeout_ns / 1'000'000'000),
                      static_cast<long>(timeout_ns % 1'000'000'000)};
    syscall(SYS_futex, word(), FUTEX_WAIT_PRIVATE, seen, &ts, nullptr, 0);
  }

 private:
  uint32_t* word() const {
    return reinterpret_cast<uint32_t*>(const_cast<std::atomic<uint32_t>*>(&seq_));
  }
  static_assert(sizeof(std::atomic<uint32_t>) == sizeof(uint32_t));
  std::atomic<uint32_t> seq_{0};
};

/// IMU boards with a producer thread (and so a sensor ring) of their own, at most.
constexpr int kMaxBoards = 4;

struct SourceSinks {
  FramePool* pool = nullptr;
  FrameRing* frames = nullptr;
  SensorRing* sensors = nullptr;
  /// One ring per board of boards(), each filled by that board's thread.
  std::array<SensorRing*, kMaxBoards> boards{};
  Doorbell* doorbell = nullptr;
  std::atomic<int64_t>* heartbeat_ns = nullptr;  ///< the source thread's, CLOCK_MONOTONIC
  /// SCHED_FIFO priority for the source's thread (capture is on the real-time path: a late
  /// delivery is latency); 0: normal scheduling.
  int priority = 0;
};

/// Counters of a source, readable from any thread.
struct SourceCounters {
  std::atomic<uint64_t> frames{0}, frames_no_slot{0}, sensors{0}, sensors_dropped{0};
};

class Source {
 public:
  virtual ~Source() = default;
  virtual const SequenceCalibration& calibration() const = 0;
  /// An IR tracker's poses are part of the stream (they initialise V1-V3, and V4 when present).
  virtual bool hasIr() const = 0;
  /// IMU samples are part of the stream (false: vision only).
  virtual bool hasImu() const { return true; }
  /// IMU boards that deliver on threads of their own, each into SourceSinks::boards[i] (live
  /// MetaMotion boards); the others deliver into SourceSinks::sensors.
  virtual int boards() const { return 0; }
  /// Frame size, for the pool.
  virtual int width() const = 0;
  virtual int height() const = 0;
  /// Starts the source's thread, delivering into `sinks` until stop() or the end of a finite
  /// recording (then finished()).
  virtual void start(const SourceSinks& sinks) = 0;
  virtual void stop() = 0;
  virtual bool finished() const = 0;
  /// The exact T_w_c at frame time t_ns, when the source knows it (the simulator).
  virtual bool groundTruth(int64_t t_ns, SE3d* T_w_c) const = 0;
  /// Live sources stamp with CLOCK_MONOTONIC now; recordings keep their own clock.
  virtual bool live() const = 0;
  virtual std::string describe() const = 0;
  /// What is missing right now ("camera: /dev/video0: no such device, 3.2 s"), "" when every
  /// input delivers. Any thread; for STATUS= and the log.
  virtual std::string health() const { return {}; }
  /// The source runs: it has delivered a frame, or (a live camera) tried to open its devices
  /// and reports in health() why it cannot (systemd's READY=1: trocard is up, STATUS= says
  /// what is missing).
  virtual bool up() const { return counters_.frames.load() > 0; }
  /// Lines for trocard's summary ("  camera   ..."), each ending in a newline.
  virtual std::string summary() const { return {}; }
  const SourceCounters& counters() const { return counters_; }

 protected:
  SourceCounters counters_;
};

/// Starts a source's thread: SCHED_FIFO at sinks.priority when permitted (capture is on the
/// real-time path; the odometry thread's warning already says when it is not), then `run`.
std::thread startSourceThread(const SourceSinks& sinks,
                              std::function<void(const SourceSinks&)> run);

struct SourceConfig;
/// The configured source: the live simulator, a recorded sequence or the live V4L2 rig.
/// Throws InputError (a bad scenario or sequence, a calibration that does not fit).
std::unique_ptr<Source> makeSource(const SourceConfig& config);

}  // namespace trocar
