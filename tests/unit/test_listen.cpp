// PoseListener (`trocar listen`'s receiver): every pose from a real PoseShmWriter, UdpPublisher
// and IgtlServer in this process, decoded equal to what was sent, latency against stamps set
// a known 20 ms in the past, gaps and restarts counted; bad arguments; the CLI's exit codes.
#include <arpa/inet.h>
#include <fcntl.h>
#include <gtest/gtest.h>
#include <netinet/in.h>
#include <sys/mman.h>
#include <sys/socket.h>
#include <sys/wait.h>
#include <unistd.h>

#include <atomic>
#include <chrono>
#include <cstdio>
#include <fstream>
#include <functional>
#include <sstream>
#include <string>
#include <thread>
#include <vector>

#include "core/publish/igtl_clock.h"
#include "core/publish/igtl_codec.h"
#include "core/publish/igtl_server.h"
#include "core/publish/latency_stats.h"
#include "core/publish/pose_listener.h"
#include "core/publish/pose_shm_writer.h"
#include "core/publish/udp_publisher.h"
#include "core/util/error.h"

namespace trocar {
namespace {

constexpr int64_t kMs = 1'000'000;
constexpr int64_t kAge = 20 * kMs;  // poses are stamped this far in the past

std::string segmentName(const char* test) {
  return "/trocar-test-listen-" + std::to_string(getpid()) + "-" + test;
}

/// Pose k of a test trajectory: translation tens of mm, rotation about a tilted axis.
SE3d poseK(int k) {
  const Eigen::Vector3d axis = Eigen::Vector3d(0.2, -0.5, 1.0).normalized();
  const SO3d R(Eigen::Quaterniond(Eigen::AngleAxisd(0.01 * k, axis)));
  return SE3d(R, Eigen::Vector3d(0.05 + 1e-3 * k, -0.02, 0.12 - 5e-4 * k));
}

/// Calls `publish(k)` for k = 0..n-1 at `rate_hz` on a fixed grid (absolute sleeps).
std::thread publisher(int n, double rate_hz, std::function<void(int, int64_t)> publish) {
  return std::thread([=] {
    const int64_t period = int64_t(1e9 / rate_hz);
    const int64_t start = PoseListener::nowNs() + 20 * kMs;
    for (int k = 0; k < n; ++k) {
      const int64_t t = start + k * period;
      const timespec ts{time_t(t / 1'000'000'000), long(t % 1'000'000'000)};
      clock_nanosleep(CLOCK_MONOTONIC, TIMER_ABSTIME, &ts, nullptr);
      publish(k, t);
    }
  });
}

/// Polls until `n` poses arrived or `timeout_s` passed; collects them.
std::vector<ReceivedPose> receive(PoseListener& l, uint64_t n, double timeout_s = 10) {
  std::vector<ReceivedPose> got;
  const int64_t end = PoseListener::nowNs() + int64_t(timeout_s * 1e9);
  while (l.stats().received < n && PoseListener::nowNs() < end)
    l.poll(50 * kMs, [&](const ReceivedPose& p) { got.push_back(p); });
  return got;
}

void expectSamePose(const SE3d& a, const SE3d& b, double tol) {
  EXPECT_LT((a.translation() - b.translation()).norm(), tol);
  EXPECT_LT((a.so3().matrix() - b.so3().matrix()).cwiseAbs().maxCoeff(), tol);
}

/// A loopback port nobody listens on (bound, then released).
uint16_t deadPort(int type) {
  const int fd = socket(AF_INET, type, 0);
  sockaddr_in a{};
  a.sin_family = AF_INET;
  a.sin_addr.s_addr = htonl(INADDR_LOOPBACK);
  bind(fd, reinterpret_cast<sockaddr*>(&a), sizeof(a));
  socklen_t len = sizeof(a);
  getsockname(fd, reinterpret_cast<sockaddr*>(&a), &len);
  close(fd);
  return ntohs(a.sin_port);
}

TEST(LatencyStats, MedianP99MaxAndWindows) {
  LatencyStats s;
  s.reserve(200);
  EXPECT_EQ(s.summarize().count, 0u);
  for (int k = 100; k >= 1; --k) s.add(k);  // order must not matter
  const LatencyStats::Summary a = s.summarize();
  EXPECT_EQ(a.count, 100u);
  EXPECT_DOUBLE_EQ(a.median, 50.5);
  EXPECT_NEAR(a.p99, 99.01, 1e-9);  // linear between the 99th and 100th order statistics
  EXPECT_DOUBLE_EQ(a.max, 100);
  s.add(1000);
  const LatencyStats::Summary w = s.summarize(100);  // only the newest sample
  EXPECT_EQ(w.count, 1u);
  EXPECT_DOUBLE_EQ(w.median, 1000);
  EXPECT_DOUBLE_EQ(s.samples()[0], 100);  // summarize() leaves the samples alone
}

TEST(PoseListenerShm, EverySequenceNumberAt60HzWithLatency) {
  PoseShmOptions wo;
  wo.name = segmentName("60hz");
  PoseShmWriter writer(wo);
  PoseListenerOptions o;
  o.address = wo.name;
  PoseListener listener(o);
  ASSERT_EQ(listener.state(), PoseListener::State::kReceiving);

  constexpr int kN = 90;  // 1.5 s at 60 Hz
  std::thread th = publisher(kN, 60, [&](int k, int64_t) {
    const PoseStatus st = k < 10 ? PoseStatus::kInitialising : PoseStatus::kTracking;
    // Aged from when the thread woke (gaps are counted by sequence number here, not by stamp):
    // the writer's own publish latency is then kAge whatever the wake-up's delay.
    const int64_t now = PoseListener::nowNs();
    writer.publish(now - kAge, poseK(k), st, 0.01 * k, Eigen::Vector3d(0, 0, 0.1 * k), k > 50);
  });
  const std::vector<ReceivedPose> got = receive(listener, kN);
  th.join();
  ASSERT_EQ(got.size(), size_t(kN));
  for (int k = 0; k < kN; ++k) {
    EXPECT_EQ(got[k].seq, uint64_t(k + 1));
    expectSamePose(got[k].T_w_c, poseK(k), 1e-12);  // doubles, as written
    EXPECT_EQ(got[k].status, k < 10 ? 0u : 1u);
    EXPECT_DOUBLE_EQ(got[k].quality, 0.01 * k);
    EXPECT_DOUBLE_EQ(got[k].p_w_trocar.z(), 0.1 * k);
  }
  const PoseListenerStats& s = listener.stats();
  EXPECT_EQ(s.missed, 0u);
  EXPECT_EQ(s.overruns, 0u);
  EXPECT_EQ(s.status[TROCAR_POSE_INITIALISING], 10u);
  EXPECT_EQ(s.status[TROCAR_POSE_TRACKING], uint64_t(kN - 10));
  EXPECT_NEAR(s.rateHz(), 60, 3);
  const LatencyStats::Summary lat = s.latency_ms.summarize();
  EXPECT_EQ(lat.count, size_t(kN));
  EXPECT_NEAR(lat.median, 20, 3);  // 20 ms age + at most the 1 ms poll sleep, + scheduling
  EXPECT_GE(lat.median, 20);
  EXPECT_NEAR(s.publish_latency_ms.summarize().median, 20, 1);
}

TEST(PoseListenerShm, WaitsForTheSegmentAndFollowsARestart) {
  PoseListenerOptions o;
  o.address = segmentName("restart").substr(1);  // without '/': added
  o.stale_check_ns = 20 * kMs;
  PoseListener listener(o);
  EXPECT_EQ(listener.state(), PoseListener::State::kWaiting);
  EXPECT_NE(listener.stateMessage().find("No such file"), std::string::npos)
      << listener.stateMessage();
  EXPECT_EQ(listener.poll(30 * kMs), 0u);

  PoseShmOptions wo;
  wo.name = "/" + o.address;
  auto a = std::make_unique<PoseShmWriter>(wo);
  listener.poll(30 * kMs);
  ASSERT_EQ(listener.state(), PoseListener::State::kReceiving);
  for (int k = 0; k < 5; ++k)
    a->publish(PoseListener::nowNs(), poseK(k), PoseStatus::kTracking, 1, Eigen::Vector3d::Zero(),
               true);
  EXPECT_EQ(receive(listener, 5).size(), 5u);
  a.reset();  // clean stop: writer_alive = 0, name unlinked
  PoseShmWriter b(wo);
  for (int k = 0; k < 5; ++k)  // published before the listener notices the restart
    b.publish(PoseListener::nowNs(), poseK(10 + k), PoseStatus::kDegraded, 1,
              Eigen::Vector3d::Zero(), true);
  const std::vector<ReceivedPose> got = receive(listener, 10);
  ASSERT_EQ(got.size(), 5u);
  EXPECT_EQ(got[0].seq, 1u);  // the new writer's numbering, from its first pose
  expectSamePose(got[4].T_w_c, poseK(14), 1e-12);
  EXPECT_EQ(listener.stats().reopens, 1u);
  EXPECT_EQ(listener.stats().missed, 0u);
  EXPECT_EQ(listener.stats().status[TROCAR_POSE_DEGRADED], 5u);
}

TEST(PoseListenerShm, OverrunIsCountedAsMissed) {
  PoseShmOptions wo;
  wo.name = segmentName("overrun");
  wo.slot_count = 8;
  PoseShmWriter writer(wo);
  PoseListenerOptions o;
  o.address = wo.name;
  PoseListener listener(o);
  for (int k = 0; k < 100; ++k)  // the listener is not polling: it falls 92 behind
    writer.publish(PoseListener::nowNs(), poseK(k), PoseStatus::kTracking, 1,
                   Eigen::Vector3d::Zero(), true);
  listener.poll(10 * kMs);
  const PoseListenerStats& s = listener.stats();
  EXPECT_GE(s.overruns, 1u);
  EXPECT_GT(s.received, 0u);
  EXPECT_EQ(s.received + s.missed, 100u);  // every sequence number is one or the other
}

// Runs `fn` in a child process and returns its exit status, or 128 + the signal that killed it.
template <typename Fn>
int inChild(Fn fn) {
  const pid_t pid = fork();
  if (pid == 0) _exit(fn());
  int status = 0;
  waitpid(pid, &status, 0);
  return WIFEXITED(status) ? WEXITSTATUS(status) : 128 + WTERMSIG(status);
}

// The segment truncated under a reading listener: it stops with an error, never SIGBUS. In a
// child, so that a SIGBUS fails this test instead of killing the test binary.
TEST(PoseListenerShm, TruncatedSegmentStopsTheReaderWithAnError) {
  const int rc = inChild([] {
    PoseShmOptions wo;
    wo.name = segmentName("truncated");
    PoseShmWriter writer(wo);
    PoseListenerOptions o;
    o.address = wo.name;
    PoseListener listener(o);
    writer.publish(PoseListener::nowNs(), poseK(0), PoseStatus::kTracking, 1,
                   Eigen::Vector3d::Zero(), true);
    if (listener.poll(50 * kMs) != 1) return 10;
    const int fd = shm_open(wo.name.c_str(), O_RDWR, 0);
    if (fd < 0 || ftruncate(fd, 0) != 0) return 11;
    listener.poll(50 * kMs);
    int result = 0;
    if (listener.state() != PoseListener::State::kClosed)
      result = 12;
    else if (listener.stateMessage().find("truncated") == std::string::npos)
      result = 13;
    // The writer would fault too on its next store (nothing but its owner or root can shrink
    // the segment): give the size back before it closes.
    if (ftruncate(fd, 128 + 256 * 128) != 0) return 14;
    close(fd);
    return result;
  });
  EXPECT_EQ(rc, 0) << "exit/signal " << rc << " (128 + 7 = SIGBUS)";
}

// A writer killed without a clean stop: the listener learns it from the writer's lock (the
// name and writer_alive unchanged) and waits for the next one.
TEST(PoseListenerShm, WriterThatDiedIsNoticedByItsLock) {
  PoseShmOptions wo;
  wo.name = segmentName("died");
  int go[2], ready[2];
  ASSERT_EQ(pipe(go), 0);
  ASSERT_EQ(pipe(ready), 0);
  const pid_t pid = fork();
  if (pid == 0) {
    PoseShmWriter w(wo);
    w.publish(PoseListener::nowNs(), poseK(0), PoseStatus::kTracking, 1, Eigen::Vector3d::Zero(),
              true);
    char c = 'x';
    if (write(ready[1], &c, 1) != 1 || read(go[0], &c, 1) != 1) _exit(2);
    _exit(0);  // no destructor: as if killed
  }
  char c;
  ASSERT_EQ(read(ready[0], &c, 1), 1);
  PoseListenerOptions o;
  o.address = wo.name;
  o.stale_check_ns = 20 * kMs;
  PoseListener listener(o);
  EXPECT_EQ(receive(listener, 1, 1).size(), 1u);
  ASSERT_EQ(write(go[1], "x", 1), 1);
  waitpid(pid, nullptr, 0);
  const int64_t end = PoseListener::nowNs() + 1000 * kMs;
  while (listener.state() == PoseListener::State::kReceiving && PoseListener::nowNs() < end)
    listener.poll(20 * kMs);
  EXPECT_EQ(listener.state(), PoseListener::State::kWaiting);
  EXPECT_NE(listener.stateMessage().find("no running writer"), std::string::npos)
      << listener.stateMessage();
  shm_unlink(wo.name.c_str());
  for (int fd : {go[0], go[1], ready[0], ready[1]}) close(fd);
}

// Invalid poses (trocar_pose_valid) and poses going back in time are counted, never delivered.
TEST(PoseListenerShm, InvalidPosesAreCountedNotDelivered) {
  PoseShmOptions wo;
  wo.name = segmentName("invalid");
  PoseShmWriter writer(wo);
  PoseListenerOptions o;
  o.address = wo.name;
  PoseListener listener(o);
  const int64_t t = PoseListener::nowNs() - kAge;
  writer.publish(t, poseK(0), PoseStatus::kTracking, 1, Eigen::Vector3d::Zero(), true);
  writer.publish(trocar_pose{});  // all zero
  writer.publish(t - kMs, poseK(1), PoseStatus::kTracking, 1, Eigen::Vector3d::Zero(), true);
  writer.publish(t + kMs, poseK(2), PoseStatus::kTracking, 1, Eigen::Vector3d::Zero(), true);
  const std::vector<ReceivedPose> got = receive(listener, 2, 1);
  ASSERT_EQ(got.size(), 2u);
  EXPECT_EQ(got[0].seq, 1u);
  EXPECT_EQ(got[1].seq, 4u);
  EXPECT_EQ(listener.stats().invalid, 2u);
  EXPECT_EQ(listener.stats().missed, 0u);
}

TEST(PoseListenerUdp, AllDatagramsOnLoopbackDecodedInMetres) {
  PoseListenerOptions o;
  o.source = PoseListenerOptions::Source::kUdp;
  o.address = "127.0.0.1:0";
  PoseListener listener(o);
  ASSERT_NE(listener.port(), 0);
  UdpPublisherOptions uo;
  uo.destinations = {"127.0.0.1:" + std::to_string(listener.port())};
  UdpPublisher udp(uo);
  IgtlClock clock;

  constexpr int kN = 120;  // 1 s at 120 Hz
  std::thread th = publisher(kN, 120, [&](int k, int64_t now) {
    IgtlTransformBuffer msg;
    encodeIgtlTransform(kIgtlDeviceCamera, clock.toIgtl(now - kAge), poseK(k), &msg);
    udp.publish(msg);
    if (k == 0) {  // a TrocarPoint too: counted as another message, not a pose
      IgtlPositionBuffer pos;
      encodeIgtlPosition(kIgtlDeviceTrocarPoint, clock.toIgtl(now), Eigen::Vector3d(0, 0, 0.1),
                         SO3d(), &pos);
      udp.publish(pos);
    }
  });
  const std::vector<ReceivedPose> got = receive(listener, kN);
  th.join();
  ASSERT_EQ(got.size(), size_t(kN));
  for (int k = 0; k < kN; ++k) {
    EXPECT_EQ(got[k].seq, uint64_t(k + 1));
    EXPECT_EQ(got[k].device, kIgtlDeviceCamera);
    expectSamePose(got[k].T_w_c, poseK(k), 1e-6);  // float mm on the wire
  }
  const PoseListenerStats& s = listener.stats();
  EXPECT_EQ(s.missed, 0u);
  EXPECT_EQ(s.decode_errors, 0u);
  EXPECT_EQ(s.other_messages, 1u);
  EXPECT_EQ(udp.counters(0).errors, 0u);
  EXPECT_NEAR(s.latency_ms.summarize().median, 20, 3);
}

TEST(PoseListenerUdp, GapsInTimestampsCountAsMissedAndGarbageAsErrors) {
  PoseListenerOptions o;
  o.source = PoseListenerOptions::Source::kUdp;
  o.address = "0";  // any address, ephemeral port
  PoseListener listener(o);
  UdpPublisherOptions uo;
  uo.destinations = {"127.0.0.1:" + std::to_string(listener.port())};
  UdpPublisher udp(uo);
  const IgtlClock clock;
  const int64_t t0 = PoseListener::nowNs() - kMs * 1000;
  int sent = 0;
  for (int k = 0; k < 40; ++k) {
    if (k >= 20 && k < 23) continue;  // three poses lost
    IgtlTransformBuffer msg;
    encodeIgtlTransform("Cam", clock.toIgtl(t0 + k * 10 * kMs), poseK(k), &msg);
    udp.publish(msg);
    ++sent;
  }
  const uint8_t junk[10] = {1, 2, 3};
  udp.publish(junk);
  IgtlTransformBuffer bad;
  encodeIgtlTransform("Cam", 1, SE3d(), &bad);
  bad[kIgtlHeaderSize + 3] ^= 0xff;  // CRC mismatch
  udp.publish(bad);
  EXPECT_EQ(receive(listener, uint64_t(sent)).size(), size_t(sent));
  const int64_t end = PoseListener::nowNs() + 500 * kMs;
  while (listener.stats().decode_errors < 2 && PoseListener::nowNs() < end) listener.poll(kMs * 50);
  EXPECT_EQ(listener.stats().missed, 3u);
  EXPECT_EQ(listener.stats().decode_errors, 2u);
}

/// Runs service() on its own thread, as the daemon's publisher thread does.
struct ServiceThread {
  explicit ServiceThread(IgtlServer& s)
      : server(s), thread([this] {
          while (!stop.load()) server.service(100);
        }) {}
  ~ServiceThread() {
    stop.store(true);
    server.wake();
    thread.join();
  }
  IgtlServer& server;
  std::atomic<bool> stop{false};
  std::thread thread;
};

TEST(PoseListenerIgtl, AllPosesOverTcp) {
  IgtlServerOptions so;
  so.port = 0;
  IgtlServer server(so);
  ServiceThread service(server);
  PoseListenerOptions o;
  o.source = PoseListenerOptions::Source::kIgtl;
  o.address = "localhost:" + std::to_string(server.port());
  PoseListener listener(o);
  ASSERT_EQ(listener.state(), PoseListener::State::kReceiving);
  for (int i = 0; i < 5000 && server.counters().clients < 1; ++i)
    std::this_thread::sleep_for(std::chrono::milliseconds(1));
  ASSERT_EQ(server.counters().clients, 1);
  IgtlClock clock;

  constexpr int kN = 120;
  std::thread th = publisher(kN, 120, [&](int k, int64_t now) {
    IgtlTransformBuffer msg;
    encodeIgtlTransform(kIgtlDeviceCamera, clock.toIgtl(now - kAge), poseK(k), &msg);
    server.publish(msg);
  });
  const std::vector<ReceivedPose> got = receive(listener, kN);
  th.join();
  ASSERT_EQ(got.size(), size_t(kN));
  for (int k = 0; k < kN; ++k) expectSamePose(got[k].T_w_c, poseK(k), 1e-6);
  EXPECT_EQ(listener.stats().missed, 0u);
  EXPECT_EQ(listener.stats().decode_errors, 0u);
  EXPECT_NEAR(listener.stats().latency_ms.summarize().median, 20, 3);
  EXPECT_NEAR(listener.stats().rateHz(), 120, 10);
}

TEST(PoseListenerIgtl, ServerClosingEndsTheStream) {
  IgtlServerOptions so;
  so.port = 0;
  auto server = std::make_unique<IgtlServer>(so);
  PoseListenerOptions o;
  o.source = PoseListenerOptions::Source::kIgtl;
  o.address = "127.0.0.1:" + std::to_string(server->port());
  PoseListener listener(o);  // connected by the kernel's backlog; accepted never
  server.reset();
  listener.poll(500 * kMs);
  EXPECT_EQ(listener.state(), PoseListener::State::kClosed);
  EXPECT_FALSE(listener.stateMessage().empty());
}

template <typename F>
std::string inputError(F&& f) {
  try {
    f();
  } catch (const InputError& e) {
    return e.what();
  }
  return "(no InputError)";
}

TEST(PoseListener, BadArgumentsAreOneLineInputErrors) {
  using Source = PoseListenerOptions::Source;
  auto make = [](Source s, std::string addr) {
    PoseListenerOptions o;
    o.source = s;
    o.address = std::move(addr);
    PoseListener l(o);
  };
  EXPECT_NE(inputError([&] { make(Source::kUdp, "127.0.0.1:99999"); }).find("bad port '99999'"),
            std::string::npos);
  EXPECT_NE(inputError([&] { make(Source::kUdp, "x:"); }).find("bad port"), std::string::npos);
  EXPECT_NE(inputError([&] { make(Source::kIgtl, "18944"); }).find("expected HOST:PORT"),
            std::string::npos);
  EXPECT_NE(inputError([&] { make(Source::kUdp, "300.1.1.1:5000"); }).find("cannot resolve"),
            std::string::npos);
  const std::string refused = inputError(
      [&] { make(Source::kIgtl, "127.0.0.1:" + std::to_string(deadPort(SOCK_STREAM))); });
  EXPECT_NE(refused.find("Connection refused"), std::string::npos) << refused;
  EXPECT_EQ(refused.find('\n'), std::string::npos);
  EXPECT_NE(inputError([&] { make(Source::kShm, "/a/../b"); }).find("absolute path"),
            std::string::npos);
}

struct CliRun {
  int code = -1;
  std::string out, err;
};

CliRun runTrocar(const std::string& args) {
  // Names of this process's own: ctest runs this binary's tests in parallel processes.
  static int n = 0;
  const std::string dir = ::testing::TempDir(),
                    tag = std::to_string(getpid()) + "_" + std::to_string(n++);
  const std::string out = dir + "listen_out_" + tag + ".txt",
                    err = dir + "listen_err_" + tag + ".txt";
  const std::string cmd =
      std::string(TROCAR_BIN_DIR) + "/trocar listen " + args + " >" + out + " 2>" + err;
  const int rc = std::system(cmd.c_str());
  CliRun r;
  r.code = WIFEXITED(rc) ? WEXITSTATUS(rc) : -1;
  auto slurp = [](const std::string& p) {
    std::ifstream f(p);
    std::stringstream s;
    s << f.rdbuf();
    return s.str();
  };
  r.out = slurp(out);
  r.err = slurp(err);
  std::remove(out.c_str());  // read: nothing left in a /tmp that CI runs share
  std::remove(err.c_str());
  return r;
}

TEST(ListenCli, BadArgumentsExitTwoWithOneLine) {
  CliRun r = runTrocar("--udp 127.0.0.1:notaport");
  EXPECT_EQ(r.code, 2);
  EXPECT_EQ(r.err,
            "trocar listen: error: UDP address '127.0.0.1:notaport': bad port 'notaport' "
            "(expected 0..65535)\n");
  r = runTrocar("");
  EXPECT_EQ(r.code, 2);
  EXPECT_NE(r.err.find("give exactly one of --shm, --udp, --igtl"), std::string::npos) << r.err;
  r = runTrocar("--igtl 127.0.0.1:" + std::to_string(deadPort(SOCK_STREAM)));
  EXPECT_EQ(r.code, 2);
  EXPECT_NE(r.err.find("Connection refused"), std::string::npos) << r.err;
  r = runTrocar("--shm " + segmentName("absent") + " --seconds 0.3");
  EXPECT_EQ(r.code, 2);
  EXPECT_NE(r.err.find("did not appear within 0.3 s"), std::string::npos) << r.err;
  r = runTrocar("--udp 0 --owner root");
  EXPECT_EQ(r.code, 2);
  EXPECT_NE(r.err.find("--owner: only with --shm"), std::string::npos) << r.err;
  r = runTrocar("--shm --owner no-such-user-trocar --seconds 0.3");
  EXPECT_EQ(r.code, 2);
  EXPECT_NE(r.err.find("owner 'no-such-user-trocar': no such user"), std::string::npos) << r.err;
  r = runTrocar("--shm --seconds -1");
  EXPECT_EQ(r.code, 2);
  EXPECT_NE(r.err.find("--seconds: must be > 0"), std::string::npos) << r.err;
}

// A segment of another owner than --owner is not trocard's: refused naming both (exit 2).
TEST(ListenCli, SegmentOfAnotherOwnerIsRefusedNamingIt) {
  PoseShmOptions wo;
  wo.name = segmentName("owner");
  PoseShmWriter writer(wo);
  const std::string me = std::to_string(geteuid());
  CliRun r = runTrocar("--shm " + wo.name + " --owner 65534 --seconds 0.3");
  EXPECT_EQ(r.code, 2);
  EXPECT_NE(r.err.find("owned by uid " + me), std::string::npos) << r.err;
  EXPECT_NE(r.err.find("expected uid 65534"), std::string::npos) << r.err;
  EXPECT_NE(r.err.find("impostor"), std::string::npos) << r.err;
  r = runTrocar("--shm " + wo.name + " --owner " + me + " --seconds 0.3");
  EXPECT_EQ(r.code, 1) << r.err;  // taken; just no poses
  EXPECT_NE(r.err.find("no poses received"), std::string::npos) << r.err;
}

// Truncated under a running `trocar listen`: it says so and exits non-zero, no SIGBUS.
TEST(ListenCli, TruncatedSegmentEndsTheListenerWithAnError) {
  PoseShmOptions wo;
  wo.name = segmentName("cli-truncated");
  PoseShmWriter writer(wo);
  writer.publish(PoseListener::nowNs(), poseK(0), PoseStatus::kTracking, 1, Eigen::Vector3d::Zero(),
                 true);
  std::thread truncate([&] {
    std::this_thread::sleep_for(std::chrono::milliseconds(1500));  // listen is up by then
    const int fd = shm_open(wo.name.c_str(), O_RDWR, 0);
    if (fd >= 0 && ftruncate(fd, 64) == 0) close(fd);
  });
  const CliRun r = runTrocar("--shm " + wo.name + " --seconds 5");
  truncate.join();
  const int fd = shm_open(wo.name.c_str(), O_RDWR, 0);  // the writer's own stores would fault
  ASSERT_GE(fd, 0);
  ASSERT_EQ(ftruncate(fd, 128 + 256 * 128), 0);
  close(fd);
  EXPECT_EQ(r.code, 1) << r.err;
  EXPECT_NE(r.err.find("truncated under the reader"), std::string::npos) << r.err;
}

TEST(ListenCli, JsonSummaryOfALiveSegment) {
  PoseShmOptions wo;
  wo.name = segmentName("cli");
  PoseShmWriter writer(wo);
  std::atomic<bool> stop{false};
  std::thread th([&] {
    for (int k = 0; !stop.load(); ++k) {
      writer.publish(PoseListener::nowNs() - kAge, poseK(k % 100), PoseStatus::kTracking, 1,
                     Eigen::Vector3d::Zero(), true);
      std::this_thread::sleep_for(std::chrono::milliseconds(10));
    }
  });
  const std::string csv = ::testing::TempDir() + "listen_latency.csv";
  const CliRun r =
      runTrocar("--shm " + wo.name + " --seconds 1 --json --quiet --latency-csv " + csv);
  stop.store(true);
  th.join();
  EXPECT_EQ(r.code, 0) << r.err;
  EXPECT_EQ(r.out.rfind("{\"source\": \"shm\"", 0), 0u) << r.out;
  EXPECT_NE(r.out.find("\"missed\": 0,"), std::string::npos) << r.out;
  EXPECT_NE(r.out.find("\"latency_ms\": {\"median\": 2"), std::string::npos) << r.out;  // ~20
  EXPECT_NE(r.out.find("\"tracking\": "), std::string::npos) << r.out;
  std::ifstream f(csv);
  std::string line;
  int lines = 0;
  while (std::getline(f, line)) ++lines;
  EXPECT_GT(lines, 50);  // header + ~100 samples
}

}  // namespace
}  // namespace trocar
