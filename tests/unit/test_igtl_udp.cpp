// UdpPublisher: real datagrams on loopback, decoded by libopenigtlink; errors counted, not thrown.
#include <arpa/inet.h>
#include <gtest/gtest.h>
#include <netinet/in.h>
#include <sys/socket.h>
#include <unistd.h>

#include <cerrno>
#include <chrono>
#include <cstring>
#include <stdexcept>
#include <thread>

#include "core/publish/igtl_codec.h"
#include "core/publish/udp_publisher.h"
#include "igtl_oracle.h"

namespace trocar {
namespace {

/// A UDP socket bound to addr:0 (ephemeral port) with a receive timeout.
struct Receiver {
  int fd = -1;
  uint16_t port = 0;
  explicit Receiver(const char* addr = "127.0.0.1") {
    fd = socket(AF_INET, SOCK_DGRAM | SOCK_CLOEXEC, 0);
    sockaddr_in a{};
    a.sin_family = AF_INET;
    inet_pton(AF_INET, addr, &a.sin_addr);
    EXPECT_EQ(bind(fd, reinterpret_cast<sockaddr*>(&a), sizeof(a)), 0);
    socklen_t len = sizeof(a);
    getsockname(fd, reinterpret_cast<sockaddr*>(&a), &len);
    port = ntohs(a.sin_port);
    timeval tv{2, 0};
    setsockopt(fd, SOL_SOCKET, SO_RCVTIMEO, &tv, sizeof(tv));
  }
  ~Receiver() { close(fd); }
  ssize_t receive(uint8_t* buf, size_t size) { return recv(fd, buf, size, 0); }
};

/// A loopback port nobody listens on (bound, then released).
uint16_t deadPort() {
  Receiver r;
  return r.port;
}

TEST(UdpPublisher, LibigtlDecodesOurDatagrams) {
  Receiver rx;
  UdpPublisherOptions o;
  o.destinations = {"127.0.0.1:" + std::to_string(rx.port)};
  UdpPublisher pub(o);
  ASSERT_EQ(pub.destinationCount(), 1u);
  EXPECT_EQ(pub.destinationAddress(0), "127.0.0.1:" + std::to_string(rx.port));
  std::mt19937 rng(5);
  for (int k = 0; k < 50; ++k) {
    const SE3d T_w_c = igtl_test::randomPose(rng);
    const uint64_t stamp = (uint64_t(1'700'000'000) << 32) + uint64_t(k) * 0x1234567;
    IgtlTransformBuffer msg;
    encodeIgtlTransform("TrocarCamera", stamp, T_w_c, &msg);
    ASSERT_EQ(pub.publish(msg), 1u);
    uint8_t buf[2048];
    const ssize_t n = rx.receive(buf, sizeof(buf));
    ASSERT_EQ(n, ssize_t(kIgtlTransformMessageSize)) << "one message per datagram";
    igtl_test::expectSame(igtl_test::unpackWithLibigtl(buf, size_t(n)), "TrocarCamera", stamp,
                          T_w_c);
  }
  EXPECT_EQ(pub.counters(0).sent, 50u);
  EXPECT_EQ(pub.counters(0).errors, 0u);
}

TEST(UdpPublisher, UnreachableDestinationIsCountedNotThrown) {
  Receiver rx;
  UdpPublisherOptions o;
  o.destinations = {"127.0.0.1:" + std::to_string(deadPort()),
                    "localhost:" + std::to_string(rx.port)};
  UdpPublisher pub(o);
  IgtlTransformBuffer msg;
  encodeIgtlTransform("TrocarCamera", 1, SE3d(), &msg);
  // The ICMP port-unreachable of one send fails a later send with ECONNREFUSED.
  int calls = 0;
  while (pub.counters(0).errors == 0 && calls < 1000) {
    pub.publish(msg);
    ++calls;
    if (pub.counters(0).errors == 0) std::this_thread::sleep_for(std::chrono::milliseconds(1));
  }
  for (int i = 0; i < 10; ++i, ++calls) pub.publish(msg);
  const UdpPublisher::Counters dead = pub.counters(0);
  EXPECT_GE(dead.errors, 1u);
  EXPECT_EQ(dead.last_errno, ECONNREFUSED);
  EXPECT_EQ(dead.sent + dead.errors, uint64_t(calls));
  // The other destination is unaffected and got every datagram.
  const UdpPublisher::Counters live = pub.counters(1);
  EXPECT_EQ(live.sent, uint64_t(calls));
  EXPECT_EQ(live.errors, 0u);
  uint8_t buf[256];
  for (int i = 0; i < calls; ++i) ASSERT_EQ(rx.receive(buf, sizeof(buf)), 106);
}

TEST(UdpPublisher, MulticastLoopback) {
  const char* group = "239.255.42.42";
  Receiver rx("0.0.0.0");
  ip_mreq mreq{};
  inet_pton(AF_INET, group, &mreq.imr_multiaddr);
  inet_pton(AF_INET, "127.0.0.1", &mreq.imr_interface);
  if (setsockopt(rx.fd, IPPROTO_IP, IP_ADD_MEMBERSHIP, &mreq, sizeof(mreq)) != 0)
    GTEST_SKIP() << "cannot join a multicast group on lo: " << std::strerror(errno);
  UdpPublisherOptions o;
  o.destinations = {std::string(group) + ":" + std::to_string(rx.port)};
  o.multicast_interface = "127.0.0.1";
  o.multicast_loopback = true;
  o.multicast_ttl = 0;  // never leaves this host
  UdpPublisher pub(o);
  IgtlTransformBuffer msg;
  const SE3d T(SO3d::exp(Eigen::Vector3d(0.1, 0.2, 0.3)), Eigen::Vector3d(0.01, 0.02, 0.03));
  encodeIgtlTransform("TrocarCamera", 99ull << 32, T, &msg);
  if (pub.publish(msg) != 1)
    GTEST_SKIP() << "no multicast route via lo: " << std::strerror(pub.counters(0).last_errno);
  uint8_t buf[256];
  const ssize_t n = rx.receive(buf, sizeof(buf));
  if (n < 0) GTEST_SKIP() << "multicast not delivered on lo in this network namespace";
  ASSERT_EQ(n, 106);
  igtl_test::expectSame(igtl_test::unpackWithLibigtl(buf, size_t(n)), "TrocarCamera", 99ull << 32,
                        T);
}

TEST(UdpPublisher, ConstructionErrorsNameTheDestination) {
  auto message = [](const std::string& dest) {
    UdpPublisherOptions o;
    o.destinations = {dest};
    try {
      UdpPublisher p(o);
    } catch (const std::runtime_error& e) {
      return std::string(e.what());
    }
    return std::string("no error");
  };
  for (const char* bad : {"127.0.0.1", "127.0.0.1:", "127.0.0.1:0", "127.0.0.1:65536",
                          "127.0.0.1:12x", "no-such-host.invalid:18944"}) {
    const std::string m = message(bad);
    EXPECT_NE(m, "no error") << bad;
    EXPECT_NE(m.find(bad), std::string::npos) << m;
  }
  UdpPublisherOptions o;
  o.destinations = {"239.1.2.3:5000"};
  o.multicast_interface = "eth-what";
  EXPECT_THROW(UdpPublisher{o}, std::runtime_error);
}

}  // namespace
}  // namespace trocar
