// The BLE link (drivers/metamotion/ble_link.h) against the BlueZ look-alike on a private
// dbus-daemon: connection by MAC and by name, both notification paths at rate, device
// information, disconnects and reconnects, every error the link names, two boards, scanBle.
#include <gtest/gtest.h>

#include <algorithm>
#include <atomic>
#include <chrono>
#include <condition_variable>
#include <cstdio>
#include <cstring>
#include <ctime>
#include <functional>
#include <mutex>
#include <thread>
#include <vector>

#include "drivers/metamotion/ble_link.h"
#include "tests/lookalike/bluez_lookalike.h"
#include "tests/lookalike/private_bus.h"

namespace trocar {
namespace {

int64_t nowNs() {
  timespec ts{};
  clock_gettime(CLOCK_MONOTONIC, &ts);
  return int64_t{ts.tv_sec} * 1'000'000'000 + ts.tv_nsec;
}

uint32_t le32(const uint8_t* p) { return p[0] | p[1] << 8 | p[2] << 16 | uint32_t{p[3]} << 24; }

/// A board for these tests only: it records commands and, on [0xEE, 0x01, n (u32), period_us
/// (u32)], streams n 20-byte notifications [0xEE, 0x02, tag, seq (u32), 0xA5, sent_ns (i64),
/// 0xA5...], one per period; sent_ns is when the look-alike took it, just before sending.
class TestPeripheral final : public EmulatedPeripheral {
 public:
  TestPeripheral(std::string mac, std::string name = "MetaWear", uint8_t tag = 1)
      : mac_(std::move(mac)), name_(std::move(name)), tag_(tag) {}

  void command(const uint8_t* data, size_t size, int64_t now_ns) override {
    std::lock_guard lock(m_);
    commands_.emplace_back(data, data + size);
    if (size == 10 && data[0] == 0xEE && data[1] == 0x01) {
      total_ = le32(data + 2);
      period_ns_ = int64_t{le32(data + 6)} * 1000;
      sent_ = 0;
      next_ns_ = now_ns + period_ns_;
    }
    cv_.notify_all();
  }
  void advance(int64_t now_ns, std::vector<MwPacket>* out) override {
    std::lock_guard lock(m_);
    while (sent_ < total_ && next_ns_ <= now_ns) {
      MwPacket p;
      p.size = 20;
      p.data.fill(0xA5);
      p.data[0] = 0xEE;
      p.data[1] = 0x02;
      p.data[2] = tag_;
      for (int i = 0; i < 4; ++i) p.data[3 + i] = static_cast<uint8_t>(sent_ >> (8 * i));
      std::memcpy(&p.data[8], &now_ns, sizeof now_ns);
      out->push_back(p);
      ++sent_;
      next_ns_ += period_ns_;
    }
  }
  int64_t nextEventNs() const override {
    std::lock_guard lock(m_);
    return sent_ < total_ ? next_ns_ : INT64_MAX;
  }
  void disconnect() override {
    std::lock_guard lock(m_);
    total_ = sent_;
    ++disconnects_;
  }
  std::string modelNumber() const override { return "5"; }
  std::string firmware() const override { return "1.7.3"; }
  std::string mac() const override { return mac_; }
  std::string name() const override { return name_; }

  bool waitCommands(size_t n, int timeout_ms) {
    std::unique_lock lock(m_);
    return cv_.wait_for(lock, std::chrono::milliseconds(timeout_ms),
                        [&] { return commands_.size() >= n; });
  }
  std::vector<std::vector<uint8_t>> commands() const {
    std::lock_guard lock(m_);
    return commands_;
  }
  int disconnects() const {
    std::lock_guard lock(m_);
    return disconnects_;
  }

