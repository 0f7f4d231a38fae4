// IgtlServer: a stream of poses read by libopenigtlink's own client, allowlist, connection
// limit, slow-client drop, the idle policy (stalled readers, silent squatters), refusals and
// drops logged, incoming bytes ignored. Waits are bounded by counts, not by time, except where
// the time is what is tested (the idle timeout).
#include <arpa/inet.h>
#include <gtest/gtest.h>
#include <igtlClientSocket.h>
#include <igtlTransformMessage.h>
#include <netinet/in.h>
#include <poll.h>
#include <sys/socket.h>
#include <unistd.h>

#include <atomic>
#include <chrono>
#include <functional>
#include <mutex>
#include <stdexcept>
#include <string>
#include <thread>
#include <vector>

#include "core/publish/igtl_codec.h"
#include "core/publish/igtl_server.h"
#include "igtl_oracle.h"

namespace trocar {
namespace {

/// Runs service() on its own thread, as the daemon's publisher thread does.
class ServiceThread {
 public:
  explicit ServiceThread(IgtlServer& s)
      : server_(s), thread_([this] {
          while (!stop_.load()) server_.service(100);
        }) {}
  ~ServiceThread() {
    stop_.store(true);
    server_.wake();
    thread_.join();
  }

 private:
  IgtlServer& server_;
  std::atomic<bool> stop_{false};
  std::thread thread_;
};

/// Polls `done` up to ~5 s (a bound so a broken server fails instead of hanging).
bool eventually(const std::function<bool()>& done) {
  for (int i = 0; i < 5000; ++i) {
    if (done()) return true;
    std::this_thread::sleep_for(std::chrono::milliseconds(1));
  }
  return done();
}

/// A plain TCP client to 127.0.0.1:port, from `source` (any 127/8 address works on lo).
int connectRaw(uint16_t port, const char* source = nullptr, int rcvbuf = 0) {
  const int fd = socket(AF_INET, SOCK_STREAM | SOCK_CLOEXEC, 0);
  if (rcvbuf > 0) setsockopt(fd, SOL_SOCKET, SO_RCVBUF, &rcvbuf, sizeof(rcvbuf));
  if (source) {
    sockaddr_in a{};
    a.sin_family = AF_INET;
    inet_pton(AF_INET, source, &a.sin_addr);
    EXPECT_EQ(bind(fd, reinterpret_cast<sockaddr*>(&a), sizeof(a)), 0);
  }
  sockaddr_in a{};
  a.sin_family = AF_INET;
  a.sin_port = htons(port);
  inet_pton(AF_INET, "127.0.0.1", &a.sin_addr);
  EXPECT_EQ(connect(fd, reinterpret_cast<sockaddr*>(&a), sizeof(a)), 0) << std::strerror(errno);
  return fd;
}

/// True once the server has closed `fd` (EOF or reset), false on a 5 s timeout or data.
bool closedByServer(int fd) {
  pollfd p{fd, POLLIN, 0};
  if (poll(&p, 1, 5000) != 1) return false;
  char c;
  return recv(fd, &c, 1, 0) <= 0;
}

/// Reads and discards until the server's close (EOF or reset); false on a 5 s silence.
bool drainedToEof(int fd) {
  uint8_t buf[65536];
  for (;;) {
    pollfd p{fd, POLLIN, 0};
    if (poll(&p, 1, 5000) != 1) return false;
    const ssize_t n = recv(fd, buf, sizeof(buf), 0);
    if (n <= 0) return n == 0 || errno == ECONNRESET;
  }
}

IgtlServerOptions testOptions() {
  IgtlServerOptions o;
  o.port = 0;  // ephemeral
  return o;
}

/// The server's log lines (written by its service thread, read by the test).
class LogCapture {
 public:
  void attach(IgtlServerOptions& o) {
    o.log = [this](const std::string& line) {
      std::lock_guard<std::mutex> lock(mutex_);
      lines_.push_back(line);
    };
  }
  std::vector<std::string> lines() const {
    std::lock_guard<std::mutex> lock(mutex_);
    return lines_;
  }
  /// Lines containing every one of `parts`.
  int count(std::initializer_list<std::string> parts) const {
    int n = 0;
    for (const std::string& l : lines()) {
      bool all = true;
      for (const std::string& p : parts) all = all && l.find(p) != std::string::npos;
      n += all ? 1 : 0;
    }
    return n;
  }

