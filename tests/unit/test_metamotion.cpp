// The board session and its thread (drivers/metamotion/metamotion_board.h) against the
// in-process board look-alike: what reaches the odometry (every sample, decoded to the range's
// resolution, with regular stamps) and how a board that drops out comes back.
#include <gtest/gtest.h>

#include <algorithm>
#include <atomic>
#include <cmath>
#include <cstdlib>
#include <functional>
#include <mutex>
#include <thread>
#include <vector>

#include "core/rt/clock.h"
#include "drivers/metamotion/ble_link.h"
#include "drivers/metamotion/board_emulator.h"
#include "drivers/metamotion/emulated_link.h"
#include "drivers/metamotion/metamotion_board.h"
#include "drivers/metamotion/usb_link.h"
#include "tests/lookalike/bluez_lookalike.h"
#include "tests/lookalike/private_bus.h"
#include "tests/lookalike/pty_board.h"

namespace trocar {
namespace {

constexpr int64_t kPeriod = 5'000'000;  // 200 Hz
constexpr double kStep = 0.002;         // rad/s per index step on gyro x: the sample's index

// A world whose gyro x counts the sample's index (mod 256), so each received sample says which
// one it is and so its true time.
class CountingFeed final : public BoardFeed {
 public:
  explicit CountingFeed(int64_t epoch) : epoch_(epoch) {}
  void between(int64_t t0, int64_t t1, std::vector<BoardFeedSample>* out) override {
    for (int64_t k = std::max<int64_t>(0, (t0 - epoch_ + kPeriod - 1) / kPeriod);
         epoch_ + k * kPeriod < t1; ++k) {
      BoardFeedSample s;
      s.t_ns = epoch_ + k * kPeriod;
      s.gyro[0] = static_cast<double>(k % 256) * kStep;
      s.gyro[1] = -0.3;
      s.gyro[2] = 0.05;
      s.accel[2] = 9.81;
      out->push_back(s);
      if (k % 8 == 0) {  // 25 Hz
        BoardFeedSample m;
        m.kind = BoardFeedSample::Kind::kMag;
        m.t_ns = s.t_ns;
        m.mag[0] = 48.6;
        m.mag[2] = -20.0;
        out->push_back(m);
      }
    }
  }
  int64_t epoch() const { return epoch_; }

 private:
  int64_t epoch_;
};

struct Received {
  int64_t stamp, arrival;
  ImuSample s;
};

class CollectingSink final : public BoardSampleSink {
 public:
  void imu(const ImuSample& s, int64_t arrival) override {
    std::lock_guard<std::mutex> lk(mu_);
    imu_.push_back({s.t_ns, arrival, s});
  }
  void mag(const MagSample& s, int64_t) override {
    std::lock_guard<std::mutex> lk(mu_);
    mag_.push_back(s);
  }
  std::vector<Received> imu() const {
    std::lock_guard<std::mutex> lk(mu_);
    return imu_;
  }
  size_t mags() const {
    std::lock_guard<std::mutex> lk(mu_);
    return mag_.size();
  }
  MagSample lastMag() const {
    std::lock_guard<std::mutex> lk(mu_);
    return mag_.back();
  }

