#pragma once
// Latencies of a whole run in fixed 10 µs bins up to 200 ms (anything later lands in the last
// bin): recorded by the real-time thread without allocation, read by anyone at the end.
#include <array>
#include <atomic>
#include <cstdint>

namespace trocar {

class LatencyHistogram {
 public:
  static constexpr int64_t kBinNs = 10'000;
  static constexpr size_t kBins = 20'000;

  void add(int64_t ns) {
    const size_t b = ns <= 0 ? 0 : std::min<size_t>(kBins - 1, static_cast<size_t>(ns / kBinNs));
    bins_[b].fetch_add(1, std::memory_order_relaxed);
    count_.fetch_add(1, std::memory_order_relaxed);
    int64_t m = max_.load(std::memory_order_relaxed);
    while (ns > m && !max_.compare_exchange_weak(m, ns, std::memory_order_relaxed)) {
    }
  }
  uint64_t count() const { return count_.load(std::memory_order_relaxed); }
  double maxMs() const { return max_.load(std::memory_order_relaxed) * 1e-6; }
  /// Upper edge of the bin holding quantile q, in ms (0 without samples).
  double quantileMs(double q) const {
    const uint64_t n = count();
    if (n == 0) return 0;
    const uint64_t rank = static_cast<uint64_t>(q * static_cast<double>(n - 1)) + 1;
    uint64_t seen = 0;
    for (size_t b = 0; b < kBins; ++b) {
      seen += bins_[b].load(std::memory_order_relaxed);
      if (seen >= rank) return static_cast<double>((b + 1) * kBinNs) * 1e-6;
    }
    return maxMs();
  }

 private:
  std::array<std::atomic<uint32_t>, kBins> bins_{};
  std::atomic<uint64_t> count_{0};
  std::atomic<int64_t> max_{0};
};

}  // namespace trocar
