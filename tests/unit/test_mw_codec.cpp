// The MetaWear codec against the protocol's facts (command bytes, byte for byte) and against the
// board emulator (decoded samples equal the feed's to the range's resolution), and the
// emulator's delivery model (connection events, stalls, loss, garbage).
#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <functional>
#include <map>
#include <memory>
#include <stdexcept>
#include <string>
#include <vector>

#include "drivers/metamotion/board_emulator.h"
#include "drivers/metamotion/metawear_codec.h"

namespace trocar {
namespace {

constexpr double kPi = 3.14159265358979323846;
constexpr double kDegToRad = kPi / 180.0;
constexpr int64_t kMs = 1'000'000;

std::vector<MwPacket> P(std::initializer_list<std::initializer_list<uint8_t>> ps) {
  std::vector<MwPacket> out;
  for (auto p : ps) out.push_back(MwPacket::of(p));
  return out;
}

std::string hex(const std::vector<MwPacket>& ps) {
  std::string s;
  char b[4];
  for (const MwPacket& p : ps) {
    for (int i = 0; i < p.size; ++i) {
      std::snprintf(b, sizeof b, "%02x%s", p.data[size_t(i)], i + 1 < p.size ? " " : "");
      s += b;
    }
    s += "; ";
  }
  return s;
}

#define EXPECT_PACKETS(actual, ...) EXPECT_EQ(hex(actual), hex(P({__VA_ARGS__})))

/// Discovery replies as a board sends them: accel/gyro impl, mag and settings revisions.
void discover(MetaWearCodec* c, uint8_t acc_impl, uint8_t gyro_impl, int mag_rev = 2,
              uint8_t settings_rev = 2, uint8_t acc_rev = 1, uint8_t gyro_rev = 1) {
  std::vector<MwPacket> r = P({{0x03, 0x80, acc_impl, acc_rev},
                               {0x13, 0x80, gyro_impl, gyro_rev},
                               {0x11, 0x80, 0x00, settings_rev, 0x03},
                               {0x09, 0x80, 0x00, 0x03, 0x1C},
                               {0x0A, 0x80, 0x00, 0x00},
                               {0x0B, 0x80, 0x00, 0x02}});
  r.push_back(mag_rev < 0 ? MwPacket::of({0x15, 0x80}) : MwPacket::of({0x15, 0x80, 0, uint8_t(mag_rev)}));
  for (const MwPacket& p : r) ASSERT_EQ(c->decode(p.data.data(), p.size, nullptr), MwDecoded::kDiscovery);
}

MwStreamConfig only(double accel_hz, double gyro_hz, double mag_hz) {
  MwStreamConfig c;
  c.accel_hz = accel_hz;
  c.gyro_hz = gyro_hz;
  c.mag_hz = mag_hz;
  return c;
}

// ---- command bytes ----

TEST(MwCodec, DiscoveryAsksEveryModuleTrocarNeeds) {
  EXPECT_PACKETS(MetaWearCodec::discovery(), {0x03, 0x80}, {0x13, 0x80}, {0x15, 0x80},
                 {0x11, 0x80}, {0x09, 0x80}, {0x0A, 0x80}, {0x0B, 0x80});
}

TEST(MwCodec, Bmi160Accel100HzPlusMinus4gIsTheSdkBytes) {
  MetaWearCodec c;
  discover(&c, 1, 0);
  MwStreamConfig cfg = only(100, 0, 0);
  cfg.accel_range_g = 4;
  EXPECT_PACKETS(c.configure(cfg), {0x03, 0x03, 0x28, 0x05}, {0x03, 0x04, 0x01},
                 {0x03, 0x02, 0x01, 0x00});
  EXPECT_PACKETS(c.start(), {0x03, 0x01, 0x01});
  EXPECT_PACKETS(c.stop(), {0x03, 0x01, 0x00}, {0x03, 0x02, 0x00, 0x01}, {0x03, 0x04, 0x00});
  EXPECT_FALSE(c.accelPacked());
  EXPECT_EQ(c.accelLsbPerG(), 8192.0);
}

TEST(MwCodec, Bmi160PackedAccelAndGyro) {
  MetaWearCodec c;
  discover(&c, 1, 0);
  MwStreamConfig cfg = only(800, 200, 0);
  cfg.accel_range_g = 16;
  cfg.gyro_range_dps = 1000;
  EXPECT_PACKETS(c.configure(cfg), {0x03, 0x03, 0x2B, 0x0C}, {0x03, 0x1C, 0x01},
                 {0x03, 0x02, 0x01, 0x00}, {0x13, 0x03, 0x29, 0x01}, {0x13, 0x07, 0x01},
                 {0x13, 0x02, 0x01, 0x00});
  EXPECT_PACKETS(c.start(), {0x03, 0x01, 0x01}, {0x13, 0x01, 0x01});
  EXPECT_TRUE(c.accelPacked() && c.gyroPacked());
}

TEST(MwCodec, Bmi160GyroSingleUsesRegister5) {
  MetaWearCodec c;
  discover(&c, 1, 0);
  MwStreamConfig cfg = only(0, 100, 0);
  cfg.gyro_range_dps = 125;
  EXPECT_PACKETS(c.configure(cfg), {0x13, 0x03, 0x28, 0x04}, {0x13, 0x05, 0x01},
                 {0x13, 0x02, 0x01, 0x00});
}

TEST(MwCodec, RevisionZeroModulesAreNeverPacked) {
  MetaWearCodec c;
  discover(&c, 1, 0, /*mag_rev=*/0, 2, /*acc_rev=*/0, /*gyro_rev=*/0);
  MwStreamConfig cfg = only(400, 400, 30);
  cfg.packed_from_hz = 25;
  EXPECT_PACKETS(c.configure(cfg), {0x03, 0x03, 0x2A, 0x08}, {0x03, 0x04, 0x01},
                 {0x03, 0x02, 0x01, 0x00}, {0x13, 0x03, 0x2A, 0x01}, {0x13, 0x05, 0x01},
                 {0x13, 0x02, 0x01, 0x00}, {0x15, 0x04, 0x04, 0x0E}, {0x15, 0x03, 0x07},
                 {0x15, 0x05, 0x01}, {0x15, 0x02, 0x01, 0x00});
  EXPECT_FALSE(c.accelPacked() || c.gyroPacked() || c.magPacked());
}

TEST(MwCodec, Bmi270AccelAndGyroBytes) {
  MetaWearCodec c;
  discover(&c, 4, 1);
  MwStreamConfig cfg = only(200, 200, 0);
  EXPECT_PACKETS(c.configure(cfg), {0x03, 0x03, 0xA9, 0x02}, {0x03, 0x05, 0x01},
                 {0x03, 0x02, 0x01, 0x00}, {0x13, 0x03, 0x29, 0x01}, {0x13, 0x05, 0x01},
                 {0x13, 0x02, 0x01, 0x00});
  cfg = only(100, 100, 0);
  cfg.accel_range_g = 2;
  cfg.gyro_range_dps = 2000;
  EXPECT_PACKETS(c.configure(cfg), {0x03, 0x03, 0xA8, 0x00}, {0x03, 0x04, 0x01},
                 {0x03, 0x02, 0x01, 0x00}, {0x13, 0x03, 0x28, 0x00}, {0x13, 0x04, 0x01},
                 {0x13, 0x02, 0x01, 0x00});
  EXPECT_PACKETS(c.stop(), {0x03, 0x01, 0x00}, {0x03, 0x02, 0x00, 0x01}, {0x03, 0x04, 0x00},
                 {0x13, 0x01, 0x00}, {0x13, 0x02, 0x00, 0x01}, {0x13, 0x04, 0x00});
}

TEST(MwCodec, MagRegularPresetStopsFirstOnRevision2) {
  MetaWearCodec c;
  discover(&c, 1, 0, 2);
  EXPECT_PACKETS(c.configure(only(0, 0, 25)), {0x15, 0x01, 0x00}, {0x15, 0x04, 0x04, 0x0E},
                 {0x15, 0x03, 0x06}, {0x15, 0x05, 0x01}, {0x15, 0x02, 0x01, 0x00});
  EXPECT_PACKETS(c.start(), {0x15, 0x01, 0x01});
  MwStreamConfig hi = only(0, 0, 20);  // high accuracy preset 47 / 83, packed from 20 Hz
  hi.mag_xy_reps = 47;
  hi.mag_z_reps = 83;
  hi.packed_from_hz = 20;
  EXPECT_PACKETS(c.configure(hi), {0x15, 0x01, 0x00}, {0x15, 0x04, 0x17, 0x52},
                 {0x15, 0x03, 0x05}, {0x15, 0x09, 0x01}, {0x15, 0x02, 0x01, 0x00});
}

TEST(MwCodec, ConnectionParameters7p5ms) {
  MetaWearCodec c;
  discover(&c, 1, 0);
  EXPECT_PACKETS(c.connectionParameters(7.5),
                 {0x11, 0x09, 0x06, 0x00, 0x06, 0x00, 0x00, 0x00, 0x58, 0x02});
  EXPECT_PACKETS(c.connectionParameters(30),
                 {0x11, 0x09, 0x18, 0x00, 0x18, 0x00, 0x00, 0x00, 0x58, 0x02});
  MetaWearCodec old;
  discover(&old, 1, 0, 2, /*settings_rev=*/0);
  EXPECT_TRUE(old.connectionParameters(7.5).empty());
}

TEST(MwCodec, TeardownClearsProcessorsEventsLoggersAndEverySubscription) {
  MetaWearCodec c;
  discover(&c, 1, 0);
  EXPECT_PACKETS(c.teardown(), {0x09, 0x08}, {0x0A, 0x05}, {0x0B, 0x0A}, {0x03, 0x01, 0x00},
                 {0x03, 0x02, 0x00, 0x01}, {0x03, 0x04, 0x00}, {0x03, 0x1C, 0x00},
                 {0x13, 0x01, 0x00}, {0x13, 0x02, 0x00, 0x01}, {0x13, 0x05, 0x00},
                 {0x13, 0x07, 0x00}, {0x15, 0x01, 0x00}, {0x15, 0x02, 0x00, 0x01},
                 {0x15, 0x05, 0x00}, {0x15, 0x09, 0x00});
}

// ---- discovery and configure ----

TEST(MwCodec, DiscoveryReplyOfTwoBytesMeansAbsent) {
  MetaWearCodec c;
  EXPECT_FALSE(c.discovered());
  const uint8_t absent[] = {0x15, 0x80}, short3[] = {0x13, 0x80, 0x00};
  EXPECT_EQ(c.decode(absent, 2, nullptr), MwDecoded::kDiscovery);
  EXPECT_TRUE(c.modules().known(MwModule::kMag));
  EXPECT_FALSE(c.modules().hasMag());
  EXPECT_EQ(c.decode(short3, 3, nullptr), MwDecoded::kMalformed);
  EXPECT_FALSE(c.modules().known(MwModule::kGyro));
  EXPECT_FALSE(c.discovered());
  discover(&c, 4, 1, -1);
  EXPECT_TRUE(c.discovered());
  EXPECT_EQ(c.modules().accelChip(), AccelChip::kBmi270);
  EXPECT_EQ(c.modules().gyroChip(), GyroChip::kBmi270);
  EXPECT_FALSE(c.modules().hasMag());
  EXPECT_EQ(c.modules().of(MwModule::kSettings).rev, 2);
}

TEST(MwCodec, UnknownImplementationsAreNoChip) {
  MetaWearCodec c;
  discover(&c, 2 /* BMA255 */, 7);
  EXPECT_EQ(c.modules().accelChip(), AccelChip::kNone);
  EXPECT_EQ(c.modules().gyroChip(), GyroChip::kNone);
  EXPECT_THROW(c.configure(only(100, 0, 0)), std::invalid_argument);
}

std::string refusal(MetaWearCodec& c, const MwStreamConfig& cfg) {
  try {
    c.configure(cfg);
  } catch (const std::invalid_argument& e) {
    return e.what();
  }
  return "";
}

TEST(MwCodec, ConfigureRefusesWhatTheChipDoesNotOfferNamingFieldAndValues) {
  MetaWearCodec c;
  EXPECT_NE(refusal(c, MwStreamConfig{}).find("discovery"), std::string::npos);
  discover(&c, 1, 0);
  ASSERT_NO_THROW(c.configure(only(100, 0, 0)));
  MwStreamConfig cfg = only(300, 0, 0);
  EXPECT_EQ(refusal(c, cfg),
            "accel_hz: 300 is not offered by the BMI160 (12.5, 25, 50, 100, 200, 400, 800, 1600)");
  cfg = only(100, 0, 0);
  cfg.accel_range_g = 3;
  EXPECT_EQ(refusal(c, cfg), "accel_range_g: 3 is not offered by the BMI160 (2, 4, 8, 16)");
  cfg = only(0, 6400, 0);
  EXPECT_EQ(refusal(c, cfg),
            "gyro_hz: 6400 is not offered by the BMI160 (25, 50, 100, 200, 400, 800, 1600, 3200)");
  cfg = only(0, 100, 0);
  cfg.gyro_range_dps = 300;
  EXPECT_EQ(refusal(c, cfg),
            "gyro_range_dps: 300 is not offered by the BMI160 (125, 250, 500, 1000, 2000)");
  EXPECT_EQ(refusal(c, only(0, 0, 12)),
            "mag_hz: 12 is not offered by the BMM150 (2, 6, 8, 10, 15, 20, 25, 30)");
  cfg = only(0, 0, 10);
  cfg.mag_xy_reps = 4;
  EXPECT_NE(refusal(c, cfg).find("mag_xy_reps: 4"), std::string::npos);
  // A refusal leaves the configuration in force as it was.
  EXPECT_EQ(c.config().accel_hz, 100.0);
  EXPECT_EQ(c.config().gyro_hz, 0.0);

  MetaWearCodec s;
  discover(&s, 4, 1, -1);
  EXPECT_NE(refusal(s, only(300, 0, 0)).find("the BMI270 (12.5"), std::string::npos);
  EXPECT_NE(refusal(s, only(0, 0, 25)).find("mag_hz: the board has no BMM150"),
            std::string::npos);
}

// ---- decode: what is dropped ----

TEST(MwCodec, UnknownAndMalformedPacketsAreCountedAndDropped) {
  MetaWearCodec c;
  MwSamples s;
  const uint8_t sample[8] = {0x03, 0x04, 1, 0, 2, 0, 3, 0};
  EXPECT_EQ(c.decode(sample, 8, &s), MwDecoded::kOther);  // chip unknown before discovery
  discover(&c, 1, 0);
  EXPECT_EQ(c.decode(sample, 8, &s), MwDecoded::kOther);  // before configure
  const uint8_t short_sample[7] = {0x03, 0x04, 1, 0, 2, 0, 3};
  EXPECT_EQ(c.decode(short_sample, 7, &s), MwDecoded::kMalformed);
  const uint8_t short_packed[14] = {0x03, 0x1C};
  EXPECT_EQ(c.decode(short_packed, 14, &s), MwDecoded::kMalformed);
  const uint8_t unknown_mod[4] = {0x42, 0x01, 0, 0};
  EXPECT_EQ(c.decode(unknown_mod, 4, &s), MwDecoded::kUnknown);
  const uint8_t unknown_reg[3] = {0x13, 0x30, 0};
  EXPECT_EQ(c.decode(unknown_reg, 3, &s), MwDecoded::kUnknown);
  EXPECT_EQ(c.decode(sample, 1, &s), MwDecoded::kMalformed);
  uint8_t big[21] = {0x03, 0x04};
  EXPECT_EQ(c.decode(big, 21, &s), MwDecoded::kMalformed);
  EXPECT_EQ(c.decode(nullptr, 0, &s), MwDecoded::kMalformed);
  const uint8_t tick[7] = {0x0B, 0x84, 1, 2, 3, 4, 0};
  EXPECT_EQ(c.decode(tick, 7, &s), MwDecoded::kOther);
  c.configure(only(100, 0, 0));
  EXPECT_EQ(c.decode(sample, 8, &s), MwDecoded::kSamples);
  const uint8_t gyro_off[8] = {0x13, 0x05, 1, 0, 2, 0, 3, 0};
  EXPECT_EQ(c.decode(gyro_off, 8, &s), MwDecoded::kOther);  // a stale stream trocar did not ask for
  const MwCodecCounters& k = c.counters();
  EXPECT_EQ(k.samples, 1u);
  EXPECT_EQ(k.unknown, 2u);
  EXPECT_EQ(k.malformed, 5u);
  EXPECT_EQ(k.other, 4u);
  EXPECT_EQ(k.discovery, 7u);
}

// ---- round trips through the emulator ----

/// The world: IMU samples at imu_hz and mag samples at mag_hz on exact grids, values from f.
class GridFeed : public BoardFeed {
 public:
  using Fn = std::function<void(int64_t, BoardFeedSample*)>;
  GridFeed(double imu_hz, double mag_hz, Fn f) : imu_hz_(imu_hz), mag_hz_(mag_hz), f_(std::move(f)) {}
  void between(int64_t t0, int64_t t1, std::vector<BoardFeedSample>* out) override {
    std::vector<BoardFeedSample> v;
    grid(imu_hz_, BoardFeedSample::Kind::kImu, t0, t1, &v);
    grid(mag_hz_, BoardFeedSample::Kind::kMag, t0, t1, &v);
    std::stable_sort(v.begin(), v.end(), [](auto& a, auto& b) { return a.t_ns < b.t_ns; });
    out->insert(out->end(), v.begin(), v.end());
  }

