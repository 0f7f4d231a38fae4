#include "core/publish/igtl_clock.h"

#include <time.h>

namespace trocar {
namespace {

constexpr int64_t kNsPerS = 1'000'000'000;

int64_t readNs(clockid_t id) {
  timespec ts{};
  clock_gettime(id, &ts);
  return int64_t(ts.tv_sec) * kNsPerS + ts.tv_nsec;
}

}  // namespace

IgtlClock::IgtlClock() { resample(); }

void IgtlClock::resample() {
  int64_t best_gap = INT64_MAX;
  int64_t best_offset = 0;
  for (int i = 0; i < 5; ++i) {
    const int64_t m0 = readNs(CLOCK_MONOTONIC);
    const int64_t r = readNs(CLOCK_REALTIME);
    const int64_t m1 = readNs(CLOCK_MONOTONIC);
    if (m1 - m0 < best_gap) {
      best_gap = m1 - m0;
      best_offset = r - (m0 + (m1 - m0) / 2);
    }
  }
  offset_ns_.store(best_offset, std::memory_order_relaxed);
}

uint64_t IgtlClock::unixNsToIgtl(int64_t unix_ns) noexcept {
  if (unix_ns <= 0) return 0;
  uint64_t sec = uint64_t(unix_ns / kNsPerS);
  const uint64_t rem = uint64_t(unix_ns % kNsPerS);  // < 2^30, so rem << 32 fits
  uint64_t frac = ((rem << 32) + kNsPerS / 2) / kNsPerS;
  if (frac == (1ull << 32)) {  // rounded up to a whole second
    frac = 0;
    ++sec;
  }
  if (sec > 0xffffffffull) return ~0ull;
  return (sec << 32) | frac;
}

int64_t IgtlClock::igtlToUnixNs(uint64_t stamp) noexcept {
  const int64_t sec = int64_t(stamp >> 32);
  const uint64_t frac = stamp & 0xffffffffull;
  return sec * kNsPerS + int64_t((frac * kNsPerS + (1ull << 31)) >> 32);
}

}  // namespace trocar
