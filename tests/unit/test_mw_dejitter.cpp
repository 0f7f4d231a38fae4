// StampDejitter against a model of BLE delivery whose true sample times are known: packed
// notifications (3 samples) leave the board at connection events 7.5 ms apart with jitter,
// the link stalls now and then for 50-100 ms and then drains, and the board's clock runs off
// its nominal rate. The stamps must be regular (error p99 <= 1 ms once locked), strictly
// increasing, and every lost sample counted.
#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <cstdint>
#include <cstdio>
#include <deque>
#include <random>
#include <vector>

#include "drivers/metamotion/stamp_dejitter.h"

namespace trocar {
namespace {

struct Delivery {
  int64_t arrival;
  int n;
  std::vector<int64_t> truth;
};

struct LinkModel {
  double rate_hz = 200.0;
  double clock_error = 0.0;  ///< board period = nominal / (1 + clock_error)
  int per_packet = 3;
  int64_t interval_ns = 7'500'000, jitter_ns = 1'000'000;
  int max_per_event = 6;
  double stall_per_s = 0.0;
  double loss_per_s = 0.0;  ///< bursts of lost notifications (board queue overflow)
  int loss_packets = 2;
  size_t queue_capacity = 1000;  ///< notifications the board holds; full: the oldest is lost
  uint64_t seed = 7;
};

// Deliveries over `seconds`, with the true time of each sample.
std::vector<Delivery> simulate(const LinkModel& m, double seconds, int* lost_samples) {
  std::mt19937_64 rng(m.seed);
  std::uniform_real_distribution<double> u(0.0, 1.0);
  const double period = 1e9 / m.rate_hz / (1.0 + m.clock_error);
  const int64_t t0 = 1'000'000'000;
  std::deque<std::vector<int64_t>> queue;
  std::vector<Delivery> out;
  std::vector<int64_t> pending;
  int64_t k = 0, stall_until = 0;
  *lost_samples = 0;
  const int64_t end = t0 + static_cast<int64_t>(seconds * 1e9);
  for (int64_t ev = t0; ev < end; ev += m.interval_ns) {
    // Samples taken up to this connection event, packed.
    while (t0 + static_cast<int64_t>(std::llround(static_cast<double>(k) * period)) <= ev) {
      pending.push_back(t0 + static_cast<int64_t>(std::llround(static_cast<double>(k) * period)));
      ++k;
      if (static_cast<int>(pending.size()) == m.per_packet) {
        if (queue.size() >= m.queue_capacity) {
          *lost_samples += static_cast<int>(queue.front().size());
          queue.pop_front();
        }
        queue.push_back(pending);
        pending.clear();
      }
    }
    const double dt = static_cast<double>(m.interval_ns) * 1e-9;
    if (u(rng) < m.stall_per_s * dt)
      stall_until = ev + 50'000'000 + static_cast<int64_t>(u(rng) * 50e6);
    if (u(rng) < m.loss_per_s * dt) {
      for (int i = 0; i < m.loss_packets && !queue.empty(); ++i) {
        *lost_samples += static_cast<int>(queue.back().size());
        queue.pop_back();
      }
    }
    if (ev < stall_until) continue;
    const int64_t at = ev + static_cast<int64_t>(u(rng) * static_cast<double>(m.jitter_ns));
    for (int i = 0; i < m.max_per_event && !queue.empty(); ++i) {
      out.push_back({at + i * 150'000, static_cast<int>(queue.front().size()), queue.front()});
      queue.pop_front();
    }
  }
  return out;
}

struct Result {
  double raw_p99_ms = 0, p99_ms = 0;
  uint64_t lost = 0;
  bool monotonic = true;
};

double p99(std::vector<double> v) {
  std::sort(v.begin(), v.end());
  return v[static_cast<size_t>(0.99 * static_cast<double>(v.size() - 1))];
}

// Stamp error and raw (arrival) error about their medians, after the first 5 s (locking).
Result run(const std::vector<Delivery>& d, double rate_hz) {
  StampDejitter dj(DejitterOptions{rate_hz});
  std::vector<double> err, raw;
  int64_t last = INT64_MIN;
  Result r;
  const int64_t t_lock = d.front().arrival + 5'000'000'000;
  for (const Delivery& p : d) {
    int64_t s[3];
    dj.process(p.arrival, p.n, s);
    for (int j = 0; j < p.n; ++j) {
      r.monotonic = r.monotonic && s[j] > last;
      last = s[j];
      if (p.arrival < t_lock) continue;
      err.push_back(static_cast<double>(s[j] - p.truth[static_cast<size_t>(j)]) * 1e-6);
      raw.push_back(static_cast<double>(p.arrival - p.truth[static_cast<size_t>(j)]) * 1e-6);
    }
  }
  const auto centre = [](std::vector<double> v) {
    std::vector<double> c = v;
    std::nth_element(c.begin(), c.begin() + static_cast<long>(c.size() / 2), c.end());
    const double med = c[c.size() / 2];
    for (double& x : v) x = std::abs(x - med);
    return v;
  };
  r.p99_ms = p99(centre(err));
  r.raw_p99_ms = p99(centre(raw));
  r.lost = dj.counters().lost;
  return r;
}

TEST(StampDejitter, RegularDeliveryGivesRegularStamps) {
  int lost = 0;
  const auto d = simulate(LinkModel{}, 20.0, &lost);
  const Result r = run(d, 200.0);
  EXPECT_TRUE(r.monotonic);
  EXPECT_EQ(r.lost, 0u);
  EXPECT_LE(r.p99_ms, 1.0);
  EXPECT_GT(r.raw_p99_ms, 5.0);  // the packing alone spreads arrivals by 2 periods
}

TEST(StampDejitter, FollowsABoardClockOffItsNominalRate) {
  for (double e : {-0.02, -0.005, 0.005, 0.02}) {
    LinkModel m;
    m.clock_error = e;
    int lost = 0;
    const Result r = run(simulate(m, 60.0, &lost), 200.0);
    EXPECT_TRUE(r.monotonic) << e;
    EXPECT_EQ(r.lost, 0u) << e;
    EXPECT_LE(r.p99_ms, 1.0) << "clock error " << e;
  }
}

TEST(StampDejitter, StallsAreNotLosses) {
  LinkModel m;
  m.stall_per_s = 0.5;
  int lost = 0;
  const Result r = run(simulate(m, 60.0, &lost), 200.0);
  EXPECT_EQ(lost, 0);
  EXPECT_EQ(r.lost, 0u);
  EXPECT_TRUE(r.monotonic);
  EXPECT_LE(r.p99_ms, 1.0);
  EXPECT_GT(r.raw_p99_ms, 40.0);  // the stalls
}

TEST(StampDejitter, CountsEveryLostSampleAndRelocks) {
  LinkModel m;
  m.stall_per_s = 0.2;
  m.loss_per_s = 0.02;
  int lost = 0;
  const Result r = run(simulate(m, 300.0, &lost), 200.0);
  ASSERT_GT(lost, 0);
  EXPECT_EQ(r.lost, static_cast<uint64_t>(lost));
  EXPECT_TRUE(r.monotonic);
  EXPECT_LE(r.p99_ms, 1.0);
}

// A queue of 3 notifications (45 ms) overflows in every stall. The loss is counted at the end of
// the stall's backlog, once three packets at normal spacing confirm it: only the backlog and those
// three packets are stamped early by the gap, never the loss window's 100 samples.
TEST(StampDejitter, AStallThatOverflowsTheQueueIsCountedAfterItsBacklog) {
  LinkModel m;
  m.stall_per_s = 0.5;
  m.queue_capacity = 3;
  int lost = 0;
  const auto d = simulate(m, 60.0, &lost);
  StampDejitter dj(DejitterOptions{200.0});
  std::vector<int64_t> err;
  for (const Delivery& p : d) {
    int64_t s[3];
    dj.process(p.arrival, p.n, s);
    for (int j = 0; j < p.n; ++j) err.push_back(s[j] - p.truth[static_cast<size_t>(j)]);
  }
  ASSERT_GT(lost, 0);
  EXPECT_EQ(dj.counters().lost, static_cast<uint64_t>(lost));
  std::vector<int64_t> sorted = err;
  std::nth_element(sorted.begin(), sorted.begin() + static_cast<long>(sorted.size() / 2),
                   sorted.end());
  const int64_t median = sorted[sorted.size() / 2];
  size_t longest = 0, runs = 0;
  for (size_t i = 0; i < err.size();) {
    size_t j = i;
    while (j < err.size() && std::llabs(err[j] - median) > 3'000'000) ++j;
    if (j > i) ++runs;
    longest = std::max(longest, j - i);
    i = std::max(j, i + 1);
  }
  std::printf("%d samples lost in %llu gaps; %zu runs of early stamps, the longest %zu samples\n",
              lost, static_cast<unsigned long long>(dj.counters().gaps), runs, longest);
  EXPECT_GT(runs, 0u);
  EXPECT_LE(longest, static_cast<size_t>((3 + 3) * m.per_packet));
}

TEST(StampDejitter, AReconnectResetsAndAPauseCountsAsLost) {
  int lost = 0;
  const auto a = simulate(LinkModel{}, 5.0, &lost);
  LinkModel m2;
  m2.seed = 9;
  const auto b = simulate(m2, 5.0, &lost);
  // The board streams again 3 s later, from a new clock.
  const int64_t shift = a.back().arrival + 3'000'000'000 - b.front().arrival;
  for (bool reset : {true, false}) {
    StampDejitter dj(DejitterOptions{200.0});
    int64_t s[3];
    for (const Delivery& p : a) dj.process(p.arrival, p.n, s);
    int64_t last = s[2];
    if (reset) dj.reset();  // what the session does on a new connection
    for (const Delivery& p : b) {
      dj.process(p.arrival + shift, p.n, s);
      EXPECT_GT(s[0], last);
      EXPECT_LE(s[p.n - 1], p.arrival + shift);
      last = s[p.n - 1];
    }
    if (reset) {
      EXPECT_EQ(dj.counters().lost, 0u);
    } else {  // the same stream paused: 3 s of samples never came
      EXPECT_NEAR(static_cast<double>(dj.counters().lost), 600.0, 3.0);
    }
  }
}

}  // namespace
}  // namespace trocar
