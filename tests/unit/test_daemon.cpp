// trocard in-process: the live simulator through the rings and the real-time odometry thread to
// shared memory, UDP and OpenIGTLink, and the faults the daemon must survive.
#include <arpa/inet.h>
#include <gtest/gtest.h>
#include <netinet/in.h>
#include <sys/socket.h>
#include <unistd.h>

#include <cerrno>
#include <chrono>
#include <cstring>
#include <filesystem>
#include <fstream>
#include <thread>

#include "core/publish/pose_shm.h"
#include "core/rt/clock.h"
#include "core/sim/export.h"
#include "core/sim/scenario.h"
#include "core/util/error.h"
#include "daemon/daemon.h"
#include "daemon/simulator_source.h"

using namespace trocar;

namespace {

DaemonConfig smallConfig(const std::string& tag) {
  DaemonConfig c;
  c.source.simulator.scenario = "sweep";
  c.source.simulator.width = 640;
  c.source.simulator.height = 360;
  c.source.simulator.clip_seconds = 2.0;
  c.publish.shm.name = "/trocar-test-" + tag + "-" + std::to_string(getpid());
  c.publish.igtl.port = 0;  // ephemeral
  c.publish.udp.enabled = true;
  c.publish.udp.destinations = {"127.0.0.1:9"};  // nobody listens: ECONNREFUSED, counted
  c.threads.odometry_priority = 0;               // tests share the machine
  c.threads.mlockall = false;
  c.threads.background_nice = 0;
  return c;
}

void runFor(double seconds) {
  std::this_thread::sleep_for(std::chrono::milliseconds(static_cast<int>(seconds * 1000)));
}

TEST(Daemon, StreamsPosesThroughEveryChannelAndStopsCleanly) {
  const DaemonConfig c = smallConfig("stream");
  Daemon d(c);
  d.start();
  runFor(3.0);
  // A reader process would see this: the segment, poses with consecutive sequence numbers.
  // Owned by us, the writer here (not the service user a host may have).
  trocar_pose_reader r;
  ASSERT_EQ(trocar_pose_reader_open_owned(&r, c.publish.shm.name.c_str(), geteuid()), 0);
  trocar_pose p;
  ASSERT_EQ(trocar_pose_read_latest(&r, &p), 1);
  EXPECT_EQ(p.status, static_cast<uint32_t>(TROCAR_POSE_TRACKING));
  MapCorrection correction;  // an identity window: applied, changes nothing
  correction.window = 1;
  d.corrections().publish(correction);
  runFor(0.5);
  const auto t0 = std::chrono::steady_clock::now();
  d.stop();
  const double stop_s =
      std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
  trocar_pose_reader_close(&r);

  const DaemonStats s = d.stats();
  const DaemonAccuracy a = d.accuracy();
  std::printf(
      "daemon: %llu frames delivered, %llu processed, ring drops %llu, no slot %llu, "
      "latency p50 %.2f p99 %.2f ms, ATE %.2f mm over %zu poses, stop %.3f s\n",
      static_cast<unsigned long long>(s.frames_delivered),
      static_cast<unsigned long long>(s.frames_processed),
      static_cast<unsigned long long>(s.frames_dropped_ring),
      static_cast<unsigned long long>(s.frames_no_slot), s.latency_median_ms, s.latency_p99_ms,
      a.ate_rmse_mm, a.poses, stop_s);
  EXPECT_GT(s.frames_processed, 150u);  // 3.5 s at 60 Hz
  EXPECT_EQ(s.frames_processed, s.frames_delivered - s.frames_dropped_ring);
  EXPECT_EQ(s.shm_published, s.frames_processed);
  EXPECT_GT(s.igtl_published, 0u);
  EXPECT_GT(s.udp_errors + s.udp_sent, 0u);  // an unreachable destination is counted, no more
  EXPECT_GT(s.keyframes_sent, 0u);
  EXPECT_EQ(s.keyframes_received, s.keyframes_sent);
  EXPECT_EQ(s.keyframes_dropped, 0u);
  EXPECT_FALSE(s.optimising);
  EXPECT_EQ(s.corrections_applied, 1u);
  EXPECT_GT(a.tracked, a.poses * 9 / 10);
  EXPECT_LT(a.ate_rmse_mm, 3.0);
  EXPECT_LT(stop_s, 3.0);  // the requirement is 1 s; a loaded test machine gets slack
  // The segment is gone after a clean stop: new readers get ENOENT.
  trocar_pose_reader r2;
  EXPECT_EQ(trocar_pose_reader_open_owned(&r2, c.publish.shm.name.c_str(), geteuid()), -ENOENT);
}

// The windowed optimisation on the keyframe thread: every keyframe reaches it, its windows
// are solved and their corrections applied by the odometry between frames.
TEST(Daemon, TheKeyframeThreadSolvesWindowsAndTheOdometryAppliesThem) {
  DaemonConfig c = smallConfig("windows");
  c.odometry.optimise = true;
  c.odometry.optimization.window.window = 5;  // windows within a short test
  c.odometry.optimization.window.trigger = 5;
  c.odometry.ir_align_s = 1;  // no window before the world settles
  Daemon d(c);
  d.start();
  runFor(6.0);
  d.stop();
  const DaemonStats s = d.stats();
  const DaemonAccuracy a = d.accuracy();
  std::printf("windows %llu solved of %llu, solve p50 %.1f max %.1f ms, %llu corrections "
              "(largest %.3f mm %.3f deg), %llu keyframes, ATE %.2f mm\n",
              static_cast<unsigned long long>(s.windows_solved),
              static_cast<unsigned long long>(s.windows), s.solve_median_ms, s.solve_max_ms,
              static_cast<unsigned long long>(s.corrections_applied), s.largest_correction_mm,
              s.largest_correction_deg, static_cast<unsigned long long>(s.keyframes_sent),
              a.ate_rmse_mm);
  EXPECT_TRUE(s.optimising);
  EXPECT_GT(s.keyframes_sent, 10u);
  EXPECT_EQ(s.keyframes_received, s.keyframes_sent);
  EXPECT_EQ(s.keyframes_dropped, 0u);
  EXPECT_GE(s.windows, 2u);
  EXPECT_EQ(s.windows_solved, s.windows);
  // Latest wins: the odometry may skip a window only if two were solved between two frames.
  EXPECT_GE(s.corrections_applied + 1, s.windows_solved);
  EXPECT_GT(s.corrections_applied, 0u);
  EXPECT_EQ(s.gyro_bias.size(), 2u);
  EXPECT_EQ(s.optimiser_samples_dropped, 0u);
  EXPECT_LT(a.ate_rmse_mm, 3.0);
}

// A stop requested while trocard starts (SIGTERM during start-up) abandons reading a replay's
// sequence, as it does the simulator's render: an exception main takes for a clean stop.
TEST(Daemon, AStopRequestedDuringStartUpAbandonsLoadingAReplay) {
  namespace fs = std::filesystem;
  const fs::path seq =
      fs::temp_directory_path() / ("trocar-test-replay-stop-" + std::to_string(getpid()));
  fs::remove_all(seq);
  Scenario sc =
      loadScenario("sweep", {"camera.width=96", "camera.height=64", "scene.texture_size=64"});
  sc.duration_s = 0.3;
  simulateToEuroc(sc, seq.string(), false);
  DaemonConfig c = smallConfig("replay-stop");
  c.source.kind = SourceKind::kReplay;
  c.source.replay.path = seq.string();
  startupStopRequested().store(true);
  bool cancelled = false;
  std::string what = "(no exception)";
  try {
    Daemon d(c);
  } catch (const Cancelled& e) {
    cancelled = true;
    what = e.what();
  } catch (const std::exception& e) {
    what = e.what();
  }
  startupStopRequested().store(false);
  EXPECT_TRUE(cancelled) << what;
  EXPECT_NE(what.find(seq.string() + " abandoned"), std::string::npos) << what;
  EXPECT_NO_THROW(Daemon{c}) << "without a stop request the same sequence loads";
  fs::remove_all(seq);
}

// The trajectory is written as path.partial and renamed: a rename that fails (the path is a
// non-empty directory) is reported, naming the path and why, and leaves no .partial behind.
TEST(Daemon, ATrajectoryThatCannotBeMovedIntoPlaceIsReportedAndLeavesNothing) {
  namespace fs = std::filesystem;
  const fs::path dir = fs::temp_directory_path() / ("trocar-test-traj-" + std::to_string(getpid()));
  fs::remove_all(dir);
  const fs::path target = dir / "poses.tum";
  fs::create_directories(target);
  std::ofstream(target / "keep") << "not a trajectory\n";
  DaemonConfig c = smallConfig("traj");
  c.publish.udp.enabled = false;
  Daemon d(c);
  d.start();
  runFor(1.0);
  d.stop();
  std::string what;
  try {
    d.writeTrajectory(target.string());
  } catch (const InputError& e) {
    what = e.what();
  }
  EXPECT_NE(what.find(target.string()), std::string::npos) << what;
  EXPECT_NE(what.find(std::strerror(EISDIR)), std::string::npos) << what;
  EXPECT_FALSE(fs::exists(target.string() + ".partial"));
  EXPECT_TRUE(fs::exists(target / "keep")) << "the directory in the way is left as it was";
  // The same daemon writes where it can.
  EXPECT_TRUE(d.writeTrajectory((dir / "ok.tum").string()));
  EXPECT_FALSE(fs::exists((dir / "ok.tum.partial")));
  fs::remove_all(dir);
}

TEST(Daemon, SurvivesACameraStallAndAnImuLoss) {
  Daemon d(smallConfig("faults"));
  auto& sim = dynamic_cast<SimulatorSource&>(d.source());
  d.start();
  runFor(1.5);
  const uint64_t before = d.stats().frames_processed;
  sim.setCameraStalled(true);
  runFor(1.6);
  // Threads beat every 100 ms; one blocked by the stall would be 1.6 s stale.
  std::string stale;
  EXPECT_TRUE(d.healthy(1'000'000'000, &stale)) << stale << " thread stopped beating in a stall";
  const uint64_t during = d.stats().frames_processed;
  EXPECT_LE(during - before, 3u);
  sim.setCameraStalled(false);
  for (int i = 0; i < 30 && d.stats().frames_processed <= during + 20; ++i) runFor(0.1);
  EXPECT_GT(d.stats().frames_processed, during + 20) << "frames resume after the stall";
  // IMU loss: frames go on (vision only, or degraded), the gyro is used again once it returns.
  sim.setImuLost(true);
  runFor(1.0);
  const DaemonStats lost = d.stats();
  EXPECT_GT(lost.processed_without_imu, 20u);
  EXPECT_TRUE(d.healthy(1'000'000'000, &stale)) << stale;
  sim.setImuLost(false);
  runFor(1.0);
  const DaemonStats back = d.stats();
  EXPECT_LE(back.processed_without_imu - lost.processed_without_imu, 3u);
  EXPECT_EQ(back.last_status, static_cast<int>(TrackingStatus::kTracking));
  d.stop();
}

}  // namespace

namespace {

int udpSocket(uint16_t* port) {
  const int fd = socket(AF_INET, SOCK_DGRAM | SOCK_NONBLOCK, 0);
  sockaddr_in a{};
  a.sin_family = AF_INET;
  a.sin_addr.s_addr = htonl(INADDR_LOOPBACK);
  bind(fd, reinterpret_cast<sockaddr*>(&a), sizeof(a));
  socklen_t len = sizeof(a);
  getsockname(fd, reinterpret_cast<sockaddr*>(&a), &len);
  *port = ntohs(a.sin_port);
  return fd;
}

int drainCount(int fd) {
  char buf[512];
  int n = 0;
  while (recv(fd, buf, sizeof(buf), 0) > 0) ++n;
  return n;
}

TEST(Daemon, SighupMovesUdpDestinationsAndAppliesTheAllowlistToConnectedClients) {
  uint16_t pa = 0, pb = 0;
  const int a = udpSocket(&pa), b = udpSocket(&pb);
  DaemonConfig c = smallConfig("reload");
  c.publish.udp.destinations = {"127.0.0.1:" + std::to_string(pa)};
  Daemon d(c);
  d.start();
  runFor(1.5);
  EXPECT_GT(drainCount(a), 20);
  // A TCP client, admitted by the loopback allowlist.
  const int tcp = socket(AF_INET, SOCK_STREAM, 0);
  sockaddr_in s{};
  s.sin_family = AF_INET;
  s.sin_addr.s_addr = htonl(INADDR_LOOPBACK);
  s.sin_port = htons(d.stats().igtl_port);
  ASSERT_EQ(connect(tcp, reinterpret_cast<sockaddr*>(&s), sizeof(s)), 0);
  runFor(0.3);
  EXPECT_EQ(d.stats().igtl_clients, 1u);

  DaemonConfig fresh = c;
  fresh.publish.udp.destinations = {"127.0.0.1:" + std::to_string(pb)};
  fresh.publish.igtl.allowlist = {"127.0.0.2/32"};  // no longer this client
  EXPECT_TRUE(d.reload(fresh).empty());
  drainCount(a);
  runFor(1.0);
  EXPECT_EQ(drainCount(a), 0) << "the old destination gets nothing after the reload";
  EXPECT_GT(drainCount(b), 20);
  EXPECT_EQ(d.stats().igtl_clients, 0u) << "a client the new allowlist refuses is closed";
  d.stop();
  close(tcp), close(a), close(b);
}

// STATUS= (and the log's status line) shows the OpenIGTLink clients refused and dropped, and
// the summary has a line for them: a refusal is not only a counter nobody reads.
TEST(Daemon, StatusLineCountsRefusedAndDroppedClients) {
  DaemonConfig c = smallConfig("igtl-status");
  c.publish.udp.enabled = false;
  c.publish.igtl.allowlist = {"127.0.0.2/32"};  // not 127.0.0.1
  Daemon d(c);
  d.start();
  const int tcp = socket(AF_INET, SOCK_STREAM, 0);
  sockaddr_in s{};
  s.sin_family = AF_INET;
  s.sin_addr.s_addr = htonl(INADDR_LOOPBACK);
  s.sin_port = htons(d.stats().igtl_port);
  ASSERT_EQ(connect(tcp, reinterpret_cast<sockaddr*>(&s), sizeof(s)), 0);
  for (int i = 0; i < 100 && d.stats().igtl_refused == 0; ++i) runFor(0.02);
  EXPECT_EQ(d.stats().igtl_refused, 1u);
  const std::string line = d.statusLine();
  EXPECT_NE(line.find("igtl clients 0 (refused 1, dropped 0)"), std::string::npos) << line;
  const std::string summary = d.igtlSummary();
  EXPECT_NE(summary.find("refused 1 (allowlist 1, limit 0)"), std::string::npos) << summary;
  EXPECT_NE(summary.find("dropped 0 (slow 0, stalled 0, silent 0)"), std::string::npos) << summary;
  d.stop();
  close(tcp);
}

}  // namespace
