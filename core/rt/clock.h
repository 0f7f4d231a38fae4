#pragma once
// CLOCK_MONOTONIC in ns, and sleeping until an absolute time on it (sources and the V4L2
// emulator pace their output as a camera and an IMU would; drivers stamp with it).
#include <time.h>

#include <cstdint>

namespace trocar {

inline int64_t monotonicNs() {
  timespec ts;
  clock_gettime(CLOCK_MONOTONIC, &ts);
  return static_cast<int64_t>(ts.tv_sec) * 1'000'000'000 + ts.tv_nsec;
}

/// Sleeps until t_ns (CLOCK_MONOTONIC) or at most max_ns, whichever is first. Returns true if
/// t_ns was reached.
inline bool sleepUntil(int64_t t_ns, int64_t max_ns = INT64_MAX) {
  const int64_t now = monotonicNs();
  if (now >= t_ns) return true;
  const bool capped = t_ns - now > max_ns;
  const int64_t until = capped ? now + max_ns : t_ns;
  timespec ts{static_cast<time_t>(until / 1'000'000'000), static_cast<long>(until % 1'000'000'000)};
  while (clock_nanosleep(CLOCK_MONOTONIC, TIMER_ABSTIME, &ts, nullptr) != 0) {
  }
  return !capped;
}

}  // namespace trocar
