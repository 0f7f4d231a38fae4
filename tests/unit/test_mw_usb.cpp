// The MetaMotion S's USB side: the serial framing, the identity line, and the tty link against
// the pty look-alike (tests/lookalike/pty_board.h) hosting a small test-local peripheral.
#include <fcntl.h>
#include <gtest/gtest.h>
#include <sys/stat.h>
#include <sys/wait.h>
#include <unistd.h>

#include <climits>
#include <cstdio>
#include <ctime>
#include <filesystem>
#include <fstream>
#include <functional>
#include <future>
#include <mutex>
#include <random>
#include <string>
#include <vector>

#include "drivers/metamotion/usb_framing.h"
#include "drivers/metamotion/usb_link.h"
#include "tests/lookalike/pty_board.h"

namespace trocar {
namespace {

using Bytes = std::vector<uint8_t>;

int64_t monoNs() {
  timespec ts{};
  clock_gettime(CLOCK_MONOTONIC, &ts);
  return int64_t{ts.tv_sec} * 1'000'000'000 + ts.tv_nsec;
}

Bytes frame(const Bytes& payload) {
  Bytes f(payload.size() + 3);
  f.resize(usbFrame(payload.data(), payload.size(), f.data()));
  return f;
}

Bytes payloadOfSize(size_t n, uint8_t salt) {
  Bytes p(n);
  // Start and end bytes inside payloads too: the decoder goes by the length.
  for (size_t i = 0; i < n; ++i) p[i] = (i % 3 == 0) ? kUsbFrameStart : uint8_t(salt + i * 7);
  if (n > 1) p[n - 1] = kUsbFrameEnd;
  return p;
}

struct Collector {
  UsbDeframer d;
  std::vector<Bytes> got;
  void feed(const Bytes& b) { feed(b.data(), b.size()); }
  void feed(const uint8_t* b, size_t n) {
    d.feed(b, n, [&](const uint8_t* p, uint8_t s) { got.emplace_back(p, p + s); });
  }
};

// ---- framing ---------------------------------------------------------------------------

TEST(UsbFraming, RoundTripEverySize) {
  for (size_t n = 1; n <= kMaxPacket; ++n) {
    const Bytes p = payloadOfSize(n, uint8_t(n));
    const Bytes f = frame(p);
    ASSERT_EQ(f.size(), n + 3);
    EXPECT_EQ(f[0], kUsbFrameStart);
    EXPECT_EQ(f[1], n);
    EXPECT_EQ(f.back(), kUsbFrameEnd);
    Collector c;
    c.feed(f);
    ASSERT_EQ(c.got.size(), 1u) << n;
    EXPECT_EQ(c.got[0], p);
    EXPECT_EQ(c.d.counters().malformed, 0u);
    EXPECT_TRUE(c.d.idle());
  }
  uint8_t out[kUsbMaxFrame + 8];
  const uint8_t big[kMaxPacket + 1] = {};
  EXPECT_EQ(usbFrame(big, 0, out), 0u);
  EXPECT_EQ(usbFrame(big, kMaxPacket + 1, out), 0u);
}

TEST(UsbFraming, SplitAtEveryByteBoundary) {
  Bytes stream;
  std::vector<Bytes> want;
  for (size_t n = 1; n <= kMaxPacket; ++n) {
    want.push_back(payloadOfSize(n, uint8_t(3 * n)));
    const Bytes f = frame(want.back());
    stream.insert(stream.end(), f.begin(), f.end());
  }
  for (size_t cut = 0; cut <= stream.size(); ++cut) {
    Collector c;
    c.feed(stream.data(), cut);
    c.feed(stream.data() + cut, stream.size() - cut);
    ASSERT_EQ(c.got, want) << "cut at " << cut;
  }
  Collector bytewise;
  for (uint8_t b : stream) bytewise.feed(&b, 1);
  EXPECT_EQ(bytewise.got, want);
}

TEST(UsbFraming, GarbageBetweenFramesIsSkippedAndCounted) {
  const Bytes a = {0x03, 0x04, 0x01}, b = {0x13, 0x05, 0xAA, 0xBB};
  Bytes s = {'x', 0x00, 0x0A, 0xFF, '?', '\n'};
  const Bytes fa = frame(a), fb = frame(b);
  s.insert(s.end(), fa.begin(), fa.end());
  s.insert(s.end(), {0x0A, 0x0A, 0x42});
  s.insert(s.end(), fb.begin(), fb.end());
  Collector c;
  c.feed(s);
  EXPECT_EQ(c.got, (std::vector<Bytes>{a, b}));
  EXPECT_EQ(c.d.counters().skipped_bytes, 9u);
  EXPECT_EQ(c.d.counters().malformed, 0u);
  EXPECT_EQ(c.d.counters().frames, 2u);
}

TEST(UsbFraming, BadEndByteIsMalformedAndTheNextFrameSurvives) {
  const Bytes good = {0x11, 0x22};
  Bytes s = {kUsbFrameStart, 3, 0x01, 0x02, 0x03, 0x0B};  // 0x0B where 0x0A belongs
  const Bytes f = frame(good);
  s.insert(s.end(), f.begin(), f.end());
  Collector c;
  c.feed(s);
  EXPECT_EQ(c.got, std::vector<Bytes>{good});
  EXPECT_EQ(c.d.counters().malformed, 1u);
}

TEST(UsbFraming, ZeroAndOversizeLengthsAreMalformed) {
  const Bytes good = {0x01};
  for (uint8_t len : {uint8_t(0), uint8_t(kMaxPacket + 1), uint8_t(0xFF)}) {
    Bytes s = {kUsbFrameStart, len, 0x01, 0x02};
    const Bytes f = frame(good);
    s.insert(s.end(), f.begin(), f.end());
    Collector c;
    c.feed(s);
    EXPECT_EQ(c.got, std::vector<Bytes>{good}) << int(len);
    EXPECT_EQ(c.d.counters().malformed, 1u) << int(len);
  }
}

TEST(UsbFraming, AFrameBeginningInsideABadOneIsNotLost) {
  // A false start whose "payload" holds two real frames; its end byte is wrong.
  const Bytes a = {0xAA, 0xBB}, b = {0xCC};
  Bytes s = {kUsbFrameStart, 12};
  for (const Bytes* p : {&a, &b}) {
    const Bytes f = frame(*p);
    s.insert(s.end(), f.begin(), f.end());
  }
  s.insert(s.end(), {0x01, 0x02, 0x03, 0x04, 0x55});  // 0x55 where the false start ends
  Collector c;
  c.feed(s);
  EXPECT_EQ(c.got, (std::vector<Bytes>{a, b}));
  EXPECT_EQ(c.d.counters().malformed, 1u);
  // A length byte that is itself a start byte (0x1F = 31 > 20) begins the real frame.
  Collector d;
  Bytes t = {kUsbFrameStart};
  const Bytes fa = frame(a);
  t.insert(t.end(), fa.begin(), fa.end());
  d.feed(t);
  EXPECT_EQ(d.got, std::vector<Bytes>{a});
  EXPECT_EQ(d.d.counters().malformed, 1u);
}

TEST(UsbFraming, EveryByteIsAccountedFor) {
  std::mt19937 rng(7);
  Bytes s;
  size_t framed = 0;
  for (int i = 0; i < 2000; ++i) {
    if (rng() % 3 == 0) {
      const Bytes f = frame(payloadOfSize(1 + rng() % kMaxPacket, uint8_t(i)));
      s.insert(s.end(), f.begin(), f.end());
    } else {
      s.push_back(uint8_t(rng()));
    }
  }
  Collector c;
  c.feed(s);
  for (const Bytes& p : c.got) framed += p.size() + 3;
  EXPECT_EQ(framed + c.d.counters().skipped_bytes + c.d.buffered(), s.size());
}

TEST(UsbIdentity, ParsesTheSdksSpaceSeparatedLine) {
  MwUsbIdentity id;
  ASSERT_TRUE(parseUsbIdentity("MbientLab MetaMotionS 8 0.1 1.7.3 C84B00000001\r\n", &id));
  EXPECT_EQ(id.manufacturer, "MbientLab");
  EXPECT_EQ(id.model_name, "MetaMotionS");
  EXPECT_EQ(id.model_number, "8");
  EXPECT_EQ(id.hardware, "0.1");
  EXPECT_EQ(id.firmware, "1.7.3");
  EXPECT_EQ(id.serial, "C84B00000001");
}

TEST(UsbIdentity, IsLenientAboutSeparatorsAndSpacedModelNames) {
  MwUsbIdentity id;
  ASSERT_TRUE(parseUsbIdentity("MbientLab,MetaMotion S,8,0.1,1.7.3,c84b00000001\n", &id));
  EXPECT_EQ(id.model_name, "MetaMotion S");
  EXPECT_EQ(id.serial, "c84b00000001");
  ASSERT_TRUE(parseUsbIdentity("MbientLab  MetaMotionS\t8 0.1 1.7.3 C84B00000001", &id));
  EXPECT_EQ(id.model_number, "8");
}

TEST(UsbIdentity, RefusesWhatIsNotAnIdentity) {
  MwUsbIdentity id;
  EXPECT_FALSE(parseUsbIdentity("", &id));
  EXPECT_FALSE(parseUsbIdentity("\n", &id));
  EXPECT_FALSE(parseUsbIdentity("MbientLab MetaMotionS 8 0.1 1.7.3", &id));
  EXPECT_FALSE(parseUsbIdentity("OK", &id));
  EXPECT_FALSE(parseUsbIdentity(std::string("MbientLab MetaMotionS 8 0.1 1.7.3 C8\x1f", 37), &id));
}

// ---- the link against the pty look-alike -------------------------------------------------

/// Records commands; streams numbered notifications at a fixed period when told to.
class TestPeripheral final : public EmulatedPeripheral {
 public:
  void command(const uint8_t* data, size_t size, int64_t) override {
    std::lock_guard<std::mutex> lock(m_);
    commands_.emplace_back(data, data + size);
  }
  void advance(int64_t now_ns, std::vector<MwPacket>* out) override {
    std::lock_guard<std::mutex> lock(m_);
    for (const MwPacket& p : queued_) out->push_back(p);
    queued_.clear();
    while (sent_ < total_ && next_ns_ <= now_ns) {
      out->push_back(numbered(sent_++));
      next_ns_ += period_ns_;
    }
  }
  int64_t nextEventNs() const override {
    std::lock_guard<std::mutex> lock(m_);
    if (!queued_.empty()) return 0;
    return sent_ < total_ ? next_ns_ : INT64_MAX;
  }
  void disconnect() override {
    std::lock_guard<std::mutex> lock(m_);
    total_ = sent_;
    ++disconnects_;
  }
  std::string modelNumber() const override { return "8"; }
  std::string firmware() const override { return "1.7.3"; }
  std::string mac() const override { return "C8:4B:00:00:00:01"; }
  std::string name() const override { return "MetaWear"; }

