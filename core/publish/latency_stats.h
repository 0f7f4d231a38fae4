#pragma once
// Order statistics (median, p99, max) over a growing list of samples, e.g. latencies in ms.
// Samples are kept, so a summary can be taken over all of them or over the newest ones only
// (a per-second line); reserve() up front and add() does not allocate until that is used up.
#include <cstddef>
#include <span>
#include <vector>

namespace trocar {

class LatencyStats {
 public:
  struct Summary {
    size_t count = 0;
    double median = 0;  ///< 0 for no samples
    double p99 = 0;     ///< quantiles interpolated linearly between order statistics
    double max = 0;
  };

  /// Room for `n` samples (and the scratch copy summarize() sorts) without reallocating.
  void reserve(size_t n);
  void add(double sample) { samples_.push_back(sample); }
  void clear() { samples_.clear(); }
  size_t size() const { return samples_.size(); }
  std::span<const double> samples() const { return samples_; }

  /// Over samples [first, size()). Copies them into scratch space and partially sorts.
  Summary summarize(size_t first = 0) const;

  /// Quantile q in [0, 1] of `v` (reordered), linear between order statistics; 0 if empty.
  static double quantile(std::span<double> v, double q);

 private:
  std::vector<double> samples_;
  mutable std::vector<double> scratch_;
};

}  // namespace trocar
