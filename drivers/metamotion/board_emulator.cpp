#include "drivers/metamotion/board_emulator.h"

#include <algorithm>
#include <array>
#include <climits>
#include <cmath>

namespace trocar {
namespace {

// Protocol facts as in metawear_codec.cpp (sources: /work/shared/reference/metawear-protocol.md,
// MetaWear-SDK-Cpp src/metawear/sensor/cpp/*_register.h).
constexpr uint8_t kAcc = 0x03, kGyro = 0x13, kMag = 0x15, kSettings = 0x11;
constexpr uint8_t kDataProcessor = 0x09, kEvent = 0x0A, kLogging = 0x0B, kDebug = 0xFE;
constexpr uint8_t kInfo = 0x80;
constexpr uint8_t kPower = 0x01, kIntEnable = 0x02, kConfig = 0x03, kMagReps = 0x04;
constexpr double kPi = 3.14159265358979323846;
/// Logging tick: 48 / 32768 s (MetaWear-SDK-Cpp src/metawear/core/cpp/logging.cpp TICK_TIME_STEP).
constexpr double kTicksPerNs = 32768.0 / 48.0 / 1e9;
/// BMM150 output data rates by code (magnetometer_bmm150.h MblMwMagBmm150Odr).
constexpr double kMagHz[8] = {10, 2, 6, 8, 15, 20, 25, 30};

struct ModuleReply {
  uint8_t id;
  uint8_t impl, rev;
  std::vector<uint8_t> extra;
};

/// What a MetaMotion R/RL ("5") or S ("8") reports in discovery. Revisions are the lowest with
/// everything trocar uses (packed data, mag suspend); extra bytes as the firmware sends some.
std::vector<ModuleReply> modulesOf(const EmulatedBoardSpec& s) {
  const bool mms = s.model_number == "8";
  std::vector<ModuleReply> m = {
      {0x01, 0, 0, {}},          {0x02, 0, 1, {}},       {0x04, 1, 0, {0x00, 0x03, 0x01, 0x02}},
      {0x05, 0, 2, {}},          {kDataProcessor, 0, 3, {0x1C}},
      {kEvent, 0, 0, {0x1C}},    {kLogging, 0, 2, {0x08, 0x80, 0x2B, 0x00, 0x00}},
      {0x0C, 0, 0, {0x08}},      {0x0D, 0, 1, {}},       {0x0F, 0, 2, {0x08}},
      {kSettings, 0, s.settings_rev, {0x03}},
      {0x12, 0, 0, {}},          {kDebug, 0, 3, {}},     {0x19, 0, 2, {0x03, 0x00, 0x06, 0x00}},
      {kAcc, uint8_t(mms ? 4 : 1), 1, {}},  // BMI270 / BMI160
      {kGyro, uint8_t(mms ? 1 : 0), 1, {}},
  };
  if (!mms) m.push_back({0x14, 0, 0, {}});  // LTR-329 ambient light: MMR only
  if (s.has_mag) m.push_back({kMag, 0, 2, {}});
  return m;
}

int16_t quantize(double v) {
  if (std::isnan(v)) return 0;
  return static_cast<int16_t>(std::lround(std::clamp(v, -32768.0, 32767.0)));
}

}  // namespace

struct MetaWearBoardEmulator::Impl {
  /// One sensor's board-side state: what the host configured and what is being streamed.
  struct Sensor {
    uint8_t module = 0, data_reg = 0, packed_reg = 0;
    bool present = false, packed_offered = false;
    bool powered = false, interrupt = false, sub_single = false, sub_packed = false;
    double hz = 100.0, lsb_per_unit = 1.0;  // LSB per g, per °/s, per µT
    int64_t start_ns = 0, t0_ns = 0, k = 0;  // sample grid: t0 + k / hz, from the first feed
    bool grid_started = false;               //   sample at or after start_ns
    MwPacket pack;                           // packed notification being filled
    int npack = 0;
    bool running() const { return present && powered && interrupt; }
    bool subscribed() const { return sub_single || sub_packed; }
  };
  struct Queued {
    int64_t ready_ns;
    MwPacket p;
  };