 private:
  void grid(double hz, BoardFeedSample::Kind kind, int64_t t0, int64_t t1,
            std::vector<BoardFeedSample>* out) {
    if (hz <= 0) return;
    for (int64_t k = int64_t(std::ceil(double(t0) * hz / 1e9)); ; ++k) {
      const int64_t t = std::llround(double(k) * 1e9 / hz);
      if (t < t0) continue;
      if (t >= t1) break;
      BoardFeedSample s;
      s.kind = kind;
      s.t_ns = t;
      f_(t, &s);
      out->push_back(s);
    }
  }
  double imu_hz_, mag_hz_;
  Fn f_;
};

/// Smooth motion within `amp` of each unit (m/s², rad/s, µT), different per axis.
GridFeed::Fn wave(double acc_amp, double gyro_amp, double mag_amp) {
  return [=](int64_t t, BoardFeedSample* s) {
    const double ts = double(t) * 1e-9;
    for (int a = 0; a < 3; ++a) {
      const double w = std::sin(2 * kPi * (1.3 + a) * ts + a);
      s->accel[a] = acc_amp * w;
      s->gyro[a] = gyro_amp * std::cos(2 * kPi * (0.7 + a) * ts + 2 * a);
      s->mag[a] = mag_amp * w;
    }
  };
}

DeliverySpec usb() {
  DeliverySpec d;
  d.interval_ns = 0;
  d.jitter_ns = 0;
  d.queue_capacity = 100000;
  return d;
}

/// A host: the codec talking to an emulated board.
struct Host {
  MetaWearCodec codec;
  std::unique_ptr<MetaWearBoardEmulator> board;
  int64_t t = 1 * kMs;
  std::vector<MwSamples> got;
  std::vector<int64_t> arrivals;

