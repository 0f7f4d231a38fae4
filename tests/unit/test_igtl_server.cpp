// IgtlServer: a stream of poses read by libopenigtlink's own client, allowlist, connection
// limit, slow-client drop, incoming bytes ignored. Waits are bounded by counts, not by time.
#include <arpa/inet.h>
#include <gtest/gtest.h>
#include <igtlClientSocket.h>
#include <igtlTransformMessage.h>
#include <netinet/in.h>
#include <poll.h>
#include <sys/socket.h>
#include <unistd.h>

#include <atomic>
#include <functional>
#include <stdexcept>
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