  Impl(MetaWearBoardEmulator& self, std::shared_ptr<BoardFeed> feed, DeliverySpec d);
  void run(int64_t now);
  void generate(int64_t now);
  void onFeed(Sensor& s, const BoardFeedSample& f, const BoardFeedSample* prev);
  void emitDue(Sensor& s, const BoardFeedSample* latest, int64_t limit_ns);
  void encode(Sensor& s, const BoardFeedSample& f, int64_t ready_ns);
  void deliver(int64_t now);
  void deliverImmediate(int64_t now);
  void admit(int64_t t);
  void push(const Queued& q);
  void startClock(int64_t now);
  void scheduleNextEvent();
  void beginStalls(int64_t t);
  bool handle(const uint8_t* d, size_t n);
  bool handleSensor(Sensor& s, const uint8_t* d, size_t n);
  bool configureAccel(const uint8_t* d, size_t n);
  bool configureGyro(const uint8_t* d, size_t n);
  bool handleMag(const uint8_t* d, size_t n);
  void reply(std::initializer_list<uint8_t> bytes);
  void replyDiscovery(uint8_t mod);
  void resetSensors();
  void forgetHost();
  void garbage(int n);
  int64_t nextDueNs(const Sensor& s) const;
  static int64_t tolNs(const Sensor& s);

  MetaWearBoardEmulator& self;
  std::shared_ptr<BoardFeed> feed;
  DeliverySpec d;
  std::mt19937_64 rng, garbage_rng;
  std::vector<ModuleReply> modules;
  bool bmi270 = false;
  Sensor acc, gyro, mag;
  BoardFeedSample latest_imu, latest_mag;
  bool have_imu = false, have_mag = false;

