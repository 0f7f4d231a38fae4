#include "drivers/metamotion/metamotion_board.h"

#include <fmt/format.h>
#include <spdlog/spdlog.h>

#include <algorithm>
#include <stdexcept>

#include "core/rt/clock.h"

namespace trocar {
namespace {

DejitterOptions dejitter(double rate_hz) {
  DejitterOptions o;
  o.rate_hz = rate_hz > 0 ? rate_hz : 1.0;
  return o;
}

Eigen::Vector3d vec(const std::array<double, 3>& v) { return {v[0], v[1], v[2]}; }

}  // namespace

MetaMotionSession::MetaMotionSession(const MetaMotionBoardConfig& config)
    : config_(config),
      gyro_dj_(dejitter(config.stream.gyro_hz)),
      accel_dj_(dejitter(config.stream.accel_hz)),
      mag_dj_(dejitter(config.stream.mag_hz)) {}

void MetaMotionSession::send(MetaWearLink& link, const std::vector<MwPacket>& packets) {
  for (const MwPacket& p : packets) link.write(p.data.data(), p.size);
}

// Discovery replies come back in any order, between whatever an earlier connection left
// streaming (decoded as kOther until configure()).
void MetaMotionSession::discover(MetaWearLink& link) {
  send(link, MetaWearCodec::discovery());
  const int64_t deadline = monotonicNs() + int64_t{config_.reply_timeout_ms} * 1'000'000;
  LinkPacket p;
  MwSamples ignored;
  while (!codec_.discovered()) {
    const int64_t left_ms = (deadline - monotonicNs()) / 1'000'000;
    if (left_ms <= 0)
      throw LinkError(LinkFault::kTimeout,
                      fmt::format("no reply to module discovery within {} ms: is it a MetaWear "
                                  "board, and is its firmware 1.3 or later?",
                                  config_.reply_timeout_ms));
    if (link.read(&p, static_cast<int>(left_ms))) codec_.decode(p.data, p.size, &ignored);
  }
}

BoardIdentity MetaMotionSession::setUp(MetaWearLink& link) {
  codec_ = MetaWearCodec{};
  gyro_dj_.reset();
  accel_dj_.reset();
  mag_dj_.reset();
  have_accel_ = false;
  discover(link);
  const MwBoardModules& m = codec_.modules();
  const MwStreamConfig& c = config_.stream;
  if (c.gyro_hz > 0 && m.gyroChip() == GyroChip::kNone)
    throw LinkError(LinkFault::kProtocol, "the board has no gyroscope (module 0x13)");
  if (c.accel_hz > 0 && m.accelChip() == AccelChip::kNone)
    throw LinkError(LinkFault::kProtocol, "the board has no supported accelerometer (module 0x03)");
  if (c.mag_hz > 0 && !m.hasMag())
    throw LinkError(LinkFault::kProtocol, "the board has no magnetometer (module 0x15): set mag_hz: 0");
  send(link, codec_.teardown());
  send(link, codec_.connectionParameters(config_.connection_interval_ms));
  try {
    send(link, codec_.configure(c));
  } catch (const std::invalid_argument& e) {
    throw LinkError(LinkFault::kProtocol, std::string("configuration refused: ") + e.what());
  }
  send(link, codec_.start());
  const LinkDeviceInfo info = link.deviceInfo();
  BoardIdentity id;
  id.model_number = info.model_number;
  id.model = metaMotionModelName(info.model_number);
  id.firmware = info.firmware;
  id.hardware = info.hardware;
  id.serial = info.serial;
  id.accel = m.accelChip();
  id.gyro = m.gyroChip();
  id.mag = m.hasMag();
  return id;
}

void MetaMotionSession::stop(MetaWearLink& link) noexcept {
  try {
    send(link, codec_.stop());
  } catch (const std::exception&) {  // the link is gone: the next connection tears down
  }
}

void MetaMotionSession::emitGyro(const MwSamples& s, int64_t arrival, BoardSampleSink& sink) {
  int64_t t[3];
  counters_.lost += static_cast<uint64_t>(gyro_dj_.process(arrival, s.count, t));
  // An ImuSample carries both: until the accelerometer's first sample there is no specific
  // force to pair the rate with (a zero would tilt the gravity estimate at start).
  if (config_.stream.accel_hz > 0 && !have_accel_) {
    counters_.gyro_before_accel += s.count;
    return;
  }
  for (int j = 0; j < s.count; ++j) {
    ImuSample m;
    m.t_ns = t[j];
    m.imu = config_.imu;
    m.gyro_i = vec(s.xyz[static_cast<size_t>(j)]);
    m.accel_i = accel_latest_;
    sink.imu(m, arrival);
    ++counters_.imu;
  }
}

void MetaMotionSession::emitAccel(const MwSamples& s, int64_t arrival) {
  int64_t t[3];  // only for the count of lost samples: the gyro's stamps carry the pair
  counters_.lost += static_cast<uint64_t>(accel_dj_.process(arrival, s.count, t));
  accel_latest_ = vec(s.xyz[static_cast<size_t>(s.count - 1)]);
  have_accel_ = true;
  counters_.accel += s.count;
}

void MetaMotionSession::emitMag(const MwSamples& s, int64_t arrival, BoardSampleSink& sink) {
  int64_t t[3];
  counters_.lost += static_cast<uint64_t>(mag_dj_.process(arrival, s.count, t));
  for (int j = 0; j < s.count; ++j) {
    MagSample m;
    m.t_ns = t[j];
    m.imu = config_.imu;
    m.mag_i = vec(s.xyz[static_cast<size_t>(j)]);
    sink.mag(m, arrival);
    ++counters_.mag;
  }
}

void MetaMotionSession::process(const LinkPacket& p, BoardSampleSink& sink) {
  ++counters_.notifications;
  MwSamples s;
  switch (codec_.decode(p.data, p.size, &s)) {
    case MwDecoded::kSamples:
      break;
    case MwDecoded::kUnknown:
      ++counters_.unknown;
      return;
    case MwDecoded::kMalformed:
      ++counters_.malformed;
      return;
    default:
      return;
  }
  if (s.count == 0 || s.count > 3) return;
  switch (s.sensor) {
    case MwSamples::Sensor::kGyro:
      emitGyro(s, p.t_ns, sink);
      break;
    case MwSamples::Sensor::kAccel:
      emitAccel(s, p.t_ns);
      break;
    case MwSamples::Sensor::kMag:
      emitMag(s, p.t_ns, sink);
      break;
  }
}

// ---- the board's thread ----------------------------------------------------------------

MetaMotionBoard::MetaMotionBoard(const MetaMotionBoardConfig& config, LinkFactory connect)
    : config_(config), connect_(std::move(connect)) {}

MetaMotionBoard::~MetaMotionBoard() { stop(); }

void MetaMotionBoard::start(BoardSampleSink* sink) {
  sink_ = sink;
  stop_ = false;
  {
    std::lock_guard<std::mutex> lk(mu_);
    fault_ = "connecting";
    fault_since_ns_ = monotonicNs();
  }
  thread_ = std::thread([this] { run(); });
}

void MetaMotionBoard::stop() {
  stop_ = true;
  if (thread_.joinable()) thread_.join();
}

void MetaMotionBoard::run() {
  int backoff_ms = config_.reconnect_min_ms;
  while (!stop_) {
    const bool streamed = streamOnce();
    backoff_ms = streamed ? config_.reconnect_min_ms
                          : std::min(2 * backoff_ms, config_.reconnect_max_ms);
    const int64_t until = monotonicNs() + int64_t{backoff_ms} * 1'000'000;
    wake_ = false;
    while (!stop_ && !wake_.exchange(false) && monotonicNs() < until)
      sleepUntil(std::min(until, monotonicNs() + 20'000'000));
  }
}

void MetaMotionBoard::fault(const std::string& what) {
  const bool was = streaming_.exchange(false);
  std::lock_guard<std::mutex> lk(mu_);
  const bool repeated = fault_ == what;
  if (was) {
    fault_since_ns_ = monotonicNs();
    counters_.faults.fetch_add(1, std::memory_order_relaxed);
  }
  fault_ = what;
  if (!repeated) spdlog::warn("{}: {}", config_.name, what);
}

// One connection: set up, stream until a fault or stop(). True when it streamed.
bool MetaMotionBoard::streamOnce() {
  counters_.attempts.fetch_add(1, std::memory_order_relaxed);
  bool streamed = false;
  try {
    std::unique_ptr<MetaWearLink> link = connect_();
    MetaMotionSession session(config_);
    const BoardIdentity id = session.setUp(*link);
    const int64_t now = monotonicNs();
    {
      std::lock_guard<std::mutex> lk(mu_);
      link_name_ = link->describe();
      identity_ = id;
      const int64_t down = now - fault_since_ns_;
      if (ever_streamed_) {
        counters_.down_ns.fetch_add(down, std::memory_order_relaxed);
        counters_.reconnect_ms.store(down / 1'000'000, std::memory_order_relaxed);
      }
      spdlog::info("{}: streaming from {} ({} firmware {}){}", config_.name, link_name_, id.model,
                   id.firmware,
                   ever_streamed_ ? fmt::format(", {:.1f} s after the fault", down * 1e-9) : "");
      ever_streamed_ = true;
      fault_.clear();
    }
    counters_.connects.fetch_add(1, std::memory_order_relaxed);
    streaming_ = true;
    streamed = true;
    int64_t last = now;
    LinkPacket p;
    const SessionCounters& sc = session.counters();
    const SessionCounters base = totals();
    while (!stop_) {
      if (link->read(&p, 100)) {
        session.process(p, *sink_);
        sink_->flush();
        last = p.t_ns;
        publish(base, sc);
      } else if (monotonicNs() - last > int64_t{config_.stall_timeout_ms} * 1'000'000) {
        throw LinkError(LinkFault::kTimeout,
                        fmt::format("no data for {} ms", config_.stall_timeout_ms));
      }
    }
    session.stop(*link);
  } catch (const LinkError& e) {
    if (e.fault() == LinkFault::kCancelled) return streamed;  // stopping: no fault to report
    fault(fmt::format("{}: {}", toString(e.fault()), e.what()));
  } catch (const std::exception& e) {
    fault(e.what());
  }
  return streamed;
}

SessionCounters MetaMotionBoard::totals() const {
  SessionCounters t;
  t.imu = counters_.imu.load();
  t.mag = counters_.mag.load();
  t.lost = counters_.lost.load();
  t.malformed = counters_.malformed.load();
  t.unknown = counters_.unknown.load();
  return t;
}

// The session's counts on top of those of the earlier connections.
void MetaMotionBoard::publish(const SessionCounters& base, const SessionCounters& s) {
  constexpr auto r = std::memory_order_relaxed;
  counters_.imu.store(base.imu + s.imu, r);
  counters_.mag.store(base.mag + s.mag, r);
  counters_.lost.store(base.lost + s.lost, r);
  counters_.malformed.store(base.malformed + s.malformed, r);
  counters_.unknown.store(base.unknown + s.unknown, r);
}

std::string MetaMotionBoard::health() const {
  if (streaming_.load(std::memory_order_relaxed)) return {};
  std::lock_guard<std::mutex> lk(mu_);
  return fmt::format("{}: {} ({:.1f} s)", config_.name, fault_,
                     (monotonicNs() - fault_since_ns_) * 1e-9);
}

BoardIdentity MetaMotionBoard::identity() const {
  std::lock_guard<std::mutex> lk(mu_);
  return identity_;
}

std::string MetaMotionBoard::summary() const {
  const BoardCounters& c = counters_;
  std::string link;
  {
    std::lock_guard<std::mutex> lk(mu_);
    link = link_name_.empty() ? "never connected" : link_name_;
  }
  return fmt::format(
      "{} ({}): connected {}x of {} attempts, faults {}, down {:.1f} s, last reconnect {} ms; "
      "imu {}, mag {}, lost {}, malformed {}, unknown {}",
      config_.name, link, c.connects.load(), c.attempts.load(), c.faults.load(),
      c.down_ns.load() * 1e-9, c.reconnect_ms.load(), c.imu.load(), c.mag.load(), c.lost.load(),
      c.malformed.load(), c.unknown.load());
}

}  // namespace trocar
