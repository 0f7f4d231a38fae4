#include "core/calib/rest_intervals.h"

#include <algorithm>
#include <cmath>

#include "core/util/error.h"

namespace trocar {
namespace {

// Running sums of a vector series and of its squares: any window's mean and spread in O(1).
struct PrefixSums {
  std::vector<Eigen::Vector3d> s, s2;
  explicit PrefixSums(const std::vector<Eigen::Vector3d>& x) : s(x.size() + 1), s2(x.size() + 1) {
    s[0].setZero();
    s2[0].setZero();
    for (size_t i = 0; i < x.size(); ++i) {
      s[i + 1] = s[i] + x[i];
      s2[i + 1] = s2[i] + x[i].cwiseProduct(x[i]);
    }
  }
  Eigen::Vector3d mean(int a, int b) const { return (s[b] - s[a]) / (b - a); }
  Eigen::Vector3d stddev(int a, int b) const {
    const Eigen::Vector3d m = mean(a, b);
    const Eigen::Vector3d v = (s2[b] - s2[a]) / (b - a) - m.cwiseProduct(m);
    return v.cwiseMax(0.0).cwiseSqrt();
  }
};

RestInterval summarise(const PrefixSums& acc, const PrefixSums& gyr, const ImuSeries& s, int a,
                       int b) {
  RestInterval r;
  r.first = a;
  r.count = b - a;
  r.t0_ns = s.t_ns[static_cast<size_t>(a)];
  r.t1_ns = s.t_ns[static_cast<size_t>(b - 1)];
  r.accel = acc.mean(a, b);
  r.gyro = gyr.mean(a, b);
  r.accel_std = acc.stddev(a, b);
  r.gyro_std = gyr.stddev(a, b);
  return r;
}

}  // namespace

std::vector<RestInterval> findRests(const ImuSeries& s, const RestOptions& o) {
  const size_t n = s.t_ns.size();
  if (s.gyro.size() != n || s.accel.size() != n)
    throw InputError("findRests: " + std::to_string(n) + " stamps but " +
                     std::to_string(s.gyro.size()) + " gyro and " + std::to_string(s.accel.size()) +
                     " accelerometer samples");
  for (size_t i = 1; i < n; ++i)
    if (s.t_ns[i] <= s.t_ns[i - 1])
      throw InputError("findRests: stamps out of order at sample " + std::to_string(i));
  std::vector<RestInterval> rests;
  if (n < 3) return rests;
  const double span_s = (s.t_ns.back() - s.t_ns.front()) * 1e-9;
  const int half = std::max(1, static_cast<int>(std::lround(o.window_s / 2 * (n - 1) / span_s)));
  const PrefixSums acc(s.accel), gyr(s.gyro);
  const int N = static_cast<int>(n);
  std::vector<char> still(n, 0);
  for (int i = 0; i < N; ++i) {
    const int a = std::max(0, i - half), b = std::min(N, i + half + 1);
    still[static_cast<size_t>(i)] = acc.stddev(a, b).maxCoeff() <= o.accel_std_max &&
                                    gyr.stddev(a, b).maxCoeff() <= o.gyro_std_max &&
                                    gyr.mean(a, b).norm() <= o.gyro_mean_max;
  }
  const int64_t trim_ns = static_cast<int64_t>(o.trim_s * 1e9);
  const int64_t min_ns = static_cast<int64_t>(o.min_rest_s * 1e9);
  for (int i = 0; i < N;) {
    if (!still[static_cast<size_t>(i)]) {
      ++i;
      continue;
    }
    int j = i;
    while (j < N && still[static_cast<size_t>(j)]) ++j;
    // [i, j) is still: trim its ends by time, keep what remains if long enough.
    int a = i, b = j;
    while (a < b && s.t_ns[static_cast<size_t>(a)] < s.t_ns[static_cast<size_t>(i)] + trim_ns) ++a;
    while (b > a &&
           s.t_ns[static_cast<size_t>(b - 1)] > s.t_ns[static_cast<size_t>(j - 1)] - trim_ns)
      --b;
    if (b - a >= 2 && s.t_ns[static_cast<size_t>(b - 1)] - s.t_ns[static_cast<size_t>(a)] >= min_ns)
      rests.push_back(summarise(acc, gyr, s, a, b));
    i = j;
  }
  return rests;
}

}  // namespace trocar
