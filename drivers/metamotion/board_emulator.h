#pragma once
// A MetaWear board as seen from the host, without a radio: it answers the protocol as a
// MetaMotion R/RL (BMI160 + BMM150) or S (BMI270 + BMM150) does — module discovery, tear-down,
// connection parameters, sensor configuration, subscription, start/stop — and, once started,
// streams a feed's IMU samples at the configured rates, encoded at the configured ranges and
// packed three to a notification where the host asked for packed data. Delivery follows BLE:
// notifications leave at connection events (every interval, with jitter), with occasional
// stalls after which the queue drains in a burst; a full queue loses the oldest notifications
// (counted) as a board's does. The BlueZ look-alike (tests/lookalike), the USB pty look-alike
// and the in-process emulated link all host this one model. No I/O, no threads: callers give
// it the time.
#include <cstdint>
#include <deque>
#include <memory>
#include <random>
#include <string>
#include <vector>

#include "drivers/metamotion/metawear_codec.h"

namespace trocar {

/// One true sample of the world the board is in, at its true time (ns, the host's clock).
struct BoardFeedSample {
  enum class Kind : uint8_t { kImu, kMag };
  Kind kind = Kind::kImu;
  int64_t t_ns = 0;
  double gyro[3] = {0, 0, 0};   ///< rad/s (what the chip measures, bias included)
  double accel[3] = {0, 0, 0};  ///< m/s², specific force
  double mag[3] = {0, 0, 0};    ///< µT
};

/// The world's samples for one board. Called with increasing, adjacent intervals.
class BoardFeed {
 public:
  virtual ~BoardFeed() = default;
  /// Appends the samples with t0_ns <= t_ns < t1_ns, oldest first.
  virtual void between(int64_t t0_ns, int64_t t1_ns, std::vector<BoardFeedSample>* out) = 0;
};

struct EmulatedBoardSpec {
  std::string model_number = "5";  ///< "5" MetaMotion R/RL (BMI160), "8" MetaMotion S (BMI270)
  std::string firmware = "1.7.3";
  std::string mac = "C8:4B:00:00:00:01";
  std::string name = "MetaWear";
  uint8_t settings_rev = 2;  ///< < 1: connection parameters cannot be set
  bool has_mag = true;
};

/// How notifications reach the host.
struct DeliverySpec {
  int64_t interval_ns = 7'500'000;  ///< connection interval; 0: immediately (USB)
  int64_t jitter_ns = 1'000'000;    ///< each connection event's delivery, uniform in [0, jitter]
  int max_per_event = 6;            ///< notifications per connection event
  double stall_per_s = 0.0;         ///< mean rate of stalls (Poisson)
  int64_t stall_min_ns = 50'000'000, stall_max_ns = 100'000'000;
  size_t queue_capacity = 64;       ///< notifications the board holds; full: the oldest is lost
  uint64_t seed = 1;
};

struct BoardEmulatorCounters {
  uint64_t commands = 0, bad_commands = 0, notifications = 0, lost = 0, stalls = 0;
  uint64_t samples_encoded = 0;
  uint64_t lost_samples = 0;  ///< the samples in the lost notifications (3 packed, else 1)
};

/// What a transport look-alike (BlueZ on D-Bus, a pty, the in-process link) hosts: a board it
/// hands commands to and takes notifications from, on the caller's clock. Thread-compatible:
/// the host serialises calls.
class EmulatedPeripheral {
 public:
  virtual ~EmulatedPeripheral() = default;
  virtual void command(const uint8_t* data, size_t size, int64_t now_ns) = 0;
  virtual void advance(int64_t now_ns, std::vector<MwPacket>* out) = 0;
  virtual int64_t nextEventNs() const = 0;
  virtual void disconnect() = 0;
  /// Device Information (BLE 0x180A) / the USB "?\n" identity.
  virtual std::string modelNumber() const = 0;
  virtual std::string firmware() const = 0;
  virtual std::string mac() const = 0;
  virtual std::string name() const = 0;
};

class MetaWearBoardEmulator final : public EmulatedPeripheral {
 public:
  MetaWearBoardEmulator(EmulatedBoardSpec spec, std::shared_ptr<BoardFeed> feed,
                        DeliverySpec delivery = {});
  ~MetaWearBoardEmulator() override;
  /// Not copyable or movable: the model refers back to its counters (hold it by pointer).
  MetaWearBoardEmulator(const MetaWearBoardEmulator&) = delete;
  MetaWearBoardEmulator& operator=(const MetaWearBoardEmulator&) = delete;

  /// A command packet from the host, at now_ns. Replies (discovery, reads) are queued for the
  /// next connection event.
  void command(const uint8_t* data, size_t size, int64_t now_ns) override;
  /// Advances the board to now_ns: samples up to now are encoded and queued, connection events
  /// up to now deliver; the notifications due leave through *out (appended).
  void advance(int64_t now_ns, std::vector<MwPacket>* out) override;
  /// When the next notification can leave (for a caller's sleep); INT64_MAX when idle.
  int64_t nextEventNs() const override;

  /// Faults a test injects: stall delivery for ns from now; queue n packets of garbage.
  void stall(int64_t now_ns, int64_t ns);
  void injectGarbage(int n);
  /// Forget the connection: what a board does on disconnect (streams keep running on the
  /// board; the host must tear them down after reconnecting).
  void disconnect() override;
  std::string modelNumber() const override { return spec_.model_number; }
  std::string firmware() const override { return spec_.firmware; }
  std::string mac() const override { return spec_.mac; }
  std::string name() const override { return spec_.name; }

  bool streaming() const;
  const EmulatedBoardSpec& spec() const { return spec_; }
  const BoardEmulatorCounters& counters() const { return counters_; }
  /// The true time of every sample encoded so far is its feed time; tests read what was sent.
  const std::vector<BoardFeedSample>& sent() const { return sent_; }
  void keepSent(bool yes) { keep_sent_ = yes; }

 private:
  struct Impl;
  std::unique_ptr<Impl> impl_;
  EmulatedBoardSpec spec_;
  BoardEmulatorCounters counters_;
  std::vector<BoardFeedSample> sent_;
  bool keep_sent_ = false;
};

}  // namespace trocar
