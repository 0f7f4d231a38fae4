#pragma once
// Maps our CLOCK_MONOTONIC `t_ns` to the OpenIGTLink 32.32 Unix timestamp (high 32 bits
// seconds, low 32 bits fraction of 2^-32 s) through one offset, CLOCK_REALTIME - CLOCK_MONOTONIC.
// The offset is sampled once at start so an NTP step does not make published stamps jump in
// the middle of a run; resample() (e.g. on SIGHUP, from any thread) takes a new one.
#include <atomic>
#include <cstdint>

namespace trocar {

class IgtlClock {
 public:
  /// Samples the offset now.
  IgtlClock();
  /// Fixed offset (tests, replay): unix_ns = t_ns + offset_ns.
  explicit IgtlClock(int64_t offset_ns) : offset_ns_(offset_ns) {}

  /// Samples CLOCK_REALTIME between two CLOCK_MONOTONIC reads, keeping the tightest of a few
  /// tries. Lock-free: safe while another thread calls toIgtl().
  void resample();
  int64_t offsetNs() const { return offset_ns_.load(std::memory_order_relaxed); }

  /// 32.32 stamp of monotonic `t_ns`; the fraction is rounded to nearest (a carry goes into the
  /// seconds). Before 1970 gives 0 ("no timestamp"); after 2106 saturates. Never allocates.
  uint64_t toIgtl(int64_t t_ns) const noexcept { return unixNsToIgtl(t_ns + offsetNs()); }
  /// Inverse, to the nearest nanosecond (exact for stamps made by toIgtl: 2^-32 s < 0.5 ns).
  int64_t fromIgtl(uint64_t stamp) const noexcept { return igtlToUnixNs(stamp) - offsetNs(); }

  static uint64_t unixNsToIgtl(int64_t unix_ns) noexcept;
  static int64_t igtlToUnixNs(uint64_t stamp) noexcept;

 private:
  std::atomic<int64_t> offset_ns_{0};
};

}  // namespace trocar