  bool clock_started = false;
  int64_t now_ns = 0, feed_ns = 0;
  std::vector<BoardFeedSample> feed_buf;
  std::deque<Queued> pending;  // produced, waiting for the timeline to reach their ready time
  std::deque<Queued> queue;    // on the board, waiting for a connection event
  std::vector<MwPacket> outbox;
  int64_t next_grid_ns = 0, next_event_ns = 0;
  int64_t next_stall_ns = INT64_MAX, stall_until_ns = INT64_MIN;
};

MetaWearBoardEmulator::Impl::Impl(MetaWearBoardEmulator& s, std::shared_ptr<BoardFeed> f,
                                  DeliverySpec dl)
    : self(s), feed(std::move(f)), d(dl), rng(dl.seed), garbage_rng(dl.seed ^ 0x9E3779B97F4A7C15ull) {
  modules = modulesOf(self.spec_);
  bmi270 = self.spec_.model_number == "8";
  acc.module = kAcc;
  acc.data_reg = 0x04;
  acc.packed_reg = bmi270 ? 0x05 : 0x1C;  // BMI270 / BMI160 packed (accelerometer_bosch_register.h)
  gyro.module = kGyro;
  gyro.data_reg = bmi270 ? 0x04 : 0x05;   // gyro_bosch_register.h
  gyro.packed_reg = bmi270 ? 0x05 : 0x07;
  mag.module = kMag;
  mag.data_reg = 0x05;
  mag.packed_reg = 0x09;  // magnetometer_bmm150_register.h
  acc.present = gyro.present = true;
  mag.present = self.spec_.has_mag;
  acc.packed_offered = gyro.packed_offered = mag.packed_offered = true;  // all rev 1+
  resetSensors();
}

void MetaWearBoardEmulator::Impl::resetSensors() {
  for (Sensor* s : {&acc, &gyro, &mag}) {
    s->powered = s->interrupt = s->sub_single = s->sub_packed = false;
    s->grid_started = false;
    s->npack = 0;
  }
  // Power-on defaults (accelerometer_bosch.cpp BMI160/BMI270_DEFAULT_CONFIG: 100 Hz, ±2g /
  // ±8g; gyro_bosch.cpp: 100 Hz, ±2000 °/s; BMM150 10 Hz).
  acc.hz = 100.0;
  acc.lsb_per_unit = bmi270 ? 4096.0 : 16384.0;
  gyro.hz = 100.0;
  gyro.lsb_per_unit = 16.4;
  mag.hz = 10.0;
  mag.lsb_per_unit = 16.0;
}

// ---- time: samples, then connection events ----

void MetaWearBoardEmulator::Impl::startClock(int64_t now) {
  clock_started = true;
  now_ns = feed_ns = now;
  if (d.interval_ns > 0) {
    next_grid_ns = (now / d.interval_ns + 1) * d.interval_ns;
    std::uniform_int_distribution<int64_t> jitter(0, std::max<int64_t>(0, d.jitter_ns));
    next_event_ns = next_grid_ns + jitter(rng);
    if (d.stall_per_s > 0)
      next_stall_ns = now + int64_t(std::exponential_distribution<double>(d.stall_per_s)(rng) * 1e9);
  }
}

void MetaWearBoardEmulator::Impl::run(int64_t now) {
  if (!clock_started) startClock(now);
  now = std::max(now, now_ns);
  generate(now);
  deliver(now);
  now_ns = now;
}

int64_t MetaWearBoardEmulator::Impl::nextDueNs(const Sensor& s) const {
  return s.t0_ns + std::llround(double(s.k) * 1e9 / s.hz);
}

/// A due time takes the latest feed sample up to a little after it, so a feed on the same grid
/// passes through sample for sample despite rounding.
int64_t MetaWearBoardEmulator::Impl::tolNs(const Sensor& s) {
  return std::min<int64_t>(int64_t(1e9 / s.hz / 8), 20'000);
}

void MetaWearBoardEmulator::Impl::generate(int64_t now) {
  if (now <= feed_ns) return;
  feed_buf.clear();
  if (feed) feed->between(feed_ns, now, &feed_buf);
  feed_ns = now;
  const size_t first_new = pending.size();
  for (const BoardFeedSample& f : feed_buf) {
    if (f.kind == BoardFeedSample::Kind::kImu) {
      onFeed(acc, f, have_imu ? &latest_imu : nullptr);
      onFeed(gyro, f, have_imu ? &latest_imu : nullptr);
      latest_imu = f;
      have_imu = true;
    } else {
      onFeed(mag, f, have_mag ? &latest_mag : nullptr);
      latest_mag = f;
      have_mag = true;
    }
  }
  emitDue(acc, have_imu ? &latest_imu : nullptr, now);
  emitDue(gyro, have_imu ? &latest_imu : nullptr, now);
  emitDue(mag, have_mag ? &latest_mag : nullptr, now);
  std::stable_sort(pending.begin() + long(first_new), pending.end(),
                   [](const Queued& a, const Queued& b) { return a.ready_ns < b.ready_ns; });
}

void MetaWearBoardEmulator::Impl::onFeed(Sensor& s, const BoardFeedSample& f,
                                         const BoardFeedSample* prev) {
  if (!s.running()) return;
  if (!s.grid_started) {
    if (f.t_ns < s.start_ns) return;
    s.grid_started = true;
    s.t0_ns = f.t_ns;
    s.k = 0;
  }
  emitDue(s, prev, f.t_ns);  // due times before f hold the previous sample
}

void MetaWearBoardEmulator::Impl::emitDue(Sensor& s, const BoardFeedSample* latest,
                                          int64_t limit_ns) {
  if (!s.running() || !s.grid_started) return;
  for (int64_t due = nextDueNs(s); due + tolNs(s) < limit_ns; due = nextDueNs(s)) {
    if (latest) encode(s, *latest, std::max(due, latest->t_ns));
    ++s.k;
  }
}

void MetaWearBoardEmulator::Impl::encode(Sensor& s, const BoardFeedSample& f, int64_t ready_ns) {
  if (!s.subscribed()) return;  // running unheard, as after a disconnect
  const double* v = s.module == kAcc ? f.accel : s.module == kGyro ? f.gyro : f.mag;
  const double to_unit = s.module == kAcc    ? 1.0 / kStandardGravity
                         : s.module == kGyro ? 180.0 / kPi
                                             : 1.0;
  ++self.counters_.samples_encoded;
  if (self.keep_sent_) self.sent_.push_back(f);
  MwPacket single;
  MwPacket& p = s.sub_packed ? s.pack : single;
  const int slot = s.sub_packed ? s.npack : 0;
  for (int a = 0; a < 3; ++a) {
    const uint16_t q = uint16_t(quantize(v[a] * to_unit * s.lsb_per_unit));
    p.data[size_t(2 + 6 * slot + 2 * a)] = uint8_t(q & 0xFF);
    p.data[size_t(3 + 6 * slot + 2 * a)] = uint8_t(q >> 8);
  }
  p.data[0] = s.module;
  if (!s.sub_packed) {
    p.data[1] = s.data_reg;
    p.size = 8;
    pending.push_back({ready_ns, p});
  } else if (++s.npack == 3) {
    p.data[1] = s.packed_reg;
    p.size = 20;
    pending.push_back({ready_ns, p});
    s.npack = 0;
  }
}

void MetaWearBoardEmulator::Impl::push(const Queued& q) {
  if (queue.size() >= std::max<size_t>(1, d.queue_capacity)) {
    const uint8_t size = queue.front().p.size;  // a sample is 6 bytes after module, register
    self.counters_.lost_samples += size >= 8 ? static_cast<uint64_t>((size - 2) / 6) : 0;
    queue.pop_front();  // the board's buffer overwrites its oldest notification
    ++self.counters_.lost;
  }
  queue.push_back(q);
}

void MetaWearBoardEmulator::Impl::admit(int64_t t) {
  while (!pending.empty() && pending.front().ready_ns <= t) {
    push(pending.front());
    pending.pop_front();
  }
}

void MetaWearBoardEmulator::Impl::beginStalls(int64_t t) {
  while (next_stall_ns <= t) {
    std::uniform_int_distribution<int64_t> len(d.stall_min_ns, std::max(d.stall_min_ns, d.stall_max_ns));
    stall_until_ns = std::max(stall_until_ns, next_stall_ns + len(rng));
    ++self.counters_.stalls;
    next_stall_ns += std::max<int64_t>(
        1, int64_t(std::exponential_distribution<double>(d.stall_per_s)(rng) * 1e9));
  }
}

void MetaWearBoardEmulator::Impl::scheduleNextEvent() {
  next_grid_ns += d.interval_ns;
  std::uniform_int_distribution<int64_t> jitter(0, std::max<int64_t>(0, d.jitter_ns));
  next_event_ns = next_grid_ns + jitter(rng);
}

void MetaWearBoardEmulator::Impl::deliver(int64_t now) {
  if (d.interval_ns <= 0) return deliverImmediate(now);
  while (next_event_ns <= now) {
    const int64_t e = next_event_ns;
    admit(e);
    beginStalls(next_grid_ns);
    if (e >= stall_until_ns) {
      for (int i = 0; i < d.max_per_event && !queue.empty(); ++i) {
        outbox.push_back(queue.front().p);
        queue.pop_front();
        ++self.counters_.notifications;
      }
    }
    scheduleNextEvent();
  }
  admit(now);
}

/// USB: no connection events; a stall holds notifications on the board until it ends.
void MetaWearBoardEmulator::Impl::deliverImmediate(int64_t now) {
  auto flush = [this] {
    for (const Queued& q : queue) outbox.push_back(q.p);
    self.counters_.notifications += queue.size();
    queue.clear();
  };
  while (!pending.empty() && pending.front().ready_ns <= now) {
    const Queued q = pending.front();
    pending.pop_front();
    if (q.ready_ns < stall_until_ns) {
      push(q);
    } else {
      flush();
      outbox.push_back(q.p);
      ++self.counters_.notifications;
    }
  }
  if (now >= stall_until_ns) flush();
}

// ---- commands ----

void MetaWearBoardEmulator::Impl::reply(std::initializer_list<uint8_t> bytes) {
  pending.push_back({now_ns, MwPacket::of(bytes)});
}

void MetaWearBoardEmulator::Impl::replyDiscovery(uint8_t mod) {
  MwPacket p = MwPacket::of({mod, kInfo});
  for (const ModuleReply& m : modules) {
    if (m.id != mod) continue;
    p.data[2] = m.impl;
    p.data[3] = m.rev;
    std::copy(m.extra.begin(), m.extra.end(), p.data.begin() + 4);
    p.size = uint8_t(4 + m.extra.size());
  }
  pending.push_back({now_ns, p});
}

bool MetaWearBoardEmulator::Impl::handle(const uint8_t* b, size_t n) {
  if (!b || n < 2 || n > 20) return false;
  const uint8_t mod = b[0], reg = b[1];
  if (reg == kInfo && n == 2) {
    replyDiscovery(mod);
    return true;
  }
  switch (mod) {
    case kAcc: return handleSensor(acc, b, n) || configureAccel(b, n);
    case kGyro: return handleSensor(gyro, b, n) || configureGyro(b, n);
    case kMag: return mag.present && (handleSensor(mag, b, n) || handleMag(b, n));
    case kSettings: {
      // Connection parameters: min, max (1.25 ms units, 6 ... 3200), latency, timeout.
      if (self.spec_.settings_rev < 1 || reg != 0x09 || n != 10) return false;
      const int lo = b[2] | b[3] << 8, hi = b[4] | b[5] << 8;
      return lo >= 6 && hi >= lo && hi <= 3200;
    }
    case kDataProcessor: return reg == 0x08 && n == 2;  // remove all processors
    case kEvent: return reg == 0x05 && n == 2;          // remove all events
    case kLogging:
      if (reg == 0x0A && n == 2) return true;           // remove all loggers
      if (reg == 0x84 && n == 2) {                      // read the tick: tick u32, reset uid
        const uint32_t t = uint32_t(int64_t(double(now_ns) * kTicksPerNs));
        reply({kLogging, 0x84, uint8_t(t), uint8_t(t >> 8), uint8_t(t >> 16), uint8_t(t >> 24), 0});
        return true;
      }
      return false;
    case kDebug:
      if (n != 2 || (reg != 0x01 && reg != 0x06)) return false;
      if (reg == 0x01) resetSensors();  // reset; 0x06: USB disconnect
      forgetHost();
      return true;
    default: return false;
  }
}

/// Power, data interrupt and subscriptions, alike on the three sensors.
bool MetaWearBoardEmulator::Impl::handleSensor(Sensor& s, const uint8_t* b, size_t n) {
  const uint8_t reg = b[1];
  if (reg == kPower && n == 3 && b[2] <= 2) {  // 0 stop, 1 start, 2 suspend / BMI270 low power
    const bool on = b[2] != 0;
    if (on && !s.powered) {
      s.start_ns = now_ns;
      s.grid_started = false;
    }
    s.powered = on;
    s.npack = 0;
    return true;
  }
  if (reg == kIntEnable && n == 4 && (b[2] | b[3]) == 1) {  // [1,0] enable, [0,1] disable
    s.interrupt = b[2] == 1;
    return true;
  }
  const bool data = reg == s.data_reg, packed = reg == s.packed_reg && s.packed_offered;
  if ((data || packed) && n == 3 && b[2] <= 1) {
    (data ? s.sub_single : s.sub_packed) = b[2] == 1;
    s.npack = 0;
    return true;
  }
  return false;
}

bool MetaWearBoardEmulator::Impl::configureAccel(const uint8_t* b, size_t n) {
  if (b[1] != kConfig || n != 4) return false;
  const int odr = b[2] & 0x0F;  // 1 = 0.78125 Hz ... 0xC = 1600 Hz
  int range = -1;
  constexpr uint8_t kBmi160Ranges[4] = {0x3, 0x5, 0x8, 0xC};
  for (int i = 0; i < 4; ++i)
    if (b[3] == (bmi270 ? uint8_t(i) : kBmi160Ranges[i])) range = i;
  if (odr < 1 || odr > 0xC || range < 0) return false;
  acc.hz = 1600.0 / double(1 << (0xC - odr));
  acc.lsb_per_unit = 16384.0 / double(1 << range);
  acc.grid_started = false;
  acc.start_ns = now_ns;
  acc.npack = 0;
  return true;
}

bool MetaWearBoardEmulator::Impl::configureGyro(const uint8_t* b, size_t n) {
  if (b[1] != kConfig || n != 4) return false;
  const int odr = b[2] & 0x0F;  // 6 = 25 Hz ... 0xD = 3200 Hz
  if (odr < 6 || odr > 0xD || b[3] > 4) return false;
  gyro.hz = 3200.0 / double(1 << (0xD - odr));
  gyro.lsb_per_unit = 16.4 * double(1 << b[3]);  // 0 = ±2000 °/s ... 4 = ±125 °/s
  gyro.grid_started = false;
  gyro.start_ns = now_ns;
  gyro.npack = 0;
  return true;
}

bool MetaWearBoardEmulator::Impl::handleMag(const uint8_t* b, size_t n) {
  if (b[1] == kConfig && n == 3 && b[2] < 8) {
    mag.hz = kMagHz[b[2]];
    mag.grid_started = false;
    mag.start_ns = now_ns;
    mag.npack = 0;
    return true;
  }
  return b[1] == kMagReps && n == 4;  // repetitions change noise, not the stream
}

/// A connection ends: subscriptions and undelivered notifications go; the sensors run on.
void MetaWearBoardEmulator::Impl::forgetHost() {
  for (Sensor* s : {&acc, &gyro, &mag}) {
    s->sub_single = s->sub_packed = false;
    s->npack = 0;
  }
  pending.clear();
  queue.clear();
  outbox.clear();
  stall_until_ns = INT64_MIN;
}

/// Half unknown modules, half accelerometer data of a wrong length.
void MetaWearBoardEmulator::Impl::garbage(int n) {
  std::uniform_int_distribution<int> byte(0, 255), unknown_mod(0x20, 0xFD), len(3, 20);
  for (int i = 0; i < n; ++i) {
    MwPacket p;
    p.size = uint8_t(len(garbage_rng));
    if (i % 2 == 0) {
      p.data[0] = uint8_t(unknown_mod(garbage_rng));
      p.data[1] = uint8_t(byte(garbage_rng));
    } else {
      if (p.size == 8) p.size = 9;
      p.data[0] = kAcc;
      p.data[1] = 0x04;
    }
    for (size_t j = 2; j < p.size; ++j) p.data[j] = uint8_t(byte(garbage_rng));
    pending.push_back({now_ns, p});
  }
}

// ---- the public face ----

MetaWearBoardEmulator::MetaWearBoardEmulator(EmulatedBoardSpec spec,
                                             std::shared_ptr<BoardFeed> feed,
                                             DeliverySpec delivery)
    : spec_(std::move(spec)) {
  impl_ = std::make_unique<Impl>(*this, std::move(feed), delivery);
}

MetaWearBoardEmulator::~MetaWearBoardEmulator() = default;

void MetaWearBoardEmulator::command(const uint8_t* data, size_t size, int64_t now_ns) {
  impl_->run(now_ns);
  ++counters_.commands;
  if (!impl_->handle(data, size)) ++counters_.bad_commands;
  if (impl_->d.interval_ns <= 0) impl_->deliverImmediate(impl_->now_ns);
}

void MetaWearBoardEmulator::advance(int64_t now_ns, std::vector<MwPacket>* out) {
  impl_->run(now_ns);
  if (out) out->insert(out->end(), impl_->outbox.begin(), impl_->outbox.end());
  impl_->outbox.clear();
}

int64_t MetaWearBoardEmulator::nextEventNs() const {
  const Impl& m = *impl_;
  if (!m.outbox.empty()) return m.now_ns;
  bool heard = false;
  int64_t due = INT64_MAX;
  for (const Impl::Sensor* s : {&m.acc, &m.gyro, &m.mag}) {
    if (!s->running() || !s->subscribed()) continue;
    heard = true;
    if (s->grid_started) due = std::min(due, m.nextDueNs(*s) + Impl::tolNs(*s) + 1);
  }
  if (m.d.interval_ns <= 0) {
    if (!m.queue.empty()) return std::max(m.stall_until_ns, m.now_ns);
    if (!m.pending.empty()) return m.now_ns;
    return heard ? std::max(m.now_ns + 1, std::min(due, m.now_ns + 1'000'000)) : INT64_MAX;
  }
  if (m.queue.empty() && m.pending.empty() && !heard) return INT64_MAX;
  return std::max(m.next_event_ns, m.stall_until_ns);
}

void MetaWearBoardEmulator::stall(int64_t now_ns, int64_t ns) {
  impl_->run(now_ns);
  impl_->stall_until_ns = std::max(impl_->stall_until_ns, impl_->now_ns + ns);
  ++counters_.stalls;
}

void MetaWearBoardEmulator::injectGarbage(int n) {
  impl_->garbage(n);
  if (impl_->d.interval_ns <= 0) impl_->deliverImmediate(impl_->now_ns);
}

void MetaWearBoardEmulator::disconnect() { impl_->forgetHost(); }

bool MetaWearBoardEmulator::streaming() const {
  const Impl& m = *impl_;
  return m.acc.running() || m.gyro.running() || m.mag.running();
}

}  // namespace trocar