 private:
  mutable std::mutex mu_;
  std::vector<Received> imu_;
  std::vector<MagSample> mag_;
};

struct Rig {
  explicit Rig(DeliverySpec d = {}, EmulatedBoardSpec spec = {}) {
    feed = std::make_shared<CountingFeed>(monotonicNs());
    emulator = std::make_shared<MetaWearBoardEmulator>(spec, feed, d);
    board = std::make_shared<EmulatedBoard>(emulator, "emulator:test");
    MetaMotionBoardConfig c;
    c.name = "imu0";
    c.stream.gyro_range_dps = 1000;
    c.stream.accel_range_g = 4;
    auto b = board;
    session = std::make_unique<MetaMotionBoard>(c, [b] { return b->connect(); });
  }
  std::shared_ptr<CountingFeed> feed;
  std::shared_ptr<MetaWearBoardEmulator> emulator;  ///< its counters: read once stopped
  std::shared_ptr<EmulatedBoard> board;
  std::unique_ptr<MetaMotionBoard> session;
  CollectingSink sink;
};

void waitFor(const std::function<bool()>& done, double seconds) {
  const int64_t until = monotonicNs() + static_cast<int64_t>(seconds * 1e9);
  while (!done() && monotonicNs() < until) sleepUntil(monotonicNs() + 10'000'000);
}

// True time of a received sample: its index mod 256 from the value, the rest from its stamp.
int64_t trueTime(const Received& r, int64_t epoch) {
  const int64_t mod = std::llround(r.s.gyro_i.x() / kStep);
  const int64_t approx = (r.stamp - epoch) / kPeriod;
  int64_t k = approx - ((approx - mod) % 256 + 256) % 256;
  if (approx - k > 128) k += 256;
  return epoch + k * kPeriod;
}

double p99(std::vector<double> v) {
  std::sort(v.begin(), v.end());
  return v.empty() ? 0 : v[static_cast<size_t>(0.99 * static_cast<double>(v.size() - 1))];
}

// How late this machine wakes a thread that sleeps 1 ms at a time, worst case, while it runs:
// what the host itself adds to arrival times (a shared CI machine: tens of ms at times).
class HostLateness {
 public:
  HostLateness()
      : thread_([this] {
          while (!stop_) {
            const int64_t due = monotonicNs() + 1'000'000;
            sleepUntil(due);
            worst_ = std::max<int64_t>(worst_, monotonicNs() - due);
          }
        }) {}
  ~HostLateness() { stop(); }
  double stopMs() {
    stop();
    return static_cast<double>(worst_.load()) * 1e-6;
  }