 private:
  mutable std::mutex m_;
  std::condition_variable cv_;
  std::string mac_, name_;
  uint8_t tag_;
  std::vector<std::vector<uint8_t>> commands_;
  uint32_t total_ = 0, sent_ = 0;
  int64_t period_ns_ = 0, next_ns_ = 0;
  int disconnects_ = 0;
};

void startStream(MetaWearLink& link, uint32_t n, uint32_t period_us) {
  uint8_t cmd[10] = {0xEE, 0x01};
  for (int i = 0; i < 4; ++i) {
    cmd[2 + i] = static_cast<uint8_t>(n >> (8 * i));
    cmd[6 + i] = static_cast<uint8_t>(period_us >> (8 * i));
  }
  link.write(cmd, sizeof cmd);
}

struct StreamResult {
  uint32_t received = 0, out_of_order = 0;
  int64_t max_gap_ns = 0;
  std::vector<int64_t> latency_ns;  ///< the link's stamp minus the look-alike's send time
  double latencyMs(double q) {
    if (latency_ns.empty()) return 0;
    std::sort(latency_ns.begin(), latency_ns.end());
    return latency_ns[static_cast<size_t>(q * (latency_ns.size() - 1))] * 1e-6;
  }
};

/// Reads the test stream until n arrived or nothing came for 500 ms.
StreamResult readStream(MetaWearLink& link, uint32_t n, uint8_t tag = 1) {
  StreamResult r;
  LinkPacket p;
  int64_t last_t = 0;
  uint32_t expect = 0;
  while (r.received < n && link.read(&p, 500)) {
    if (p.size != 20 || p.data[0] != 0xEE || p.data[2] != tag) continue;
    const uint32_t seq = le32(p.data + 3);
    if (seq != expect) ++r.out_of_order;
    expect = seq + 1;
    int64_t sent_ns;
    std::memcpy(&sent_ns, p.data + 8, sizeof sent_ns);
    r.latency_ns.push_back(p.t_ns - sent_ns);
    if (last_t) r.max_gap_ns = std::max(r.max_gap_ns, p.t_ns - last_t);
    last_t = p.t_ns;
    ++r.received;
  }
  return r;
}

/// A LinkError's message is one non-empty line containing hint.
void expectOneLine(const LinkError& e, const std::string& hint) {
  const std::string what = e.what();
  EXPECT_FALSE(what.empty());
  EXPECT_EQ(what.find('\n'), std::string::npos) << what;
  EXPECT_NE(what.find(hint), std::string::npos) << what;
}

LinkFault faultOf(const BleLinkOptions& o, std::string* what) {
  try {
    connectBle(o);
  } catch (const LinkError& e) {
    *what = e.what();
    std::printf("[ message  ] %s\n", e.what());  // what a user reads
    expectOneLine(e, "");
    return e.fault();
  }
  return LinkFault::kNone;
}

constexpr const char* kMac1 = "C8:4B:00:00:00:01";
constexpr const char* kMac2 = "C8:4B:00:00:00:02";

class BleLinkTest : public ::testing::Test {
 protected:
  void SetUp() override {
    if (!PrivateBus::available()) GTEST_SKIP() << "dbus-daemon is not installed";
  }
  void startBus(PrivateBusOptions o = {}) {
    bus_ = std::make_unique<PrivateBus>(o);
    ASSERT_TRUE(bus_->ok()) << bus_->error();
  }
  void startBluez(BluezLookalikeOptions o = {}) { bluez_ = std::make_unique<BluezLookalike>(o); }
  void start() {
    startBus();
    startBluez();
  }
  std::shared_ptr<TestPeripheral> addBoard(const std::string& mac, LookalikeDeviceSpec spec = {},
                                           const std::string& name = "MetaWear", uint8_t tag = 1) {
    auto board = std::make_shared<TestPeripheral>(mac, name, tag);
    spec.peripheral = board;
    bluez_->addDevice(spec);
    return board;
  }
  BleLinkOptions byAddress(const std::string& address) {
    BleLinkOptions o;
    o.address = address;
    o.scan_timeout_ms = 2000;
    o.connect_timeout_ms = 2000;
    return o;
  }

