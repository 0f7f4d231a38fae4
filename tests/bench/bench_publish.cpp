// The publishing path as the odometry thread sees it: encode one TRANSFORM, send it as a UDP
// datagram to loopback, hand it to the TCP server (whose service thread runs beside).
#include <arpa/inet.h>
#include <benchmark/benchmark.h>
#include <netinet/in.h>
#include <sys/socket.h>
#include <unistd.h>

#include <atomic>
#include <string>
#include <thread>

#include "core/publish/igtl_clock.h"
#include "core/publish/igtl_codec.h"
#include "core/publish/igtl_server.h"
#include "core/publish/udp_publisher.h"

namespace {

using namespace trocar;

const SE3d kPose(SO3d::exp(Eigen::Vector3d(0.1, 0.2, 0.3)), Eigen::Vector3d(0.01, 0.02, 0.15));

void BM_EncodeTransform(benchmark::State& state) {
  const IgtlClock clock;
  IgtlTransformBuffer buf;
  int64_t t_ns = 0;
  for (auto _ : state) {
    encodeIgtlTransform("TrocarCamera", clock.toIgtl(t_ns += 16'666'667), kPose, &buf);
    benchmark::DoNotOptimize(buf.data());
  }
}
BENCHMARK(BM_EncodeTransform);

void BM_UdpPublishLoopback(benchmark::State& state) {
  // A receiver that never reads: the kernel drops what overflows its buffer, as with a
  // listener that is not keeping up; the sender still pays the whole send path.
  const int rx = socket(AF_INET, SOCK_DGRAM, 0);
  sockaddr_in a{};
  a.sin_family = AF_INET;
  a.sin_addr.s_addr = htonl(INADDR_LOOPBACK);
  bind(rx, reinterpret_cast<sockaddr*>(&a), sizeof(a));
  socklen_t len = sizeof(a);
  getsockname(rx, reinterpret_cast<sockaddr*>(&a), &len);
  UdpPublisherOptions o;
  o.destinations = {"127.0.0.1:" + std::to_string(ntohs(a.sin_port))};
  UdpPublisher pub(o);
  IgtlTransformBuffer buf;
  encodeIgtlTransform("TrocarCamera", 1, kPose, &buf);
  for (auto _ : state) benchmark::DoNotOptimize(pub.publish(buf));
  state.counters["errors"] = double(pub.counters(0).errors);
  close(rx);
}
BENCHMARK(BM_UdpPublishLoopback);

void BM_IgtlServerPublish(benchmark::State& state) {
  IgtlServerOptions o;
  o.port = 0;
  o.queue_messages = 1024;
  IgtlServer server(o);
  std::atomic<bool> stop{false};
  std::thread service([&] {
    while (!stop.load()) server.service(100);
  });
  IgtlTransformBuffer buf;
  encodeIgtlTransform("TrocarCamera", 1, kPose, &buf);
  for (auto _ : state) benchmark::DoNotOptimize(server.publish(buf));
  stop.store(true);
  server.wake();
  service.join();
  state.counters["queue_full"] = double(server.counters().queue_full);
}
BENCHMARK(BM_IgtlServerPublish);

}  // namespace