 private:
  mutable std::mutex mutex_;
  std::vector<std::string> lines_;
};

/// "127.0.0.1:PORT" of our end of `fd`, as the server names its peer.
std::string localAddress(int fd) {
  sockaddr_in a{};
  socklen_t len = sizeof(a);
  getsockname(fd, reinterpret_cast<sockaddr*>(&a), &len);
  char ip[INET_ADDRSTRLEN] = {};
  inet_ntop(AF_INET, &a.sin_addr, ip, sizeof(ip));
  return std::string(ip) + ":" + std::to_string(ntohs(a.sin_port));
}

struct Sent {
  uint64_t stamp;
  SE3d T;
};

TEST(IgtlServer, LibigtlClientReadsEveryPose) {
  IgtlServer server(testOptions());
  ServiceThread st(server);
  igtl::ClientSocket::Pointer client = igtl::ClientSocket::New();
  ASSERT_EQ(client->ConnectToServer("127.0.0.1", server.port()), 0);
  client->SetReceiveTimeout(5000);
  ASSERT_TRUE(eventually([&] { return server.counters().clients == 1; }));

  constexpr int kPoses = 500;
  std::mt19937 rng(9);
  std::vector<Sent> sent;
  for (int k = 0; k < kPoses; ++k) {
    sent.push_back(
        {(uint64_t(1'700'000'000 + k / 30) << 32) | uint64_t(rng()), igtl_test::randomPose(rng)});
    IgtlTransformBuffer msg;
    encodeIgtlTransform("TrocarCamera", sent.back().stamp, sent.back().T, &msg);
    ASSERT_TRUE(server.publish(msg));
    if (k % 100 == 99) {  // let the ring (256) drain; the odometry thread runs at ~30-60 Hz
      ASSERT_TRUE(eventually([&] { return server.counters().messages_to_clients > uint64_t(k); }));
    }
  }
  // Read as a Slicer-like client: header, then GetBodySizeToRead() bytes, CRC checked.
  for (int k = 0; k < kPoses; ++k) {
    igtl::MessageHeader::Pointer h = igtl::MessageHeader::New();
    h->InitPack();
    ASSERT_EQ(client->Receive(h->GetPackPointer(), h->GetPackSize()), h->GetPackSize()) << k;
    h->Unpack();
    ASSERT_STREQ(h->GetDeviceType(), "TRANSFORM");
    igtl::TransformMessage::Pointer t = igtl::TransformMessage::New();
    t->SetMessageHeader(h);
    t->AllocatePack();
    ASSERT_EQ(client->Receive(t->GetPackBodyPointer(), t->GetPackBodySize()), t->GetPackBodySize());
    ASSERT_TRUE(t->Unpack(1) & igtl::MessageHeader::UNPACK_BODY) << k;
    igtl_test::OracleTransform o;
    o.body_ok = true;
    o.type = t->GetDeviceType();
    o.device = t->GetDeviceName();
    t->GetTimeStamp(&o.sec, &o.frac);
    t->GetMatrix(o.m);
    igtl_test::expectSame(o, "TrocarCamera", sent[size_t(k)].stamp, sent[size_t(k)].T);
  }
  const IgtlServer::Counters c = server.counters();
  EXPECT_EQ(c.published, uint64_t(kPoses));
  EXPECT_EQ(c.queue_full, 0u);
  EXPECT_EQ(c.bytes_sent, uint64_t(kPoses) * kIgtlTransformMessageSize);
  client->CloseSocket();
  EXPECT_TRUE(eventually([&] {
    const IgtlServer::Counters c = server.counters();
    return c.disconnected == 1 && c.clients == 0;
  }));
}

TEST(IgtlServer, ClientOutsideAllowlistIsRefused) {
  IgtlServerOptions o = testOptions();
  o.allowlist = {"127.0.0.2"};
  IgtlServer server(o);
  ServiceThread st(server);
  const int refused = connectRaw(server.port());  // from 127.0.0.1
  EXPECT_TRUE(closedByServer(refused));
  EXPECT_EQ(server.counters().refused_allowlist, 1u);
  close(refused);
  const int admitted = connectRaw(server.port(), "127.0.0.2");
  ASSERT_TRUE(eventually([&] { return server.counters().accepted == 1; }));
  EXPECT_EQ(server.counters().clients, 1);
  EXPECT_EQ(server.counters().refused_allowlist, 1u);
  close(admitted);
}

TEST(IgtlServer, CidrAllowlistAndEmptyList) {
  IgtlServerOptions o = testOptions();
  o.allowlist = {"10.0.0.0/8", "127.0.0.0/30"};  // 127.0.0.0 - 127.0.0.3
  IgtlServer server(o);
  ServiceThread st(server);
  const int in = connectRaw(server.port(), "127.0.0.3");
  const int out = connectRaw(server.port(), "127.0.0.4");
  EXPECT_TRUE(closedByServer(out));
  ASSERT_TRUE(eventually([&] { return server.counters().accepted == 1; }));
  EXPECT_EQ(server.counters().refused_allowlist, 1u);
  close(in);
  close(out);

  IgtlServerOptions none = testOptions();
  none.allowlist = {};
  IgtlServer closed(none);
  ServiceThread st2(closed);
  const int fd = connectRaw(closed.port());
  EXPECT_TRUE(closedByServer(fd));
  EXPECT_EQ(closed.counters().refused_allowlist, 1u);
  close(fd);
}

TEST(IgtlServer, ConnectionLimit) {
  IgtlServerOptions o = testOptions();
  o.max_clients = 2;
  IgtlServer server(o);
  ServiceThread st(server);
  const int a = connectRaw(server.port());
  const int b = connectRaw(server.port());
  ASSERT_TRUE(eventually([&] { return server.counters().accepted == 2; }));
  const int c = connectRaw(server.port());
  EXPECT_TRUE(closedByServer(c));
  EXPECT_EQ(server.counters().refused_limit, 1u);
  EXPECT_EQ(server.counters().clients, 2);
  close(a);  // frees a slot
  ASSERT_TRUE(eventually([&] { return server.counters().clients == 1; }));
  const int d = connectRaw(server.port());
  ASSERT_TRUE(eventually([&] { return server.counters().accepted == 3; }));
  EXPECT_EQ(server.counters().clients, 2);
  close(b);
  close(c);
  close(d);
}

TEST(IgtlServer, StalledClientIsDroppedOthersKeepReceiving) {
  IgtlServerOptions o = testOptions();
  o.client_buffer_bytes = 4096;
  o.socket_send_buffer_bytes = 4096;
  o.idle_timeout_ms = 0;  // the full buffer alone (the stall rule has its own test)
  IgtlServer server(o);
  // Synchronous service here: the test is both the odometry and the publisher thread.
  const int stalled = connectRaw(server.port(), nullptr, 4096);  // never reads
  const int reader = connectRaw(server.port());
  while (server.counters().accepted < 2) server.service(100);

  std::atomic<int> received{0};
  std::thread read_thread([&] {
    uint8_t buf[kIgtlTransformMessageSize];
    size_t have = 0;
    pollfd p{reader, POLLIN, 0};
    while (poll(&p, 1, 5000) == 1) {
      const ssize_t n = recv(reader, buf + have, sizeof(buf) - have, 0);
      if (n <= 0) return;
      have += size_t(n);
      if (have == sizeof(buf)) {
        IgtlTransform t;
        if (decodeIgtlTransform(buf, &t) != IgtlDecodeError::kOk ||
            t.header.timestamp != uint64_t(received.load() + 1))
          return;  // out of order or corrupt: the count stops, the test fails
        have = 0;
        received.fetch_add(1);
      }
    }
  });

  // Publish in lock-step with the healthy reader until the stalled one is dropped; every
  // publish() returns (true) whatever the stalled client does.
  int calls = 0;
  int after_drop = 0;
  while (calls < 20000 && after_drop < 200) {
    IgtlTransformBuffer msg;
    encodeIgtlTransform("TrocarCamera", uint64_t(calls + 1), SE3d(), &msg);
    ASSERT_TRUE(server.publish(msg));
    ++calls;
    for (int spin = 0; received.load() < calls && spin < 5000; ++spin) server.service(1);
    ASSERT_EQ(received.load(), calls) << "healthy client held back";
    if (server.counters().dropped_slow > 0) ++after_drop;
  }
  const IgtlServer::Counters c = server.counters();
  EXPECT_EQ(c.dropped_slow, 1u);
  EXPECT_EQ(c.clients, 1);
  EXPECT_EQ(c.published, uint64_t(calls));
  EXPECT_EQ(c.queue_full, 0u);
  EXPECT_TRUE(drainedToEof(stalled));  // its unread backlog, then the server's close
  std::printf("stalled client dropped after %d poses\n", calls - after_drop);
  shutdown(reader, SHUT_RDWR);
  read_thread.join();
  close(reader);
  close(stalled);
}

// Four connections that never send or read hold every slot; once they have been silent for the
// idle timeout, each newcomer takes one of their slots (oldest silence first), and a real
// client then receives poses. Before the timeout a newcomer is refused, and logged.
TEST(IgtlServer, SilentSquattersGiveTheirSlotsToRealClients) {
  IgtlServerOptions o = testOptions();
  o.max_clients = 4;
  o.idle_timeout_ms = 500;
  LogCapture log;
  log.attach(o);
  IgtlServer server(o);
  ServiceThread st(server);
  std::vector<int> squatters;
  for (int i = 0; i < 4; ++i) {
    squatters.push_back(connectRaw(server.port()));
    ASSERT_TRUE(eventually([&] { return server.counters().accepted == uint64_t(i + 1); }));
  }
  const int early = connectRaw(server.port());  // before the timeout: refused
  EXPECT_TRUE(closedByServer(early));
  EXPECT_EQ(server.counters().refused_limit, 1u);
  EXPECT_EQ(log.count({"refused", localAddress(early)}), 1)
      << ::testing::PrintToString(log.lines());
  close(early);

  std::this_thread::sleep_for(std::chrono::milliseconds(700));
  igtl::ClientSocket::Pointer slicer = igtl::ClientSocket::New();
  ASSERT_EQ(slicer->ConnectToServer("127.0.0.1", server.port()), 0);
  slicer->SetReceiveTimeout(5000);
  ASSERT_TRUE(eventually([&] { return server.counters().accepted == 5; }));
  EXPECT_TRUE(closedByServer(squatters[0]));  // the longest silent
  std::vector<int> readers;
  for (int i = 0; i < 3; ++i) {
    readers.push_back(connectRaw(server.port()));
    ASSERT_TRUE(eventually([&] { return server.counters().accepted == uint64_t(6 + i); }));
  }
  for (int fd : squatters) EXPECT_TRUE(closedByServer(fd));
  const IgtlServer::Counters c = server.counters();
  EXPECT_EQ(c.dropped_idle, 4u);
  EXPECT_EQ(c.refused_limit, 1u);
  EXPECT_EQ(c.clients, 4);
  for (int fd : squatters) EXPECT_EQ(log.count({"dropped", "silent", localAddress(fd)}), 1);

  IgtlTransformBuffer msg;
  encodeIgtlTransform("TrocarCamera", 5ull << 32, SE3d(), &msg);
  ASSERT_TRUE(server.publish(msg));
  uint8_t buf[kIgtlTransformMessageSize];
  ASSERT_EQ(slicer->Receive(buf, int(sizeof(buf))), int(sizeof(buf)));
  igtl_test::expectSame(igtl_test::unpackWithLibigtl(buf, sizeof(buf)), "TrocarCamera", 5ull << 32,
                        SE3d());
  slicer->CloseSocket();
  for (int fd : squatters) close(fd);
  for (int fd : readers) close(fd);
}

// A receiver that reads every pose (and never sends, as Slicer may not) keeps its slot while
// poses flow, however long it has been connected: a newcomer is refused instead.
TEST(IgtlServer, ReadingReceiverKeepsItsSlot) {
  IgtlServerOptions o = testOptions();
  o.max_clients = 1;
  o.idle_timeout_ms = 500;
  IgtlServer server(o);
  ServiceThread st(server);
  const int reader = connectRaw(server.port());
  ASSERT_TRUE(eventually([&] { return server.counters().accepted == 1; }));
  std::atomic<bool> stop{false};
  std::atomic<uint64_t> bytes{0};
  std::thread read_thread([&] {
    uint8_t b[4096];
    while (!stop.load()) {
      pollfd p{reader, POLLIN, 0};
      if (poll(&p, 1, 50) != 1) continue;
      const ssize_t n = recv(reader, b, sizeof(b), 0);
      if (n <= 0) return;
      bytes.fetch_add(uint64_t(n));
    }
  });
  IgtlTransformBuffer msg;
  encodeIgtlTransform("TrocarCamera", 1, SE3d(), &msg);
  const auto t0 = std::chrono::steady_clock::now();
  int newcomers = 0;
  for (int k = 0; std::chrono::steady_clock::now() - t0 < std::chrono::milliseconds(1500); ++k) {
    server.publish(msg);
    if (k % 25 == 24) {  // every 0.25 s, once the reader has been connected beyond the timeout
      const int late = connectRaw(server.port());
      EXPECT_TRUE(closedByServer(late));
      close(late);
      ++newcomers;
    }
    std::this_thread::sleep_for(std::chrono::milliseconds(10));
  }
  const IgtlServer::Counters c = server.counters();
  EXPECT_EQ(c.dropped_idle + c.dropped_stalled + c.dropped_slow, 0u);
  EXPECT_EQ(c.refused_limit, uint64_t(newcomers));
  EXPECT_EQ(c.clients, 1);
  EXPECT_TRUE(eventually(
      [&] { return bytes.load() == c.messages_to_clients * kIgtlTransformMessageSize; }));
  stop.store(true);
  read_thread.join();
  close(reader);
}

// A client that stops reading is dropped once its backlog has not shrunk for the idle timeout
// (here 0.5 s, at 60 Hz): about a second, not the minute its kernel's buffers would take to
// fill; the reader next to it is unaffected. Logged once, by address. `rcvbuf` 0: the
// kernel's own receive buffer, which keeps growing (only its unread queue shows the stall).
void expectStoppedReaderDropped(int rcvbuf) {
  IgtlServerOptions o = testOptions();
  o.idle_timeout_ms = 500;
  o.socket_send_buffer_bytes = 64 * 1024;  // as the daemon sets it: client_buffer_kb
  LogCapture log;
  log.attach(o);
  IgtlServer server(o);
  ServiceThread st(server);
  const int stalled = connectRaw(server.port(), nullptr, rcvbuf);  // never reads
  const int reader = connectRaw(server.port());
  ASSERT_TRUE(eventually([&] { return server.counters().accepted == 2; }));
  std::atomic<bool> stop{false};
  std::thread read_thread([&] {
    uint8_t b[4096];
    while (!stop.load()) {
      pollfd p{reader, POLLIN, 0};
      if (poll(&p, 1, 50) == 1 && recv(reader, b, sizeof(b), 0) <= 0) return;
    }
  });
  IgtlTransformBuffer msg;
  encodeIgtlTransform("TrocarCamera", 1, SE3d(), &msg);
  const auto t0 = std::chrono::steady_clock::now();
  double dropped_after_s = -1;
  while (std::chrono::steady_clock::now() - t0 < std::chrono::seconds(6)) {  // 60 Hz
    server.publish(msg);
    std::this_thread::sleep_for(std::chrono::microseconds(16'667));
    if (server.counters().dropped_stalled > 0) {
      dropped_after_s =
          std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
      break;
    }
  }
  std::printf("stopped reader (rcvbuf %d) dropped after %.2f s\n", rcvbuf, dropped_after_s);
  EXPECT_GT(dropped_after_s, 0.5);  // never before the timeout
  EXPECT_LT(dropped_after_s, 3.0);  // the timeout, two checks and a loaded machine's slack
  const IgtlServer::Counters c = server.counters();
  EXPECT_EQ(c.dropped_stalled, 1u);
  EXPECT_EQ(c.dropped_slow, 0u);
  EXPECT_EQ(c.clients, 1);
  EXPECT_EQ(log.count({"dropped", "stalled", localAddress(stalled)}), 1)
      << ::testing::PrintToString(log.lines());
  EXPECT_TRUE(drainedToEof(stalled));
  stop.store(true);
  read_thread.join();
  close(reader);
  close(stalled);
}

TEST(IgtlServer, ClientThatStopsReadingIsDroppedWithinTheBound) {
  expectStoppedReaderDropped(4096);  // its receive window closes within 0.1 s
}

TEST(IgtlServer, LocalClientThatStopsReadingIsDroppedThoughItsKernelBuffers) {
  expectStoppedReaderDropped(0);  // its window stays open: 60 s held 3,893 poses before
}

// Each refusal is logged once with the peer's address, at most log_burst lines per 10 s; the
// lines not logged are counted in the next one (here: the server's last line).
TEST(IgtlServer, RefusalsAreLoggedOnceEachRateLimited) {
  IgtlServerOptions o = testOptions();
  o.allowlist = {"127.0.0.2"};
  o.log_burst = 3;
  LogCapture log;
  log.attach(o);
  std::vector<std::string> peers;
  {
    IgtlServer server(o);
    ServiceThread st(server);
    for (int i = 0; i < 10; ++i) {
      const int fd = connectRaw(server.port());
      peers.push_back(localAddress(fd));
      EXPECT_TRUE(closedByServer(fd));
      close(fd);
    }
    ASSERT_TRUE(eventually([&] { return server.counters().refused_allowlist == 10; }));
  }
  for (int i = 0; i < 3; ++i) EXPECT_EQ(log.count({"refused", peers[size_t(i)], "allowlist"}), 1);
  EXPECT_EQ(log.count({"refused"}), 3) << ::testing::PrintToString(log.lines());
  EXPECT_EQ(log.count({"7 more"}), 1) << ::testing::PrintToString(log.lines());
}

TEST(IgtlServer, PublishNeverWaitsWithoutServiceThread) {
  IgtlServerOptions o = testOptions();
  o.queue_messages = 16;
  IgtlServer server(o);
  IgtlTransformBuffer msg;
  encodeIgtlTransform("TrocarCamera", 1, SE3d(), &msg);
  int ok = 0;
  for (int i = 0; i < 1000; ++i) ok += server.publish(msg) ? 1 : 0;
  EXPECT_EQ(ok, 16);
  EXPECT_EQ(server.counters().published, 16u);
  EXPECT_EQ(server.counters().queue_full, 984u);
  uint8_t big[300] = {};
  EXPECT_FALSE(server.publish(big));  // longer than a ring slot
}

TEST(IgtlServer, IncomingBytesAreIgnored) {
  IgtlServer server(testOptions());
  ServiceThread st(server);
  igtl::ClientSocket::Pointer client = igtl::ClientSocket::New();
  ASSERT_EQ(client->ConnectToServer("127.0.0.1", server.port()), 0);
  client->SetReceiveTimeout(5000);
  ASSERT_TRUE(eventually([&] { return server.counters().clients == 1; }));
  // What Slicer may send: a GET_TRANSFORM query, a TRANSFORM of its own, then garbage.
  igtl::GetTransformMessage::Pointer get = igtl::GetTransformMessage::New();
  get->SetDeviceName("TrocarCamera");
  get->Pack();
  ASSERT_EQ(client->Send(get->GetPackPointer(), get->GetPackSize()), 1);
  igtl::TransformMessage::Pointer theirs = igtl::TransformMessage::New();
  theirs->SetDeviceName("TrocarCamera");
  theirs->Pack();
  ASSERT_EQ(client->Send(theirs->GetPackPointer(), theirs->GetPackSize()), 1);
  std::vector<uint8_t> junk(100000, 0xAB);
  ASSERT_EQ(client->Send(junk.data(), int(junk.size())), 1);

  const SE3d T(SO3d::exp(Eigen::Vector3d(0.4, 0, 0)), Eigen::Vector3d(0.05, 0, 0.1));
  IgtlTransformBuffer msg;
  encodeIgtlTransform("TrocarCamera", 77ull << 32, T, &msg);
  ASSERT_TRUE(server.publish(msg));
  uint8_t buf[kIgtlTransformMessageSize];
  ASSERT_EQ(client->Receive(buf, int(sizeof(buf))), int(sizeof(buf)));
  igtl_test::expectSame(igtl_test::unpackWithLibigtl(buf, sizeof(buf)), "TrocarCamera", 77ull << 32,
                        T);
  const IgtlServer::Counters c = server.counters();
  EXPECT_EQ(c.clients, 1);
  EXPECT_EQ(c.published, 1u);
  EXPECT_EQ(c.disconnected, 0u);
}

TEST(IgtlServer, ConstructionErrors) {
  for (const char* bad : {"10.0.0.0/33", "10.0.0.0/", "ten.0.0.1", "10.0.0.0/8x"}) {
    IgtlServerOptions o = testOptions();
    o.allowlist = {bad};
    EXPECT_THROW(IgtlServer{o}, std::runtime_error) << bad;
  }
  IgtlServerOptions o = testOptions();
  o.bind_address = "localhost";  // must be an IPv4 literal
  EXPECT_THROW(IgtlServer{o}, std::runtime_error);
  IgtlServer first(testOptions());
  IgtlServerOptions same = testOptions();
  same.port = first.port();
  try {
    IgtlServer second(same);
    ADD_FAILURE() << "second server on the same port";
  } catch (const std::runtime_error& e) {
    EXPECT_NE(std::string(e.what()).find("127.0.0.1:" + std::to_string(first.port())),
              std::string::npos)
        << e.what();
  }
}

}  // namespace
}  // namespace trocar