  Host(std::string model, std::shared_ptr<BoardFeed> feed, DeliverySpec d = usb())
      : board(std::make_unique<MetaWearBoardEmulator>(specOf(model), feed, d)) {}
  static EmulatedBoardSpec specOf(const std::string& model) {
    EmulatedBoardSpec s;
    s.model_number = model;
    return s;
  }
  void send(const std::vector<MwPacket>& ps) {
    for (const MwPacket& p : ps) board->command(p.data.data(), p.size, t);
  }
  void run(int64_t until, int64_t step = 100'000) {
    std::vector<MwPacket> out;
    for (; t < until; t += step) {
      out.clear();
      board->advance(t, &out);
      for (const MwPacket& p : out) {
        MwSamples s;
        arrivals.push_back(t);
        if (codec.decode(p.data.data(), p.size, &s) == MwDecoded::kSamples) got.push_back(s);
      }
    }
  }
  void connect() {
    send(MetaWearCodec::discovery());
    run(t + 50 * kMs);
    ASSERT_TRUE(codec.discovered());
    send(codec.teardown());
  }
  void stream(const MwStreamConfig& c) {
    send(codec.configure(c));
    send(codec.start());
  }
};

/// Decoded samples of one sensor equal the feed's, in order, to half an LSB.
void expectRoundTrip(const Host& h, MwSamples::Sensor sensor, double resolution) {
  std::vector<std::array<double, 3>> dec;
  for (const MwSamples& s : h.got) {
    ASSERT_EQ(s.sensor, sensor);
    for (int i = 0; i < s.count; ++i) dec.push_back(s.xyz[size_t(i)]);
  }
  const auto& sent = h.board->sent();
  ASSERT_GT(dec.size(), 20u);
  ASSERT_GE(sent.size(), dec.size());
  ASSERT_LE(sent.size() - dec.size(), 2u);  // at most a packed notification being filled
  for (size_t i = 0; i < dec.size(); ++i) {
    const double* truth = sensor == MwSamples::Sensor::kAccel ? sent[i].accel
                          : sensor == MwSamples::Sensor::kGyro ? sent[i].gyro
                                                               : sent[i].mag;
    for (int a = 0; a < 3; ++a) ASSERT_NEAR(dec[i][size_t(a)], truth[a], resolution) << i;
  }
}

struct RoundTripCase {
  std::string model;
  bool packed;
};

class MwRoundTrip : public ::testing::TestWithParam<RoundTripCase> {};

TEST_P(MwRoundTrip, EveryAccelRange) {
  for (double range : {2.0, 4.0, 8.0, 16.0}) {
    SCOPED_TRACE(range);
    const double hz = GetParam().packed ? 400 : 100;
    auto feed = std::make_shared<GridFeed>(hz, 0, wave(0.95 * range * kStandardGravity, 0, 0));
    Host h(GetParam().model, feed);
    h.board->keepSent(true);
    h.connect();
    MwStreamConfig c = only(hz, 0, 0);
    c.accel_range_g = range;
    h.stream(c);
    EXPECT_EQ(h.codec.accelPacked(), GetParam().packed);
    h.run(h.t + 300 * kMs);
    expectRoundTrip(h, MwSamples::Sensor::kAccel,
                    0.5 * kStandardGravity / h.codec.accelLsbPerG() + 1e-12);
  }
}

TEST_P(MwRoundTrip, EveryGyroRange) {
  for (double range : {125.0, 250.0, 500.0, 1000.0, 2000.0}) {
    SCOPED_TRACE(range);
    const double hz = GetParam().packed ? 800 : 50;
    auto feed = std::make_shared<GridFeed>(hz, 0, wave(0, 0.95 * range * kDegToRad, 0));
    Host h(GetParam().model, feed);
    h.board->keepSent(true);
    h.connect();
    MwStreamConfig c = only(0, hz, 0);
    c.gyro_range_dps = range;
    h.stream(c);
    EXPECT_EQ(h.codec.gyroPacked(), GetParam().packed);
    h.run(h.t + 600 * kMs);
    expectRoundTrip(h, MwSamples::Sensor::kGyro,
                    0.5 * kDegToRad / h.codec.gyroLsbPerDps() + 1e-12);
  }
}

TEST_P(MwRoundTrip, Magnetometer) {
  auto feed = std::make_shared<GridFeed>(0, 25, wave(0, 0, 1500));
  Host h(GetParam().model, feed);
  h.board->keepSent(true);
  h.connect();
  MwStreamConfig c = only(0, 0, 25);
  c.packed_from_hz = GetParam().packed ? 25 : 200;
  h.stream(c);
  EXPECT_EQ(h.codec.magPacked(), GetParam().packed);
  h.run(h.t + 2000 * kMs);
  expectRoundTrip(h, MwSamples::Sensor::kMag, 0.5 / 16 + 1e-12);
}

INSTANTIATE_TEST_SUITE_P(Chips, MwRoundTrip,
                         ::testing::Values(RoundTripCase{"5", false}, RoundTripCase{"5", true},
                                           RoundTripCase{"8", false}, RoundTripCase{"8", true}),
                         [](const auto& i) {
                           return std::string(i.param.model == "5" ? "Bmi160" : "Bmi270") +
                                  (i.param.packed ? "Packed" : "Single");
                         });

TEST(MwEmulator, SaturatesAtTheRangeLimitsLikeTheChip) {
  const double g = kStandardGravity;
  auto feed = std::make_shared<GridFeed>(100, 0, [&](int64_t t, BoardFeedSample* s) {
    const double sign = (t / (10 * kMs)) % 2 ? -1 : 1;
    s->accel[0] = sign * 5 * g, s->accel[1] = sign * 1.999 * g, s->accel[2] = 0;
    s->gyro[0] = sign * 2100 * kDegToRad;  // beyond ±2000, and 2000 * 16.4 > 32767
  });
  Host h("5", feed);
  h.connect();
  MwStreamConfig c = only(100, 100, 0);
  c.accel_range_g = 2;
  c.gyro_range_dps = 2000;
  h.stream(c);
  h.run(h.t + 200 * kMs);
  int pos = 0, neg = 0;
  for (const MwSamples& s : h.got) {
    const double x = s.xyz[0][0];
    if (s.sensor == MwSamples::Sensor::kAccel) {
      ASSERT_TRUE(x == 32767 * g / 16384 || x == -32768 * g / 16384) << x;
      EXPECT_NEAR(std::fabs(s.xyz[0][1]), 1.999 * g, 0.5 * g / 16384);
      (x > 0 ? pos : neg)++;
    } else {
      ASSERT_TRUE(x == 32767 * kDegToRad / 16.4 || x == -32768 * kDegToRad / 16.4) << x;
    }
  }
  EXPECT_GT(pos, 5);
  EXPECT_GT(neg, 5);
}

TEST(MwEmulator, SampleAndHoldAtAnotherRateThanTheFeed) {
  for (double hz : {50.0, 400.0}) {  // the feed runs at 200 Hz
    SCOPED_TRACE(hz);
    auto feed = std::make_shared<GridFeed>(200, 0, wave(10, 0, 0));
    Host h("5", feed);
    h.board->keepSent(true);
    h.connect();
    h.stream(only(hz, 0, 0));
    const int64_t t0 = h.t;
    h.run(t0 + 1000 * kMs);
    const double n = double(h.board->sent().size());
    EXPECT_NEAR(n, hz, hz * 0.03 + 3);
    // Every sample sent is a feed sample, held: times are on the feed's grid.
    for (const BoardFeedSample& s : h.board->sent()) ASSERT_EQ(s.t_ns % (5 * kMs), 0);
    expectRoundTrip(h, MwSamples::Sensor::kAccel, 0.5 * kStandardGravity / 4096 + 1e-12);
  }
}

// ---- delivery ----

DeliverySpec ble(uint64_t seed = 7) {
  DeliverySpec d;
  d.interval_ns = 7'500'000;
  d.jitter_ns = 1'000'000;
  d.max_per_event = 6;
  d.seed = seed;
  return d;
}

TEST(MwEmulator, NotificationsLeaveAtConnectionEventsInBoundedBursts) {
  auto feed = std::make_shared<GridFeed>(200, 0, wave(5, 1, 0));
  Host h("5", feed, ble());
  h.connect();
  h.stream(only(200, 200, 0));  // packed: ~133 notifications/s
  h.arrivals.clear();
  h.run(h.t + 1000 * kMs, 50'000);
  ASSERT_GT(h.arrivals.size(), 100u);
  std::map<int64_t, int> per_event;
  for (int64_t t : h.arrivals) {
    const int64_t phase = t % 7'500'000;
    ASSERT_LE(phase, 1'000'000 + 50'000) << t;  // at an event, within the jitter
    per_event[t / 7'500'000]++;
  }
  for (auto& [e, n] : per_event) ASSERT_LE(n, 6);
  EXPECT_EQ(h.board->counters().lost, 0u);
}

TEST(MwEmulator, AStallHoldsTheQueueThenItDrainsInBursts) {
  auto feed = std::make_shared<GridFeed>(100, 0, wave(5, 0, 0));
  Host h("5", feed, ble());
  h.connect();
  h.stream(only(100, 0, 0));
  h.run(h.t + 200 * kMs);
  const int64_t s0 = h.t;
  h.board->stall(s0, 80 * kMs);
  h.arrivals.clear();
  h.run(s0 + 300 * kMs, 50'000);
  ASSERT_FALSE(h.arrivals.empty());
  EXPECT_GE(h.arrivals.front(), s0 + 80 * kMs);
  std::map<int64_t, int> per_time;
  for (int64_t t : h.arrivals) per_time[t]++;
  EXPECT_EQ(per_time.begin()->second, 6);  // ~8 queued: the first event after it is full
  EXPECT_EQ(h.board->counters().lost, 0u);
  EXPECT_EQ(h.board->counters().stalls, 1u);
}

TEST(MwEmulator, AFullQueueLosesTheOldestAndCountsThem) {
  auto feed = std::make_shared<GridFeed>(100, 0, wave(5, 0, 0));
  DeliverySpec d = ble();
  d.queue_capacity = 8;
  Host h("5", feed, d);
  h.board->keepSent(true);
  h.connect();
  h.stream(only(100, 0, 0));
  h.run(h.t + 100 * kMs);
  h.board->stall(h.t, 500 * kMs);
  h.run(h.t + 1000 * kMs);
  h.send(h.codec.stop());
  h.run(h.t + 100 * kMs);  // drain
  const auto& k = h.board->counters();
  EXPECT_GT(k.lost, 35u);
  EXPECT_EQ(h.got.size() + k.lost, k.samples_encoded);  // nothing else is missing
  // The survivors of the stall are the newest: decoded values skip the lost ones.
  EXPECT_LT(h.got.size(), h.board->sent().size());
}

TEST(MwEmulator, PoissonStallsAreDeterministicForASeed) {
  auto run = [](uint64_t seed) {
    auto feed = std::make_shared<GridFeed>(200, 0, wave(5, 0, 0));
    DeliverySpec d = ble(seed);
    d.stall_per_s = 3;
    Host h("8", feed, d);
    h.connect();
    h.stream(only(200, 0, 0));
    h.arrivals.clear();
    h.run(h.t + 3000 * kMs, 250'000);
    EXPECT_GT(h.board->counters().stalls, 2u);
    return h.arrivals;
  };
  const auto a = run(11), b = run(11), c = run(12);
  EXPECT_EQ(a, b);
  EXPECT_NE(a, c);
}

TEST(MwEmulator, GarbageIsCountedByTheCodecNeverDecoded) {
  auto feed = std::make_shared<GridFeed>(100, 0, wave(5, 0, 0));
  Host h("5", feed, ble());
  h.connect();
  h.stream(only(100, 0, 0));
  h.run(h.t + 100 * kMs);
  const MwCodecCounters before = h.codec.counters();
  const size_t samples = h.got.size();
  h.board->injectGarbage(40);
  h.run(h.t + 200 * kMs);
  const MwCodecCounters& k = h.codec.counters();
  EXPECT_EQ((k.unknown - before.unknown) + (k.malformed - before.malformed), 40u);
  EXPECT_EQ(h.got.size() - samples, k.samples - before.samples);
}

TEST(MwEmulator, DisconnectLeavesSensorsRunningUntilATeardown) {
  auto feed = std::make_shared<GridFeed>(100, 0, wave(5, 0, 0));
  Host h("5", feed);
  h.connect();
  h.stream(only(100, 0, 0));
  h.run(h.t + 100 * kMs);
  ASSERT_FALSE(h.got.empty());
  h.board->disconnect();
  EXPECT_TRUE(h.board->streaming());
  h.got.clear();
  h.run(h.t + 100 * kMs);
  EXPECT_TRUE(h.got.empty());  // running, but nobody subscribed
  MetaWearCodec fresh;
  h.codec = fresh;
  h.connect();  // discovery + tear-down
  EXPECT_FALSE(h.board->streaming());
  EXPECT_EQ(h.board->counters().bad_commands, 0u);
}

TEST(MwEmulator, BadCommandsAreCountedNotObeyed) {
  auto feed = std::make_shared<GridFeed>(100, 0, wave(5, 0, 0));
  EmulatedBoardSpec spec;
  spec.has_mag = false;
  MetaWearBoardEmulator b(spec, feed, usb());
  const std::vector<MwPacket> bad =
      P({{0x03}, {0x03, 0x03, 0x28}, {0x03, 0x03, 0x28, 0x04}, {0x03, 0x03, 0x2D, 0x05},
         {0x13, 0x03, 0x25, 0x00}, {0x13, 0x03, 0x28, 0x05}, {0x15, 0x01, 0x01}, {0x42, 0x01},
         {0x03, 0x05, 0x01}, {0x03, 0x01, 0x07}, {0x11, 0x09, 0x06, 0x00}});
  for (const MwPacket& p : bad) b.command(p.data.data(), p.size, 1000);
  b.command(nullptr, 0, 1000);
  EXPECT_EQ(b.counters().bad_commands, bad.size() + 1);
  EXPECT_FALSE(b.streaming());
  std::vector<MwPacket> out;
  b.advance(2000, &out);
  EXPECT_TRUE(out.empty());
}

TEST(MwEmulator, DiscoveryRepliesAsTheModel) {
  for (const char* model : {"5", "8"}) {
    auto feed = std::make_shared<GridFeed>(100, 0, wave(5, 0, 0));
    Host h(model, feed);
    h.connect();
    const MwBoardModules& m = h.codec.modules();
    const bool mms = std::string(model) == "8";
    EXPECT_EQ(m.accelChip(), mms ? AccelChip::kBmi270 : AccelChip::kBmi160);
    EXPECT_EQ(m.gyroChip(), mms ? GyroChip::kBmi270 : GyroChip::kBmi160);
    EXPECT_GE(m.of(MwModule::kAccel).rev, 1);
    EXPECT_GE(m.of(MwModule::kGyro).rev, 1);
    EXPECT_EQ(m.of(MwModule::kMag).rev, 2);
    EXPECT_EQ(h.board->modelNumber(), model);
  }
  EXPECT_EQ(metaMotionModelName("8"), "MetaMotion S");
  EXPECT_EQ(metaMotionModelName("5"), "MetaMotion R/RL");
  EXPECT_EQ(metaMotionModelName("3"), "model 3");
}

TEST(MwEmulator, NextEventIsIdleUntilSomethingIsDue) {
  auto feed = std::make_shared<GridFeed>(100, 0, wave(5, 0, 0));
  MetaWearBoardEmulator b(EmulatedBoardSpec{}, feed, ble());
  EXPECT_EQ(b.nextEventNs(), INT64_MAX);
  const uint8_t disc[] = {0x03, 0x80};
  b.command(disc, 2, 1 * kMs);
  const int64_t next = b.nextEventNs();
  EXPECT_GT(next, 1 * kMs);
  EXPECT_LE(next, 1 * kMs + 7'500'000 + 1'000'000);
  std::vector<MwPacket> out;
  b.advance(next, &out);
  ASSERT_EQ(out.size(), 1u);
  EXPECT_EQ(hex(out), hex(P({{0x03, 0x80, 0x01, 0x01}})));
  EXPECT_EQ(b.nextEventNs(), INT64_MAX);
}

}  // namespace
}  // namespace trocar
