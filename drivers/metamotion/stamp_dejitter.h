#pragma once
// Regular, monotonic stamps for samples that carry no device time. A MetaWear board streams at
// a fixed rate but the host sees each notification when the radio delivers it: in bursts at
// connection events (7.5 ms apart), the three samples of a packed notification together, and
// after a stall of the link (50-100 ms) all at once. Arrival = true time + latency, latency
// >= some minimum, so the lower envelope of (sample index, arrival) is the board's sample clock
// shifted by that minimum: sample k is stamped o + k·T, where o is the envelope's offset and T
// the board's period, both estimated over a sliding window (the board's oscillator is off its
// nominal rate by up to a few per cent). The minimum latency stays in the stamps as a constant;
// it is part of the board's calibrated time offset (ImuCalibration::time_offset_ns).
//
// Lost samples (a board queue that overflowed during a stall) shift every later arrival by a
// whole number of periods. Counted, and the index moved on, at the first packet after the
// stall's backlog that arrives at normal spacing yet sits above the envelope by more than the
// link's latency spread; and, for a loss without a stall, once every arrival of the last
// loss_window_ns sits that high. Stamps given
// inside that window are early by the gap; that window is the price of not delaying the gyro.
// Arrivals far below the envelope (the board restarted its stream) re-lock at once.
// No allocation, no exceptions: it runs on the board's receive thread for every notification.
#include <array>
#include <cstddef>
#include <cstdint>

namespace trocar {

struct DejitterOptions {
  double rate_hz = 200.0;               ///< the configured rate
  int64_t window_ns = 5'000'000'000;    ///< envelope window: several beats of the board's clock against the radio's
  int64_t loss_window_ns = 500'000'000; ///< arrivals all this long above the envelope: a loss
  /// How far above the envelope arrivals may sit without a loss (BLE: a connection interval
  /// plus its jitter; the packed samples' own spacing is in the index already).
  double latency_spread_ns = 10'000'000;
  double max_rate_error = 0.05;         ///< |T / T_nominal - 1| is clamped to this
};

struct DejitterCounters {
  uint64_t samples = 0, lost = 0, gaps = 0, relocks = 0;
};

class StampDejitter {
 public:
  explicit StampDejitter(const DejitterOptions& options = {});

  /// `n` samples (oldest first) that arrived together at arrival_ns: writes their stamps to
  /// out[0..n). Returns how many samples were found lost before them (0 almost always).
  int process(int64_t arrival_ns, int n, int64_t* out);
  /// Forget everything (a new connection: the board's clock restarted).
  void reset();

  const DejitterCounters& counters() const { return counters_; }
  /// The board's period as estimated now (ns).
  double periodNs() const { return period_; }
  bool locked() const { return count_ > 0; }

 private:
  struct Point {
    int64_t k;  ///< index of the packet's last sample
    int64_t a;  ///< its arrival
  };
  static constexpr size_t kCapacity = 1024;  ///< > window at 400 packets/s
  struct Hull {
    double x, y;
  };
  std::array<Hull, kCapacity> hull_{};  ///< scratch of estimatePeriod()

  /// min over the window of a - k·T, and where it was (index into the ring), from `first`.
  double envelope(size_t first, size_t* at) const;
  void estimatePeriod();
  void push(const Point& p);
  const Point& point(size_t i) const { return ring_[(head_ + kCapacity - count_ + i) % kCapacity]; }
  void dropOlderThan(int64_t t);
  bool lossDetected(int packet, double* periods);
  int afterStall(int64_t arrival_ns, int n, double expected);

  DejitterOptions opt_;
  double nominal_ = 0, period_ = 0;
  std::array<Point, kCapacity> ring_{};
  size_t head_ = 0, count_ = 0;
  int64_t next_k_ = 0;      ///< index of the next sample
  int64_t last_stamp_ = 0;  ///< stamps stay strictly increasing
  bool draining_ = false;   ///< a stall ended: its backlog is arriving
  static constexpr int kConfirmPackets = 3;
  int confirmed_ = 0;        ///< packets at normal spacing since the backlog
  double least_excess_ = 0;  ///< their least height above the envelope
  DejitterCounters counters_;
};

}  // namespace trocar
