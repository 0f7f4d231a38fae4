#include "core/publish/latency_stats.h"

#include <algorithm>
#include <cmath>

namespace trocar {

void LatencyStats::reserve(size_t n) {
  samples_.reserve(n);
  scratch_.reserve(n);
}

double LatencyStats::quantile(std::span<double> v, double q) {
  if (v.empty()) return 0;
  const double pos = std::clamp(q, 0.0, 1.0) * double(v.size() - 1);
  const size_t lo = size_t(std::floor(pos));
  std::nth_element(v.begin(), v.begin() + std::ptrdiff_t(lo), v.end());
  const double a = v[lo];
  if (lo + 1 >= v.size()) return a;
  // After nth_element everything above lo is >= a; the next order statistic is their minimum.
  const double b = *std::min_element(v.begin() + std::ptrdiff_t(lo) + 1, v.end());
  return a + (pos - double(lo)) * (b - a);
}

LatencyStats::Summary LatencyStats::summarize(size_t first) const {
  Summary s;
  if (first >= samples_.size()) return s;
  scratch_.assign(samples_.begin() + std::ptrdiff_t(first), samples_.end());
  s.count = scratch_.size();
  s.max = *std::max_element(scratch_.begin(), scratch_.end());
  s.median = quantile(scratch_, 0.5);
  s.p99 = quantile(scratch_, 0.99);
  return s;
}

}  // namespace trocar