  std::unique_ptr<PrivateBus> bus_;  // outlives the look-alike
  std::unique_ptr<BluezLookalike> bluez_;
};

TEST_F(BleLinkTest, ConnectsByMacReadsDeviceInfoAndWritesExactly) {
  start();
  auto board = addBoard(kMac1);
  auto link = connectBle(byAddress("c8:4b:00:00:00:01"));  // any case
  EXPECT_EQ(link->describe(), "BLE C8:4B:00:00:00:01 (hci0)");
  const LinkDeviceInfo info = link->deviceInfo();
  EXPECT_EQ(info.manufacturer, "MbientLab Inc");
  EXPECT_EQ(info.model_number, "5");
  EXPECT_EQ(info.hardware, "0.4");
  EXPECT_EQ(info.firmware, "1.7.3");
  EXPECT_EQ(info.serial, "0C1A2B");
  const std::vector<std::vector<uint8_t>> sent = {
      {0x03, 0x03, 0x28, 0x05},
      {0x11, 0x09, 0x06, 0x00, 0x06, 0x00, 0x00, 0x00, 0x58, 0x02},
      {0xFE, 0x01}};
  for (const auto& c : sent) link->write(c.data(), c.size());
  ASSERT_TRUE(board->waitCommands(sent.size(), 2000));
  EXPECT_EQ(board->commands(), sent);
  EXPECT_EQ(bluez_->stats().start_discovery, 0);  // known to BlueZ: no scan
}

TEST_F(BleLinkTest, MissingDeviceInfoFieldsAreEmpty) {
  start();
  LookalikeDeviceSpec spec;
  spec.serial = "";
  spec.hardware = "";
  addBoard(kMac1, spec);
  auto link = connectBle(byAddress(kMac1));
  EXPECT_EQ(link->deviceInfo().serial, "");
  EXPECT_EQ(link->deviceInfo().hardware, "");
  EXPECT_EQ(link->deviceInfo().model_number, "5");
}

TEST_F(BleLinkTest, ConnectsByNameThroughLeDiscovery) {
  start();
  LookalikeDeviceSpec spec;
  spec.known = false;
  addBoard(kMac1, spec);
  auto link = connectBle(byAddress("MetaWear"));
  EXPECT_EQ(link->describe(), "BLE C8:4B:00:00:00:01 (hci0)");
  const BluezLookalikeStats s = bluez_->stats();
  EXPECT_EQ(s.discovery_transport, "le");
  EXPECT_EQ(s.start_discovery, 1);
  EXPECT_EQ(s.stop_discovery, 1);
  EXPECT_FALSE(s.discovering);
}

TEST_F(BleLinkTest, UnknownMacIsDiscovered) {
  start();
  LookalikeDeviceSpec spec;
  spec.known = false;
  addBoard(kMac2, spec);
  auto link = connectBle(byAddress(kMac2));
  EXPECT_EQ(link->describe(), "BLE C8:4B:00:00:00:02 (hci0)");
  EXPECT_EQ(bluez_->stats().stop_discovery, 1);
}

TEST_F(BleLinkTest, NotificationsThroughAcquireNotify) {
  start();
  addBoard(kMac1);
  auto link = connectBle(byAddress(kMac1));
  const int64_t t0 = nowNs();
  startStream(*link, 50, 1000);
  const StreamResult r = readStream(*link, 50);
  EXPECT_EQ(r.received, 50u);
  EXPECT_EQ(r.out_of_order, 0u);
  LinkPacket p;
  EXPECT_FALSE(link->read(&p, 50));  // nothing more: a timeout, not an error
  const BluezLookalikeStats s = bluez_->stats();
  EXPECT_EQ(s.sent_fd, 50u);
  EXPECT_EQ(s.sent_signal, 0u);
  EXPECT_GT(nowNs(), t0);
}

TEST_F(BleLinkTest, NotificationsThroughPropertiesChanged) {
  start();
  LookalikeDeviceSpec spec;
  spec.offer_acquire_notify = false;
  addBoard(kMac1, spec);
  auto link = connectBle(byAddress(kMac1));
  startStream(*link, 50, 1000);
  const StreamResult r = readStream(*link, 50);
  EXPECT_EQ(r.received, 50u);
  EXPECT_EQ(r.out_of_order, 0u);
  EXPECT_EQ(bluez_->stats().sent_signal, 50u);
  EXPECT_EQ(bluez_->stats().sent_fd, 0u);
}

TEST_F(BleLinkTest, PreferStartNotifyWhenAsked) {
  start();
  addBoard(kMac1);
  BleLinkOptions o = byAddress(kMac1);
  o.prefer_acquire_notify = false;
  auto link = connectBle(o);
  startStream(*link, 20, 1000);
  EXPECT_EQ(readStream(*link, 20).received, 20u);
  EXPECT_EQ(bluez_->stats().sent_signal, 20u);
}

// 300 notifications/s for 2 s, as a packed 100 Hz IMU stream, then a burst rate, both paths.
TEST_F(BleLinkTest, RateThroughBothPaths) {
  start();
  addBoard(kMac1);
  LookalikeDeviceSpec signal_only;
  signal_only.offer_acquire_notify = false;
  addBoard(kMac2, signal_only, "MetaWear", 2);
  auto fd_link = connectBle(byAddress(kMac1));
  auto pc_link = connectBle(byAddress(kMac2));
  struct Case {
    uint32_t n, period_us;
  };
  for (const Case c : {Case{600, 3333}, Case{4000, 250}}) {
    for (auto* l : {fd_link.get(), pc_link.get()}) {
      const bool fd = l == fd_link.get();
      const int64_t t0 = nowNs();
      startStream(*l, c.n, c.period_us);
      StreamResult r = readStream(*l, c.n, fd ? 1 : 2);
      const double secs = (nowNs() - t0) * 1e-9;
      std::printf(
          "[ latency  ] %-17s %4u/s: send->stamp median %.3f ms, p99 %.3f ms, max %.3f ms\n",
          fd ? "AcquireNotify" : "PropertiesChanged", 1'000'000 / c.period_us, r.latencyMs(0.5),
          r.latencyMs(0.99), r.latencyMs(1.0));
      std::printf(
          "[ rate     ] %-17s %4u/s: %u/%u received, %u out of order, max gap %.1f ms, %.2f s\n",
          fd ? "AcquireNotify" : "PropertiesChanged", 1'000'000 / c.period_us, r.received, c.n,
          r.out_of_order, r.max_gap_ns * 1e-6, secs);
      if (fd || c.period_us > 1000) {  // the fd always; signals at the board's real rates
        EXPECT_EQ(r.received, c.n);
        EXPECT_EQ(r.out_of_order, 0u);
      }
    }
  }
}

// read() called late: what each path keeps of a 3000-notification burst it was not read during.
TEST_F(BleLinkTest, SlowReaderBacklogOnBothPaths) {
  start();
  addBoard(kMac1);
  LookalikeDeviceSpec signal_only;
  signal_only.offer_acquire_notify = false;
  addBoard(kMac2, signal_only, "MetaWear", 2);
  auto fd_link = connectBle(byAddress(kMac1));
  auto pc_link = connectBle(byAddress(kMac2));
  constexpr uint32_t kBurst = 3000;
  for (auto* l : {fd_link.get(), pc_link.get()}) {
    const bool fd = l == fd_link.get();
    const BluezLookalikeStats before = bluez_->stats();
    startStream(*l, kBurst, 250);
    ASSERT_TRUE(bluez_->waitFor(
        [&](const BluezLookalikeStats& s) {
          return s.sent_fd + s.sent_signal + s.dropped ==
                 before.sent_fd + before.sent_signal + before.dropped + kBurst;
        },
        5000));
    const uint64_t dropped = bluez_->stats().dropped - before.dropped;
    LinkPacket p;
    uint32_t received = 0, first = UINT32_MAX, last = 0, reordered = 0;
    while (l->read(&p, 300)) {
      const uint32_t seq = le32(p.data + 3);
      if (received && seq <= last) ++reordered;
      first = std::min(first, seq);
      last = seq;
      ++received;
    }
    std::printf(
        "[ backlog  ] %-17s kept %u of %u (seq %u..%u), %u reordered, %lu dropped by BlueZ\n",
        fd ? "AcquireNotify" : "PropertiesChanged", received, kBurst, first, last, reordered,
        static_cast<unsigned long>(dropped));
    EXPECT_EQ(reordered, 0u);
    if (fd) {
      EXPECT_EQ(received + dropped, kBurst);  // the socket keeps the oldest, BlueZ drops the rest
    } else {
      EXPECT_GE(received, 1024u);  // the link's queue keeps the newest
      EXPECT_EQ(last, kBurst - 1);
    }
  }
}

// The board goes away mid-stream: read() throws kLost within a second; a new link works.
void disconnectAndReconnect(BluezLookalike& bluez, const BleLinkOptions& o) {
  auto link = connectBle(o);
  startStream(*link, 100'000, 5000);
  EXPECT_EQ(readStream(*link, 10).received, 10u);
  const int64_t t0 = nowNs();
  bluez.disconnect(kMac1);
  LinkPacket p;
  try {
    while (nowNs() - t0 < 3'000'000'000) link->read(&p, 100);
    ADD_FAILURE() << "read() went on after the disconnect";
  } catch (const LinkError& e) {
    EXPECT_EQ(e.fault(), LinkFault::kLost) << e.what();
    expectOneLine(e, "reconnect");
  }
  const double ms = (nowNs() - t0) * 1e-6;
  std::printf("[ lost     ] detected %.1f ms after the disconnect\n", ms);
  EXPECT_LT(ms, 1000.0);
  const uint8_t cmd[2] = {0xFE, 0x01};
  try {
    link->write(cmd, 2);
    ADD_FAILURE() << "write() on a gone link did not throw";
  } catch (const LinkError& e) {
    EXPECT_EQ(e.fault(), LinkFault::kLost) << e.what();
  }
  link.reset();
  auto again = connectBle(o);
  startStream(*again, 20, 1000);
  EXPECT_EQ(readStream(*again, 20).received, 20u);
}

TEST_F(BleLinkTest, DisconnectMidStreamIsLostThenReconnects) {
  start();
  auto board = addBoard(kMac1);
  disconnectAndReconnect(*bluez_, byAddress(kMac1));
  EXPECT_EQ(board->disconnects(), 2);  // ours, then ~link's Disconnect of the second link
}

TEST_F(BleLinkTest, DisconnectMidStreamIsLostThroughPropertiesChanged) {
  start();
  LookalikeDeviceSpec spec;
  spec.offer_acquire_notify = false;
  addBoard(kMac1, spec);
  disconnectAndReconnect(*bluez_, byAddress(kMac1));
}

/// Streams, applies fault, and expects read() to throw kLost within a second.
void expectLostAfter(MetaWearLink& link, const std::function<void()>& fault) {
  startStream(link, 100'000, 5000);
  ASSERT_EQ(readStream(link, 5).received, 5u);
  const int64_t t0 = nowNs();
  fault();
  LinkPacket p;
  try {
    while (nowNs() - t0 < 3'000'000'000) link.read(&p, 100);
    ADD_FAILURE() << "read() went on after the fault";
  } catch (const LinkError& e) {
    EXPECT_EQ(e.fault(), LinkFault::kLost) << e.what();
  }
  EXPECT_LT((nowNs() - t0) * 1e-6, 1000.0);
}

TEST_F(BleLinkTest, BoardRemovedMidStreamIsLost) {
  start();
  addBoard(kMac1);
  auto link = connectBle(byAddress(kMac1));
  expectLostAfter(*link, [&] { bluez_->removeDevice(kMac1); });
  EXPECT_TRUE(scanBle(0).empty());
}

TEST_F(BleLinkTest, AdapterPoweredOffMidStreamIsLostThenOff) {
  start();
  LookalikeDeviceSpec spec;
  spec.offer_acquire_notify = false;  // only Device1.Connected tells
  addBoard(kMac1, spec);
  auto link = connectBle(byAddress(kMac1));
  expectLostAfter(*link, [&] { bluez_->setPowered(false); });
  link.reset();
  std::string what;
  EXPECT_EQ(faultOf(byAddress(kMac1), &what), LinkFault::kAdapterOff);
  bluez_->setPowered(true);
  EXPECT_NO_THROW(connectBle(byAddress(kMac1)));
}

TEST_F(BleLinkTest, DestructorDisconnectsAndReleases) {
  start();
  addBoard(kMac1);
  connectBle(byAddress(kMac1)).reset();
  EXPECT_FALSE(bluez_->connected(kMac1));
}

TEST_F(BleLinkTest, BluezAbsent) {
  startBus();  // nothing owns org.bluez
  std::string what;
  EXPECT_EQ(faultOf(byAddress(kMac1), &what), LinkFault::kNoService);
  EXPECT_NE(what.find("systemctl start bluetooth"), std::string::npos) << what;
  try {
    scanBle(0);
    ADD_FAILURE() << "scanBle without BlueZ did not throw";
  } catch (const LinkError& e) {
    EXPECT_EQ(e.fault(), LinkFault::kNoService);
  }
}

TEST_F(BleLinkTest, NoAdapter) {
  startBus();
  BluezLookalikeOptions o;
  o.adapter = false;
  startBluez(o);
  std::string what;
  EXPECT_EQ(faultOf(byAddress(kMac1), &what), LinkFault::kNoAdapter);
  EXPECT_NE(what.find("bluetoothctl list"), std::string::npos) << what;
}

TEST_F(BleLinkTest, NamedAdapterMissing) {
  start();
  BleLinkOptions o = byAddress(kMac1);
  o.adapter = "hci1";
  std::string what;
  EXPECT_EQ(faultOf(o, &what), LinkFault::kNoAdapter);
  EXPECT_NE(what.find("hci1"), std::string::npos) << what;
}

TEST_F(BleLinkTest, AdapterOff) {
  startBus();
  BluezLookalikeOptions o;
  o.powered = false;
  startBluez(o);
  addBoard(kMac1);
  std::string what;
  EXPECT_EQ(faultOf(byAddress(kMac1), &what), LinkFault::kAdapterOff);
  EXPECT_NE(what.find("bluetoothctl power on"), std::string::npos) << what;
}

TEST_F(BleLinkTest, NotFoundAfterABoundedScan) {
  start();
  BleLinkOptions o = byAddress("C8:4B:00:00:00:99");
  o.scan_timeout_ms = 400;
  const int64_t t0 = nowNs();
  std::string what;
  EXPECT_EQ(faultOf(o, &what), LinkFault::kNotFound);
  const double ms = (nowNs() - t0) * 1e-6;
  EXPECT_GE(ms, 400.0);
  EXPECT_LT(ms, 1500.0);
  EXPECT_NE(what.find("0.4 s"), std::string::npos) << what;
  const BluezLookalikeStats s = bluez_->stats();
  EXPECT_EQ(s.start_discovery, 1);
  EXPECT_EQ(s.stop_discovery, 1);
  EXPECT_FALSE(s.discovering);
}

TEST_F(BleLinkTest, PolicyDenied) {
  PrivateBusOptions deny;
  deny.deny_send_to_bluez = true;
  startBus(deny);
  startBluez();
  std::string what;
  EXPECT_EQ(faultOf(byAddress(kMac1), &what), LinkFault::kPermission);
  EXPECT_NE(what.find("bluetooth group"), std::string::npos) << what;
  EXPECT_NE(what.find("trocar-bluez.conf in /etc/dbus-1/system.d/"), std::string::npos) << what;
}

TEST_F(BleLinkTest, ConnectRefusedThenRetryWorks) {
  start();
  addBoard(kMac1);
  bluez_->refuseNextConnect(kMac1);
  std::string what;
  EXPECT_EQ(faultOf(byAddress(kMac1), &what), LinkFault::kRefused);
  EXPECT_NE(what.find("le-connection-abort-by-local"), std::string::npos) << what;
  auto link = connectBle(byAddress(kMac1));
  EXPECT_EQ(bluez_->stats().refused, 1);
}

TEST_F(BleLinkTest, ServicesNeverResolvedTimesOut) {
  start();
  LookalikeDeviceSpec spec;
  spec.resolve_delay_ns = 30'000'000'000;
  addBoard(kMac1, spec);
  BleLinkOptions o = byAddress(kMac1);
  o.connect_timeout_ms = 300;
  const int64_t t0 = nowNs();
  std::string what;
  EXPECT_EQ(faultOf(o, &what), LinkFault::kTimeout);
  EXPECT_LT((nowNs() - t0) * 1e-6, 1500.0);
  EXPECT_NE(what.find("did not resolve"), std::string::npos) << what;
}

// bluetoothd wedged in Connect: the method-call timeout ends the attempt, the destructor's
// best-effort Disconnect is bounded too.
TEST_F(BleLinkTest, StalledBluezTimesOut) {
  start();
  LookalikeDeviceSpec spec;
  spec.stall_connect_ms = 6000;
  addBoard(kMac1, spec);
  BleLinkOptions o = byAddress(kMac1);
  o.connect_timeout_ms = 300;
  const int64_t t0 = nowNs();
  std::string what;
  EXPECT_EQ(faultOf(o, &what), LinkFault::kTimeout);
  const double ms = (nowNs() - t0) * 1e-6;
  std::printf("[ stall    ] connect gave up after %.0f ms (timeout 300 ms + teardown)\n", ms);
  EXPECT_LT(ms, 3500.0);  // ~1.3 s: far below the 6 s wedge
  EXPECT_NE(what.find("timed out"), std::string::npos) << what;
}

// A stop (the owner's cancel flag) ends a connection attempt at once: a scan for a board that
// is not there, and a Connect that bluetoothd sits on (without it, up to connect_timeout_ms
// each); the teardown's Disconnect adds at most its 1 s bound. Timed from the cancel, against
// bounds far below the 8 s wedge and 10 s timeouts, so a late thread on a busy host is not a
// failure and an ignored cancel is.
TEST_F(BleLinkTest, ACancelEndsAScanAndAWedgedConnectAtOnce) {
  start();
  LookalikeDeviceSpec spec;
  spec.stall_connect_ms = 8000;
  addBoard(kMac1, spec);
  for (const char* mac : {"C8:4B:00:00:00:99", kMac1}) {
    BleLinkOptions o = byAddress(mac);
    o.scan_timeout_ms = o.connect_timeout_ms = 10'000;
    std::atomic<bool> cancel{false};
    std::atomic<int64_t> t_cancel{0};
    o.cancel = &cancel;
    std::thread stopper([&] {
      std::this_thread::sleep_for(std::chrono::milliseconds(300));
      t_cancel = nowNs();
      cancel = true;
    });
    std::string what;
    EXPECT_EQ(faultOf(o, &what), LinkFault::kCancelled) << mac << ": " << what;
    const int64_t t_end = nowNs();
    stopper.join();
    const double ms = (t_end - t_cancel.load()) * 1e-6;
    std::printf("[ cancel   ] %s: gave up %.0f ms after the cancel\n", mac, ms);
    EXPECT_LT(ms, 2500.0) << mac;
  }
}

TEST_F(BleLinkTest, NotAMetaWearBoard) {
  start();
  LookalikeDeviceSpec spec;
  spec.metawear_service = false;
  addBoard(kMac1, spec, "Headset");
  std::string what;
  EXPECT_EQ(faultOf(byAddress(kMac1), &what), LinkFault::kProtocol);
  EXPECT_NE(what.find("no MetaWear service"), std::string::npos) << what;
  EXPECT_FALSE(bluez_->connected(kMac1));  // the failed attempt let go of it
}

TEST_F(BleLinkTest, TwoBoardsAtOnce) {
  start();
  auto a = addBoard(kMac1, {}, "MetaWear", 1);
  auto b = addBoard(kMac2, {}, "MetaWear", 2);
  auto la = connectBle(byAddress(kMac1));
  auto lb = connectBle(byAddress(kMac2));
  startStream(*la, 100, 2000);
  startStream(*lb, 100, 2000);
  const StreamResult ra = readStream(*la, 100, 1);
  const StreamResult rb = readStream(*lb, 100, 2);
  EXPECT_EQ(ra.received, 100u);
  EXPECT_EQ(rb.received, 100u);
  EXPECT_EQ(ra.out_of_order + rb.out_of_order, 0u);
  EXPECT_EQ(a->commands().size(), 1u);
  EXPECT_EQ(b->commands().size(), 1u);
}

TEST_F(BleLinkTest, ScanListsBoards) {
  start();
  addBoard(kMac1);
  LookalikeDeviceSpec unknown;
  unknown.known = false;
  unknown.rssi = -48;
  addBoard(kMac2, unknown, "MetaMotionS");
  LookalikeDeviceSpec other;
  other.metawear_service = false;
  addBoard("11:22:33:44:55:66", other, "Keyboard");
  std::vector<BleBoardSighting> known = scanBle(0);
  ASSERT_EQ(known.size(), 1u);
  EXPECT_EQ(known[0].address, kMac1);
  EXPECT_EQ(known[0].adapter, "hci0");
  std::vector<BleBoardSighting> seen = scanBle(0.3);
  ASSERT_EQ(seen.size(), 2u);
  std::sort(seen.begin(), seen.end(), [](auto& x, auto& y) { return x.address < y.address; });
  EXPECT_EQ(seen[1].address, kMac2);
  EXPECT_EQ(seen[1].name, "MetaMotionS");
  EXPECT_EQ(seen[1].rssi, -48);
  EXPECT_FALSE(seen[1].connected);
  EXPECT_FALSE(bluez_->stats().discovering);
}

}  // namespace
}  // namespace trocar