 private:
  void stop() {
    stop_ = true;
    if (thread_.joinable()) thread_.join();
  }
  std::atomic<bool> stop_{false};
  std::atomic<int64_t> worst_{0};
  std::thread thread_;
};

TEST(MetaMotionBoard, DeliversEverySampleDecodedWithRegularStamps) {
  DeliverySpec d;
  d.stall_per_s = 1.0;  // 50-100 ms stalls
  Rig rig(d);
  HostLateness host;
  rig.session->start(&rig.sink);
  waitFor([&] { return rig.session->streaming(); }, 3.0);
  ASSERT_TRUE(rig.session->streaming()) << rig.session->health();
  const int64_t t_stream = monotonicNs();
  sleepUntil(t_stream + 4'000'000'000);
  rig.session->stop();
  const std::vector<Received> got = rig.sink.imu();
  ASSERT_GT(got.size(), 600u);
  // Every sample from the first received to the last, in order, once: none lost.
  const int64_t epoch = rig.feed->epoch();
  std::vector<double> err, raw;
  int64_t prev_true = trueTime(got.front(), epoch) - kPeriod, prev_stamp = INT64_MIN;
  size_t missing = 0;
  for (const Received& r : got) {
    const int64_t t = trueTime(r, epoch);
    missing += static_cast<size_t>((t - prev_true) / kPeriod - 1);
    prev_true = t;
    EXPECT_GT(r.stamp, prev_stamp);
    prev_stamp = r.stamp;
    // Decoded to the range's resolution (1000 °/s: 32.8 LSB per °/s; ±4 g: 8192 LSB per g).
    const double lsb = M_PI / 180 / 32.8;
    EXPECT_NEAR(r.s.gyro_i.y(), -0.3, lsb);
    EXPECT_NEAR(r.s.gyro_i.z(), 0.05, lsb);
    if (r.s.accel_i.z() != 0) {
      EXPECT_NEAR(r.s.accel_i.z(), 9.81, 9.80665 / 8192);
    }
    if (r.arrival - t_stream > 1'000'000'000) {  // locked
      err.push_back(static_cast<double>(r.stamp - t) * 1e-6);
      raw.push_back(static_cast<double>(r.arrival - t) * 1e-6);
    }
  }
  EXPECT_EQ(missing, 0u);
  // The loss counter infers losses from arrival times alone (the protocol has no sequence
  // numbers). Under this test's 50-100 ms stalls it has counted a few false losses with none
  // missing (CI dry runs: 9 and 1 over ~4 stalls, the host late by under 4 ms): at most one
  // notification of each sensor per stall, where a stall's backlog taken for a loss would be
  // tens of samples.
  const double host_late_ms = host.stopMs();
  const uint64_t lost = rig.session->counters().lost.load();
  const uint64_t stalls = rig.emulator->counters().stalls;
  EXPECT_LE(lost, 9 * stalls) << "none missing, " << stalls << " stalls; host late by up to "
                              << host_late_ms << " ms";
  const auto centred = [](std::vector<double> v) {
    std::vector<double> c = v;
    std::nth_element(c.begin(), c.begin() + static_cast<long>(c.size() / 2), c.end());
    const double m = c[c.size() / 2];
    for (double& x : v) x = std::abs(x - m);
    return v;
  };
  const double after = p99(centred(err)), before = p99(centred(raw));
  std::printf(
      "stamp error about the median, p99: %.2f ms arriving, %.2f ms de-jittered; host "
      "late by up to %.2f ms\n",
      before, after, host_late_ms);
  EXPECT_LE(after, 1.0);
  EXPECT_GT(before, 5.0);
  EXPECT_GT(rig.sink.mags(), 60u);
  EXPECT_NEAR(rig.sink.lastMag().mag_i.x(), 48.6, 1.0 / 16);
}

TEST(MetaMotionBoard, ADroppedConnectionStreamsAgainWithinThreeSeconds) {
  Rig rig;
  rig.session->start(&rig.sink);
  waitFor([&] { return rig.session->streaming(); }, 3.0);
  ASSERT_TRUE(rig.session->streaming());
  sleepUntil(monotonicNs() + 500'000'000);
  rig.board->dropConnection();
  const int64_t t_drop = monotonicNs();
  waitFor([&] { return !rig.session->streaming(); }, 1.0);
  EXPECT_NE(rig.session->health().find("imu0: disconnected"), std::string::npos)
      << rig.session->health();
  waitFor([&] { return rig.session->streaming(); }, 5.0);
  const double back_s = (monotonicNs() - t_drop) * 1e-9;
  EXPECT_TRUE(rig.session->streaming());
  EXPECT_LT(back_s, 3.0);
  const size_t n = rig.sink.imu().size();
  waitFor([&] { return rig.sink.imu().size() > n + 80; }, 3.0);  // ~0.4 s on a quiet host
  EXPECT_GT(rig.sink.imu().size(), n + 80);
  rig.session->stop();
  const BoardCounters& c = rig.session->counters();
  EXPECT_EQ(c.faults.load(), 1u);
  EXPECT_EQ(c.connects.load(), 2u);
  EXPECT_GT(c.reconnect_ms.load(), 0);
  EXPECT_LT(c.reconnect_ms.load(), 3000);
  EXPECT_NE(rig.session->summary().find("connected 2x"), std::string::npos)
      << rig.session->summary();
}

TEST(MetaMotionBoard, OutOfRangeIsReportedAndRecoveredWithinThreeSecondsOfItsReturn) {
  Rig rig;
  rig.session->start(&rig.sink);
  waitFor([&] { return rig.session->streaming(); }, 3.0);
  rig.board->setInRange(false);
  sleepUntil(monotonicNs() + 2'500'000'000);
  const std::string h = rig.session->health();
  EXPECT_NE(h.find("not found"), std::string::npos) << h;
  EXPECT_FALSE(rig.session->streaming());
  rig.board->setInRange(true);
  const int64_t t_back = monotonicNs();
  waitFor([&] { return rig.session->streaming(); }, 5.0);
  EXPECT_TRUE(rig.session->streaming());
  EXPECT_LT((monotonicNs() - t_back) * 1e-9, 3.0);
  rig.session->stop();
  EXPECT_GT(rig.session->counters().down_ns.load(), 2'000'000'000);
}

TEST(MetaMotionBoard, ABoardWithoutTheConfiguredSensorSaysWhich) {
  EmulatedBoardSpec spec;
  spec.has_mag = false;
  Rig rig({}, spec);
  rig.session->start(&rig.sink);
  waitFor([&] { return rig.session->health().find("magnetometer") != std::string::npos; }, 3.0);
  EXPECT_NE(rig.session->health().find("no magnetometer"), std::string::npos)
      << rig.session->health();
  rig.session->stop();
  EXPECT_TRUE(rig.sink.imu().empty());
}

// Garbage on the link (a board's firmware bug, a corrupted packet) is counted and dropped;
// the samples around it still arrive.
TEST(MetaMotionBoard, GarbageIsCountedAndSamplesFlowOn) {
  Rig rig;
  rig.session->start(&rig.sink);
  waitFor([&] { return rig.session->streaming(); }, 3.0);
  sleepUntil(monotonicNs() + 300'000'000);
  rig.board->with(
      [](EmulatedPeripheral& p) { dynamic_cast<MetaWearBoardEmulator&>(p).injectGarbage(20); });
  const size_t n = rig.sink.imu().size();
  sleepUntil(monotonicNs() + 500'000'000);
  rig.session->stop();
  const BoardCounters& c = rig.session->counters();
  std::printf("garbage: %llu malformed, %llu unknown\n",
              static_cast<unsigned long long>(c.malformed.load()),
              static_cast<unsigned long long>(c.unknown.load()));
  EXPECT_EQ(c.malformed.load() + c.unknown.load(), 20u);
  EXPECT_GT(rig.sink.imu().size(), n + 80);
  EXPECT_EQ(c.faults.load(), 0u);
}

// A board plugged back in is opened at once when something says so (libusb's hot-plug for
// the S), not a back-off (up to 2 s) later.
TEST(MetaMotionBoard, AWakeCutsTheReconnectBackOffShort) {
  Rig rig;
  rig.session->start(&rig.sink);
  waitFor([&] { return rig.session->streaming(); }, 3.0);
  rig.board->setInRange(false);
  sleepUntil(monotonicNs() + 3'000'000'000);  // the back-off has grown to its 2 s
  rig.board->setInRange(true);
  const int64_t t_back = monotonicNs();
  rig.session->wake();
  waitFor([&] { return rig.session->streaming(); }, 3.0);
  const double s = (monotonicNs() - t_back) * 1e-9;
  std::printf("streaming %.3f s after the wake\n", s);
  EXPECT_TRUE(rig.session->streaming());
  EXPECT_LT(s, 1.5);  // tens of ms; without the wake, the 2 s back-off
  rig.session->stop();
}

TEST(UsbHotplugWatcher, StartsAndStopsWhereverLibusbCannotWatch) {
  int calls = 0;
  {
    UsbHotplugWatcher w([&] { ++calls; });
    std::printf("hot-plug: %s\n", w.active() ? "active" : w.why().c_str());
    EXPECT_TRUE(w.active() || !w.why().empty());
  }
  EXPECT_EQ(calls, 0);  // no MetaMotion S on this machine
}

// What a board delivered over a run: samples against the feed's truth.
struct Tally {
  size_t imu = 0, missing = 0, mag = 0;
  double p99_ms = 0, raw_p99_ms = 0;
};

Tally tally(const std::vector<Received>& got, int64_t epoch, int64_t t_locked) {
  Tally r;
  r.imu = got.size();
  if (got.empty()) return r;
  std::vector<double> err, raw;
  int64_t prev = trueTime(got.front(), epoch) - kPeriod;
  for (const Received& g : got) {
    const int64_t t = trueTime(g, epoch);
    r.missing += static_cast<size_t>(std::max<int64_t>(0, (t - prev) / kPeriod - 1));
    prev = t;
    if (g.arrival < t_locked) continue;
    err.push_back(static_cast<double>(g.stamp - t) * 1e-6);
    raw.push_back(static_cast<double>(g.arrival - t) * 1e-6);
  }
  const auto centred = [](std::vector<double> v) {
    if (v.empty()) return v;
    std::vector<double> c = v;
    std::nth_element(c.begin(), c.begin() + static_cast<long>(c.size() / 2), c.end());
    const double m = c[c.size() / 2];
    for (double& x : v) x = std::abs(x - m);
    return v;
  };
  r.p99_ms = p99(centred(err));
  r.raw_p99_ms = p99(centred(raw));
  return r;
}

class MetaMotionOverBle : public testing::Test {
 protected:
  void SetUp() override {
    if (!PrivateBus::available()) GTEST_SKIP() << "dbus-daemon is not installed";
    bus_ = std::make_unique<PrivateBus>();
    ASSERT_TRUE(bus_->ok()) << bus_->error();
    bluez_ = std::make_unique<BluezLookalike>();
  }
  // A board in the look-alike: BLE delivery with stalls, the counting world.
  void addBoard(int i, double stalls_per_s, size_t queue = 64) {
    DeliverySpec d;
    d.stall_per_s = stalls_per_s;
    d.queue_capacity = queue;
    d.seed = static_cast<uint64_t>(i) + 11;
    EmulatedBoardSpec spec;
    spec.mac = "C8:4B:00:00:00:0" + std::to_string(i + 1);
    spec.model_number = i == 0 ? "5" : "8";  // an R (BMI160) and an S (BMI270)
    feeds_.push_back(std::make_shared<CountingFeed>(monotonicNs()));
    LookalikeDeviceSpec l;
    emulators_.push_back(std::make_shared<MetaWearBoardEmulator>(spec, feeds_.back(), d));
    l.peripheral = emulators_.back();
    bluez_->addDevice(l);
    MetaMotionBoardConfig c;
    c.name = "imu" + std::to_string(i);
    c.imu = i;
    c.stream.gyro_range_dps = 1000;
    BleLinkOptions o;
    o.address = spec.mac;
    o.connect_timeout_ms = 2000;
    boards_.push_back(std::make_unique<MetaMotionBoard>(c, [o] { return connectBle(o); }));
    sinks_.push_back(std::make_unique<CollectingSink>());
    macs_.push_back(spec.mac);
  }
  void startAll() {
    for (size_t i = 0; i < boards_.size(); ++i) boards_[i]->start(sinks_[i].get());
    for (auto& b : boards_) waitFor([&] { return b->streaming(); }, 5.0);
    for (auto& b : boards_) ASSERT_TRUE(b->streaming()) << b->health();
  }
  void TearDown() override {
    for (auto& b : boards_) b->stop();
  }

  std::unique_ptr<PrivateBus> bus_;  // outlives the look-alike
  std::unique_ptr<BluezLookalike> bluez_;
  std::vector<std::shared_ptr<CountingFeed>> feeds_;
  std::vector<std::shared_ptr<MetaWearBoardEmulator>> emulators_;  // read once bluez_ is gone
  std::vector<std::unique_ptr<MetaMotionBoard>> boards_;
  std::vector<std::unique_ptr<CollectingSink>> sinks_;
  std::vector<std::string> macs_;
};

// The long-run target, on the look-alike: two boards, 200 Hz gyro and accelerometer and
// 25 Hz field each, BLE delivery with a 50-100 ms stall every few seconds. TROCAR_BOARDS_SECONDS
// sets the length (600 for the closing note's figures; CI runs 10 s).
TEST_F(MetaMotionOverBle, TwoBoardsDeliverEverySampleWithRegularStamps) {
  const char* env = std::getenv("TROCAR_BOARDS_SECONDS");
  const double seconds = env ? std::atof(env) : 10.0;
  addBoard(0, 0.2);
  addBoard(1, 0.2);
  startAll();
  const int64_t t_start = monotonicNs();
  sleepUntil(t_start + static_cast<int64_t>(seconds * 1e9));
  for (auto& b : boards_) b->stop();
  for (size_t i = 0; i < boards_.size(); ++i) {
    const Tally t = tally(sinks_[i]->imu(), feeds_[i]->epoch(), t_start + 1'000'000'000);
    const BoardCounters& c = boards_[i]->counters();
    const double expected_imu = static_cast<double>(t.imu + t.missing);
    const double delivered = static_cast<double>(t.imu) / expected_imu;
    std::printf(
        "%s over %.0f s: %zu gyro+accel samples (%.4f %% delivered, %zu missing, %llu "
        "counted lost), %zu field samples; stamp error p99 %.2f ms arriving, %.3f ms "
        "de-jittered\n",
        boards_[i]->config().name.c_str(), seconds, t.imu, 100 * delivered, t.missing,
        static_cast<unsigned long long>(c.lost.load()), sinks_[i]->mags(), t.raw_p99_ms, t.p99_ms);
    EXPECT_GE(delivered, 0.999);
    EXPECT_GE(c.lost.load(), t.missing) << "every loss counted";
    EXPECT_LE(t.p99_ms, 1.0);
    EXPECT_GT(sinks_[i]->mags(), static_cast<size_t>(seconds * 25 * 0.95));
    EXPECT_EQ(c.faults.load(), 0u) << boards_[i]->health();
  }
}

// A board whose queue overflows in the stalls (8 notifications: 40 ms of two packed sensors)
// loses samples: the count says how many (the board's own count of what it overwrote is the
// truth), and the stamps stay on the board's clock except for the stall's own backlog, stamped
// before the loss shows. How short those runs are is StampDejitter's deterministic test; here,
// on a shared machine that may read the confirming packets late, the bound is the loss window.
TEST_F(MetaMotionOverBle, SamplesLostOnTheBoardAreCounted) {
  addBoard(0, 0.5, 8);
  startAll();
  const int64_t t_start = monotonicNs();
  sleepUntil(t_start + 10'000'000'000);
  boards_[0]->stop();
  bluez_.reset();  // the look-alike's thread is gone: the board model's counters are final
  const std::vector<Received> got = sinks_[0]->imu();
  const Tally t = tally(got, feeds_[0]->epoch(), t_start + 1'000'000'000);
  const BoardCounters& c = boards_[0]->counters();
  const uint64_t truth = emulators_[0]->counters().lost_samples;
  std::vector<int64_t> d;
  for (const Received& g : got) d.push_back(g.stamp - trueTime(g, feeds_[0]->epoch()));
  std::vector<int64_t> sorted = d;
  std::nth_element(sorted.begin(), sorted.begin() + static_cast<long>(sorted.size() / 2),
                   sorted.end());
  const int64_t median = sorted[sorted.size() / 2];
  // Runs of stamps off the board's clock: each one a stall's backlog, over at the latest when
  // the loss window (500 ms) sees the gap, however late a busy host reads the confirming packets.
  size_t off = 0, runs = 0;
  double longest_s = 0;
  const auto is_off = [&](size_t i) { return std::llabs(d[i] - median) > 3'000'000; };
  for (size_t i = 0; i < d.size();) {
    size_t j = i;
    while (j < d.size() && is_off(j)) ++j;
    if (j > i) {
      ++runs;
      off += j - i;
      const int64_t first = trueTime(got[i], feeds_[0]->epoch());
      longest_s = std::max(longest_s, (trueTime(got[j - 1], feeds_[0]->epoch()) - first) * 1e-9);
    }
    i = std::max(j, i + 1);
  }
  const uint64_t stalls = emulators_[0]->counters().stalls;
  std::printf(
      "queue of 8, %llu stalls: %zu gyro samples, %zu missing; the board lost %llu samples "
      "(gyro, accelerometer, field), %llu counted lost; %.2f %% of stamps more than 3 ms off, "
      "in %zu runs, the longest %.3f s\n",
      static_cast<unsigned long long>(stalls), t.imu, t.missing,
      static_cast<unsigned long long>(truth), static_cast<unsigned long long>(c.lost.load()),
      100.0 * static_cast<double>(off) / static_cast<double>(got.size()), runs, longest_s);
  ASSERT_GT(t.missing, 0u);
  // A loss is rounded to whole notifications: one packet either way per stall at most.
  EXPECT_NEAR(static_cast<double>(c.lost.load()), static_cast<double>(truth),
              3 * static_cast<double>(stalls));
  EXPECT_LE(runs, stalls);
  EXPECT_LT(longest_s, 0.6);
}

TEST_F(MetaMotionOverBle, AForcedDisconnectStreamsAgainWithinThreeSecondsAndIsReported) {
  addBoard(0, 0.0);
  addBoard(1, 0.0);
  startAll();
  sleepUntil(monotonicNs() + 500'000'000);
  bluez_->refuseNextConnect(macs_[1]);  // the first attempt after the drop fails, as radios do
  bluez_->disconnect(macs_[1]);
  const int64_t t_drop = monotonicNs();
  waitFor([&] { return !boards_[1]->streaming(); }, 1.0);
  const std::string h = boards_[1]->health();
  EXPECT_NE(h.find("imu1: disconnected"), std::string::npos) << h;
  EXPECT_TRUE(boards_[0]->streaming()) << "the other board carries on";
  waitFor([&] { return boards_[1]->streaming(); }, 5.0);
  EXPECT_TRUE(boards_[1]->streaming()) << boards_[1]->health();
  const double back_s = (monotonicNs() - t_drop) * 1e-9;
  std::printf("imu1 streaming again %.2f s after the disconnect (one refused attempt)\n", back_s);
  EXPECT_LT(back_s, 3.0);
  const size_t n = sinks_[1]->imu().size();
  waitFor([&] { return sinks_[1]->imu().size() > n + 80; }, 3.0);  // ~0.4 s on a quiet host
  EXPECT_GT(sinks_[1]->imu().size(), n + 80);
  for (auto& b : boards_) b->stop();
  const BoardCounters& c = boards_[1]->counters();
  EXPECT_EQ(c.faults.load(), 1u);
  EXPECT_GE(c.attempts.load(), 3u);  // first, refused, accepted
  EXPECT_GT(c.down_ns.load(), 0);
  EXPECT_NE(boards_[1]->summary().find("last reconnect"), std::string::npos);
  EXPECT_EQ(boards_[0]->counters().faults.load(), 0u);
}

TEST(MetaMotionOverUsb, StreamsThroughThePtyAndSurvivesUnplugAndReplug) {
  auto feed = std::make_shared<CountingFeed>(monotonicNs());
  EmulatedBoardSpec spec;
  spec.model_number = "8";  // MetaMotion S: the one with data over USB
  DeliverySpec d;
  d.interval_ns = 0;  // USB: no connection events
  PtyBoard pty(std::make_shared<MetaWearBoardEmulator>(spec, feed, d));
  MetaMotionBoardConfig c;
  c.name = "imu0";
  UsbLinkOptions o;
  o.device = pty.path();
  MetaMotionBoard board(c, [o] { return connectUsb(o); });
  CollectingSink sink;
  board.start(&sink);
  waitFor([&] { return board.streaming(); }, 5.0);
  ASSERT_TRUE(board.streaming()) << board.health();
  EXPECT_EQ(board.identity().model, "MetaMotion S");
  const int64_t t0 = monotonicNs();
  sleepUntil(t0 + 2'000'000'000);
  pty.unplug();
  waitFor([&] { return !board.streaming(); }, 1.0);
  EXPECT_FALSE(board.streaming());
  EXPECT_NE(board.health().find("imu0:"), std::string::npos);
  pty.replug();
  const int64_t t_back = monotonicNs();
  waitFor([&] { return board.streaming(); }, 5.0);
  EXPECT_TRUE(board.streaming()) << board.health();
  EXPECT_LT((monotonicNs() - t_back) * 1e-9, 3.0);
  sleepUntil(monotonicNs() + 1'000'000'000);
  board.stop();
  const Tally t = tally(sink.imu(), feed->epoch(), t0 + 1'000'000'000);
  std::printf("USB: %zu samples, stamp error p99 %.2f ms arriving, %.3f ms de-jittered\n", t.imu,
              t.raw_p99_ms, t.p99_ms);
  EXPECT_GT(t.imu, 500u);
  EXPECT_EQ(board.counters().connects.load(), 2u);
}

}  // namespace
}  // namespace trocar