  void stream(int64_t period_ns, uint64_t count) {
    std::lock_guard<std::mutex> lock(m_);
    period_ns_ = period_ns;
    next_ns_ = monoNs();
    sent_ = 0;
    total_ = count;
  }
  void queue(const MwPacket& p) {
    std::lock_guard<std::mutex> lock(m_);
    queued_.push_back(p);
  }
  std::vector<Bytes> commands() const {
    std::lock_guard<std::mutex> lock(m_);
    return commands_;
  }
  int disconnects() const {
    std::lock_guard<std::mutex> lock(m_);
    return disconnects_;
  }
  /// Notification n: [0x03, 0x04, n (4 bytes LE), filler with 0x1F / 0x0A], 6..20 bytes.
  static MwPacket numbered(uint64_t n) {
    MwPacket p;
    p.size = uint8_t(6 + n % 15);
    p.data[0] = 0x03;
    p.data[1] = 0x04;
    for (int i = 0; i < 4; ++i) p.data[2 + i] = uint8_t(n >> (8 * i));
    for (size_t i = 6; i < p.size; ++i) p.data[i] = (i % 2) ? kUsbFrameStart : kUsbFrameEnd;
    return p;
  }

 private:
  mutable std::mutex m_;
  std::vector<Bytes> commands_;
  std::vector<MwPacket> queued_;
  int64_t period_ns_ = 0, next_ns_ = 0;
  uint64_t sent_ = 0, total_ = 0;
  int disconnects_ = 0;
};

uint32_t seqOf(const LinkPacket& p) {
  return uint32_t(p.data[2]) | uint32_t(p.data[3]) << 8 | uint32_t(p.data[4]) << 16 |
         uint32_t(p.data[5]) << 24;
}

struct Rig {
  std::shared_ptr<TestPeripheral> peripheral = std::make_shared<TestPeripheral>();
  PtyBoard board;
  explicit Rig(PtyBoardOptions o = {}) : board(peripheral, std::move(o)) {}
  std::unique_ptr<MetaWearLink> connect(int identify_timeout_ms = 1000) {
    return connectUsb(UsbLinkOptions{board.path(), identify_timeout_ms});
  }
};

LinkFault faultOf(const std::function<void()>& f, std::string* what = nullptr) {
  try {
    f();
  } catch (const LinkError& e) {
    if (what != nullptr) *what = e.what();
    return e.fault();
  }
  return LinkFault::kNone;
}

TEST(UsbLink, IdentifiesTheBoardThroughTheStableName) {
  Rig rig;
  auto link = rig.connect();
  const LinkDeviceInfo info = link->deviceInfo();
  EXPECT_EQ(info.manufacturer, "MbientLab");
  EXPECT_EQ(info.model_number, "8");
  EXPECT_EQ(info.hardware, "0.1");
  EXPECT_EQ(info.firmware, "1.7.3");
  EXPECT_EQ(info.serial, "C84B00000001");
  EXPECT_NE(link->describe().find(rig.board.path()), std::string::npos);
  EXPECT_NE(link->describe().find("C84B00000001"), std::string::npos);
  EXPECT_EQ(rig.board.counters().identify_requests, 1u);
}

TEST(UsbLink, WritesReachThePeripheralByteExact) {
  Rig rig;
  auto link = rig.connect();
  std::vector<Bytes> sent;
  for (size_t n = 1; n <= kMaxPacket; ++n) {
    sent.push_back(payloadOfSize(n, uint8_t(n * 5)));
    link->write(sent.back().data(), n);
  }
  sent.push_back({'?', '\n'});  // a command that looks like the identity query
  link->write(sent.back().data(), 2);
  ASSERT_TRUE(rig.board.waitFor([&](const PtyBoardCounters& c) { return c.commands >= 21; }, 2000));
  EXPECT_EQ(rig.peripheral->commands(), sent);
  EXPECT_EQ(rig.board.counters().identify_requests, 1u);
  EXPECT_EQ(rig.board.counters().malformed, 0u);
  const uint8_t none[1] = {};
  EXPECT_THROW(link->write(none, 0), std::invalid_argument);
}

TEST(UsbLink, NotificationsArriveStampedMonotonic) {
  Rig rig;
  auto link = rig.connect();
  const int64_t before = monoNs();
  for (uint64_t i = 0; i < 10; ++i) rig.peripheral->queue(TestPeripheral::numbered(i));
  LinkPacket p;
  int64_t last = before;
  for (uint32_t i = 0; i < 10; ++i) {
    ASSERT_TRUE(link->read(&p, 2000)) << i;
    EXPECT_EQ(seqOf(p), i);
    EXPECT_EQ(p.size, TestPeripheral::numbered(i).size);
    EXPECT_GE(p.t_ns, last);
    EXPECT_LE(p.t_ns, monoNs());
    last = p.t_ns;
  }
  EXPECT_FALSE(link->read(&p, 20));  // nothing more: a timeout, not an error
}

TEST(UsbLink, SurvivesGarbageAndFramesSplitAcrossWrites) {
  Rig rig;
  auto link = rig.connect();
  rig.board.splitWrites(3);
  rig.board.injectGarbage({0x00, kUsbFrameStart, 0x30, 0x0A, 'x', kUsbFrameStart, 0x02, 0x01});
  for (uint64_t i = 0; i < 20; ++i) rig.peripheral->queue(TestPeripheral::numbered(i));
  LinkPacket p;
  uint32_t next = 0;
  while (next < 20 && link->read(&p, 2000)) {
    // The garbage's false start "1F 02 01" swallows at most the first frame's first bytes.
    if (seqOf(p) == next || (next == 0 && seqOf(p) == 1)) {
      next = seqOf(p) + 1;
    } else {
      ADD_FAILURE() << "got " << seqOf(p) << " wanting " << next;
    }
  }
  EXPECT_EQ(next, 20u);
}

TEST(UsbLink, IdentifiesWhileTheBoardIsStillStreaming) {
  Rig rig;
  rig.peripheral->stream(1'000'000, 100'000);  // left running by an earlier session
  ASSERT_TRUE(
      rig.board.waitFor([](const PtyBoardCounters& c) { return c.packets_sent > 50; }, 2000));
  auto link = rig.connect();
  EXPECT_EQ(link->deviceInfo().serial, "C84B00000001");
  LinkPacket p;
  ASSERT_TRUE(link->read(&p, 1000));
  EXPECT_EQ(p.data[0], 0x03);
}

TEST(UsbLink, ThousandPacketsPerSecondForTwoSecondsNoneLost) {
  PtyBoardOptions one_mbaud;
  one_mbaud.bytes_per_s = 100'000;  // 1 000 000 baud 8N1
  Rig rig(one_mbaud);
  auto link = rig.connect();
  constexpr uint32_t kCount = 2000;
  rig.peripheral->stream(1'000'000, kCount);
  LinkPacket p;
  uint32_t next = 0;
  int64_t last = 0;
  const int64_t t0 = monoNs();
  while (next < kCount && link->read(&p, 500)) {
    ASSERT_EQ(seqOf(p), next) << "lost or reordered";
    ASSERT_GE(p.t_ns, last);
    last = p.t_ns;
    ++next;
  }
  const double seconds = double(monoNs() - t0) * 1e-9;
  EXPECT_EQ(next, kCount);
  EXPECT_EQ(rig.board.counters().packets_sent, kCount);
  EXPECT_LT(seconds, 3.0);
}

TEST(UsbLink, TheLookAlikeHoldsToOneMbaud) {
  // What the rate test leans on: a burst leaves no faster than 100 000 bytes/s.
  PtyBoardOptions one_mbaud;
  one_mbaud.bytes_per_s = 100'000;
  Rig rig(one_mbaud);
  auto link = rig.connect();
  size_t bytes = 0;
  for (uint64_t i = 0; i < 500; ++i) {
    rig.peripheral->queue(TestPeripheral::numbered(i));
    bytes += TestPeripheral::numbered(i).size + 3u;
  }
  const int64_t t0 = monoNs();
  LinkPacket p;
  uint32_t got = 0;
  while (got < 500 && link->read(&p, 1000)) ++got;
  const double seconds = double(monoNs() - t0) * 1e-9;
  EXPECT_EQ(got, 500u);
  EXPECT_GE(seconds, double(bytes) / 100'000 * 0.9) << bytes << " bytes";
}

TEST(UsbLink, AnUnplugIsLostAtOnceNotAtTheReadTimeout) {
  Rig rig;
  auto link = rig.connect();
  auto reader = std::async(std::launch::async, [&] {
    LinkPacket p;
    try {
      while (true) link->read(&p, 5000);
    } catch (const LinkError& e) {
      return std::make_pair(e.fault(), monoNs());
    }
  });
  const int64_t t0 = monoNs();
  rig.board.unplug();
  ASSERT_EQ(reader.wait_for(std::chrono::seconds(2)), std::future_status::ready);
  const auto [fault, t1] = reader.get();
  EXPECT_EQ(fault, LinkFault::kLost);
  // Tens of ms on a quiet host; the read's own 5 s timeout is what a missed unplug would be.
  EXPECT_LT(t1 - t0, 1'000'000'000) << (t1 - t0) / 1e6 << " ms";
  EXPECT_EQ(rig.peripheral->disconnects(), 1);
  EXPECT_EQ(faultOf([&] { link->write(payloadOfSize(2, 0).data(), 2); }), LinkFault::kLost);
}

TEST(UsbLink, ReconnectsThroughTheSymlinkAfterReplug) {
  Rig rig;
  auto link = rig.connect();
  const std::string first = rig.board.slavePath();
  rig.board.unplug();
  std::string what;
  EXPECT_EQ(faultOf([&] { rig.connect(); }, &what), LinkFault::kNoService);
  EXPECT_NE(what.find(rig.board.path()), std::string::npos) << what;
  rig.board.replug();
  link = rig.connect();
  EXPECT_EQ(link->deviceInfo().serial, "C84B00000001");
  const Bytes cmd = {0x0B, 0x84};
  link->write(cmd.data(), cmd.size());
  ASSERT_TRUE(rig.board.waitFor([](const PtyBoardCounters& c) { return c.commands >= 1; }, 2000));
  EXPECT_EQ(rig.peripheral->commands().back(), cmd);
  EXPECT_EQ(rig.board.counters().plugs, 2u);
  (void)first;
}

TEST(UsbLink, NoIdentityIsATimeoutNamingThePath) {
  PtyBoardOptions silent;
  silent.answer_identity = false;
  Rig rig(silent);
  std::string what;
  const int64_t t0 = monoNs();
  EXPECT_EQ(faultOf([&] { rig.connect(200); }, &what), LinkFault::kTimeout);
  EXPECT_LT(monoNs() - t0, 1'000'000'000);
  EXPECT_NE(what.find(rig.board.path()), std::string::npos) << what;
  EXPECT_NE(what.find("not a MetaMotion S?"), std::string::npos) << what;
}

TEST(UsbLink, AnotherLineIsAProtocolError) {
  PtyBoardOptions odd;
  odd.identity_line = "OK";
  Rig rig(odd);
  std::string what;
  EXPECT_EQ(faultOf([&] { rig.connect(200); }, &what), LinkFault::kProtocol);
  EXPECT_NE(what.find("\"OK\""), std::string::npos) << what;
}

TEST(UsbLink, MissingPathIsNoService) {
  std::string what;
  const std::string path = "/dev/serial/by-id/usb-MbientLab_nothing-here-if00";
  EXPECT_EQ(faultOf([&] { connectUsb({path}); }, &what), LinkFault::kNoService);
  EXPECT_NE(what.find(path), std::string::npos) << what;
}

TEST(UsbLink, ARegularFileIsNotASerialPort) {
  char name[] = "/tmp/trocar-usb-file-XXXXXX";
  const int fd = mkstemp(name);
  ASSERT_GE(fd, 0);
  close(fd);
  EXPECT_EQ(faultOf([&] { connectUsb({name}); }), LinkFault::kProtocol);
  unlink(name);
}

/// connectUsb on `path` as the user nobody: 0 kPermission naming dialout, 1 anything else,
/// 77 the child could not drop root.
int permissionAsNobody(const std::string& path) {
  const pid_t pid = fork();
  if (pid == 0) {
    if (setgid(65534) != 0 || setuid(65534) != 0) _exit(77);
    std::string what;
    const LinkFault f = faultOf([&] { connectUsb({path}); }, &what);
    _exit(f == LinkFault::kPermission && what.find("dialout") != std::string::npos ? 0 : 1);
  }
  int status = 0;
  waitpid(pid, &status, 0);
  return WIFEXITED(status) ? WEXITSTATUS(status) : 1;
}

TEST(UsbLink, PermissionDeniedNamesTheDialoutGroup) {
  char name[] = "/tmp/trocar-usb-perm-XXXXXX";
  const int fd = mkstemp(name);
  ASSERT_GE(fd, 0);
  close(fd);
  ASSERT_EQ(chmod(name, 0), 0);
  if (geteuid() != 0) {
    std::string what;
    EXPECT_EQ(faultOf([&] { connectUsb({name}); }, &what), LinkFault::kPermission);
    EXPECT_NE(what.find("dialout"), std::string::npos) << what;
    EXPECT_NE(what.find(name), std::string::npos) << what;
  } else {
    // Root opens a mode-000 file anyway (CAP_DAC_OVERRIDE): try as nobody in a child.
    const int rc = permissionAsNobody(name);
    if (rc == 77) {
      unlink(name);
      GTEST_SKIP() << "running as root without CAP_SETUID: root ignores file permissions, "
                      "so EACCES cannot be provoked";
    }
    EXPECT_EQ(rc, 0) << "as nobody: not kPermission naming dialout";
  }
  unlink(name);
}

TEST(UsbLink, UnknownSerialIsNotFoundListingWhatWasFound) {
  std::string what;
  EXPECT_EQ(faultOf([&] { connectUsb({"c8:4b:00:00:00:99"}); }, &what), LinkFault::kNotFound);
  EXPECT_NE(what.find("C84B00000099"), std::string::npos) << what;
  EXPECT_NE(what.find("1915:d978"), std::string::npos) << what;  // "no MetaMotion S (...)"
}

bool aMetaMotionSIsPlugged() {
  std::error_code ec;
  for (const auto& e : std::filesystem::directory_iterator("/sys/bus/usb/devices", ec)) {
    std::ifstream v(e.path() / "idVendor"), p(e.path() / "idProduct");
    std::string vid, pid;
    v >> vid;
    p >> pid;
    if (vid == "1915" && (pid == "d978" || pid == "D978")) return true;
  }
  return false;
}

TEST(UsbLink, ListUsbBoardsNeverThrows) {
  std::vector<UsbBoardSighting> boards;
  EXPECT_NO_THROW(boards = listUsbBoards());
  if (!aMetaMotionSIsPlugged()) {
    EXPECT_TRUE(boards.empty());
  }
  for (const auto& b : boards) {
    EXPECT_FALSE(b.serial.empty());
  }
}

}  // namespace
}  // namespace trocar
