#pragma once
// Sizes of the real-time stress tests: ThreadSanitizer runs them too, about ten times slower.
#include <cstdint>

namespace trocar::stress {

#if defined(__SANITIZE_THREAD__)
inline constexpr uint64_t kScale = 1;
#else
inline constexpr uint64_t kScale = 4;
#endif

/// Items through each ring stress test (multi-million either way).
inline constexpr uint64_t kRingItems = 1'000'000 * 2 * kScale;

/// A multi-word payload whose words all derive from `seq`, so a torn copy is detected.
struct Payload {
  uint64_t seq = 0;
  uint64_t a = 0;
  uint64_t b = 0;
  static Payload make(uint64_t s) { return {s, s * 0x9e3779b97f4a7c15ull, ~s}; }
  bool intact() const { return a == seq * 0x9e3779b97f4a7c15ull && b == ~seq; }
};

}  // namespace trocar::stress
