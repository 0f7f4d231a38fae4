// trocard's live source: its configuration, and the whole live path (V4L2 driver, capture
// thread, rings, odometry, publishers) on the in-process V4L2 emulator, with the faults the
// daemon must survive: a device missing at start, unplugged mid-stream, a stalled stream.
#include <gtest/gtest.h>
#include <unistd.h>

#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <thread>

#include "core/eval/trajectory.h"
#include "core/io/calibration.h"
#include "core/odometry/replay.h"
#include "core/rt/clock.h"
#include "core/sim/export.h"
#include "core/sim/scenario.h"
#include "core/util/error.h"
#include "daemon/config.h"
#include "daemon/daemon.h"
#include "daemon/live_source.h"
#include "tests/unit/temp_dirs.h"
#include "drivers/metamotion/board_emulator.h"
#include "drivers/metamotion/emulated_link.h"
#include "drivers/metamotion/metamotion_board.h"
#include "drivers/metamotion/sim_board_feed.h"
#include "tests/lookalike/bluez_lookalike.h"
#include "tests/lookalike/private_bus.h"
#include "drivers/v4l2/v4l2_emulator.h"

namespace trocar {
namespace {

std::filesystem::path tempDir(const std::string& tag) {
  return test::TempDirs::make("live_" + tag);
}

std::string writeFile(const std::filesystem::path& p, const std::string& text) {
  std::ofstream(p) << text;
  return p.string();
}

std::string configError(const std::string& text, const std::filesystem::path& dir) {
  try {
    loadDaemonConfig(writeFile(dir / "trocard.yaml", text));
  } catch (const ConfigError& e) {
    return e.what();
  }
  return "(no error)";
}

// A rig calibration of two w x h pinhole cameras 4.5 mm apart.
void writeRig(const std::filesystem::path& p, int w, int h) {
  SequenceCalibration k;
  k.rig.cam0.width = k.rig.cam1.width = w;
  k.rig.cam0.height = k.rig.cam1.height = h;
  k.rig.cam0.fx = k.rig.cam0.fy = k.rig.cam1.fx = k.rig.cam1.fy = 0.8 * w;
  k.rig.T_c0_c1 = SE3d(SO3d(), Eigen::Vector3d(-0.0045, 0, 0));
  writeCalibration(p.string(), k);
}

const char* kEmulated = R"(source:
  kind: live
  live:
    camera: {left: "emulator:left", right: "emulator:right", resolution: 640x360}
  simulator: {resolution: 640x360}
)";

TEST(LiveConfig, TheShippedEmulatedConfigLoads) {
  const DaemonConfig c =
      loadDaemonConfig(std::string(TROCAR_SOURCE_DIR) + "/config/trocard-live-emulated.yaml");
  EXPECT_EQ(c.source.kind, SourceKind::kLive);
  EXPECT_TRUE(c.source.live.emulated());
  EXPECT_EQ(c.source.live.camera.capture.format, PixelFormat::kYuyv);
  EXPECT_EQ(c.source.live.camera.capture.exposure_ns, 8'000'000);
}

TEST(LiveConfig, ValuesAndTheirErrors) {
  const auto dir = tempDir("cfg");
  writeRig(dir / "rig.yaml", 640, 360);
  const DaemonConfig c = loadDaemonConfig(writeFile(dir / "ok.yaml", kEmulated));
  EXPECT_EQ(c.source.live.camera.capture.width, 640);
  EXPECT_EQ(c.source.live.camera.capture.layout, StereoLayout::kTwoDevices);
  const auto has = [&](const std::string& text, const std::string& what) {
    const std::string e = configError(text, dir);
    EXPECT_NE(e.find(what), std::string::npos) << e;
    EXPECT_NE(e.find("trocard.yaml:"), std::string::npos) << e;
  };
  has("source:\n  kind: live\n", "camera.left: required");
  has("source:\n  kind: live\n  live:\n    camera: {left: /dev/video0}\n",
      "camera.right: required");
  has("source:\n  kind: live\n  live:\n    camera: {layout: side-by-side, left: /dev/video0, "
      "right: /dev/video1}\n",
      "must be empty with layout side-by-side");
  has("source:\n  kind: live\n  live:\n    camera: {left: \"emulator:left\", right: /dev/video1}\n",
      "either every device is emulator");
  has("source:\n  kind: live\n  live:\n    camera: {left: /dev/video0, right: /dev/video1}\n",
      "calibration: required for real devices");
  has("source:\n  kind: live\n  live:\n    camera: {layout: diagonal}\n", "expected two-devices");
  has("source:\n  kind: live\n  live:\n    camera: {format: rgb24}\n", "expected yuyv, uyvy");
  has("source:\n  kind: live\n  live:\n    camera: {fps: 1000}\n", "out of range");
  has("source:\n  kind: live\n  live:\n    camera: {reopen_interval_ms: 10}\n", "out of range");
  const std::string cam = "source:\n  kind: live\n  live:\n    camera: {left: \"emulator:l\", "
                          "right: \"emulator:r\", resolution: 640x360}\n";
  const std::string world = "  simulator: {resolution: 640x360, overrides: [imu.rate_hz=200]}\n";
  has(cam + "    imus: [\"C8:4B:AA:01:02:03\"]\n" + world, "imus[0]: expected a map");
  has(cam + "    imus: [{name: x}]\n" + world, "exactly one of ble, usb or emulator");
  has(cam + "    imus: [{ble: a, usb: b}]\n" + world, "exactly one of ble, usb or emulator");
  has(cam + "    imus: [{ble: a, gyro_hz: 300}]\n" + world,
      "imus[0].gyro_hz: not offered: 300 (expected one of 25, 50, 100, 200, 400, 800, 1600, 3200)");
  has(cam + "    imus: [{ble: a, accel_range_g: 3}]\n" + world, "accel_range_g: not offered");
  has(cam + "    imus: [{ble: a, mag_hz: 31}]\n" + world, "out of range");
  has(cam + "    imus: [{ble: a}, {ble: b}, {ble: c}]\n" + world,
      "imus: 3 boards, but the calibration has 2 IMUs");
  has(cam + "    imus: [{ble: a}, {usb: b, name: imu0}]\n" + world, "'imu0' is used twice");
  has(cam + "    imus: [{emulator: a}]\n  simulator: {resolution: 640x360}\n",
      "imus[0].gyro_hz 200 differs from the emulated world's IMU rate 220 Hz: add "
      "\"imu.rate_hz=200\"");
  has("source:\n  kind: live\n  live:\n    calibration: rig.yaml\n    camera: {left: /dev/video0, "
      "right: /dev/video1, resolution: 640x360}\n    imus: [{emulator: a}]\n",
      "emulated boards live in the emulated camera's world");
  const DaemonConfig b = loadDaemonConfig(writeFile(
      dir / "boards.yaml", cam + "    imus: [{ble: \"c8:4b:10:12:34:56\", accel_hz: 0}, "
                                 "{usb: C84B10123457, name: tip, mag_hz: 0}]\n" + world));
  ASSERT_EQ(b.source.live.imus.size(), 2u);
  EXPECT_EQ(b.source.live.imus[0].transport, LiveImuConfig::Transport::kBle);
  EXPECT_EQ(b.source.live.imus[0].name, "imu0");
  EXPECT_EQ(b.source.live.imus[0].stream.accel_hz, 0);
  EXPECT_EQ(b.source.live.imus[1].transport, LiveImuConfig::Transport::kUsb);
  EXPECT_EQ(b.source.live.imus[1].address, "C84B10123457");
  EXPECT_EQ(b.source.live.imus[1].name, "tip");
  has("source:\n  kind: live\n  live:\n    camera: {left: /dev/video0, right: /dev/video0}\n",
      "are the same device");
  has("source:\n  kind: live\n  live:\n    camera: {left: \"emulator:l\", right: \"emulator:r\", "
      "fps: 240}\n",
      "must be under half the frame period (2.08333 ms at 240 Hz)");
  has("source:\n  kind: live\n  live:\n    camera: {left: \"emulator:l\", right: \"emulator:r\", "
      "fps: 5, "
      "timeout_ms: 300}\n",
      "must be at least 3 frame periods (600 ms)");
  has("source:\n  kind: live\n  live:\n    camera: {left: \"emulator:l\", right: \"emulator:r\"}\n "
      " "
      "simulator: {resolution: 640x360}\n",
      "the emulated world (source.simulator.resolution) is 640x360, but the rig's eyes are "
      "1920x1080");
  has("source:\n  kind: live\n  live:\n    calibration: nowhere.yaml\n    camera: {left: "
      "/dev/video0, right: /dev/video1}\n",
      "nowhere.yaml: missing calibration");
}

TEST(LiveConfig, ARigWhoseSizeDiffersFromItsCalibrationIsRefusedNamingBoth) {
  const auto dir = tempDir("size");
  writeRig(dir / "rig.yaml", 1280, 720);
  const std::string e = configError(
      "source:\n  kind: live\n  live:\n    calibration: rig.yaml\n    camera:\n      layout: "
      "side-by-side\n"
      "      left: /dev/video0\n      resolution: 1920x1080\n",
      dir);
  EXPECT_NE(e.find(":4: source.live.calibration: the calibration's image size is 1280x720, but the "
                   "rig's eyes are 960x1080 (camera.resolution 1920x1080, layout side-by-side)"),
            std::string::npos)
      << e;
}

// Our sequences carry a Kalibr camchain beside trocar.yaml: read as a rig calibration it gives
// the same cameras and baseline.
TEST(LiveConfig, AKalibrCamchainReadsBackTheRig) {
  const auto dir = tempDir("kalibr");
  Scenario sc = loadScenario("sweep", {"camera.width=320", "camera.height=180"});
  sc.duration_s = 0.1;
  simulateToEuroc(sc, (dir / "seq").string(), false);
  const SequenceCalibration ours = readRigCalibration((dir / "seq/mav0/trocar.yaml").string());
  const SequenceCalibration kalibr =
      readRigCalibration((dir / "seq/camchain-imucam.yaml").string());
  for (const auto& [a, b] : {std::make_pair(ours.rig.cam0, kalibr.rig.cam0),
                             std::make_pair(ours.rig.cam1, kalibr.rig.cam1)}) {
    EXPECT_EQ(a.width, b.width);
    EXPECT_NEAR(a.fx, b.fx, 1e-9);
    EXPECT_NEAR(a.cy, b.cy, 1e-9);
    EXPECT_NEAR(a.k1, b.k1, 1e-12);
    EXPECT_NEAR(a.p2, b.p2, 1e-12);
  }
  EXPECT_LT((ours.rig.T_c0_c1.translation() - kalibr.rig.T_c0_c1.translation()).norm(), 1e-9);
  EXPECT_THROW(readRigCalibration(writeFile(dir / "other.yaml", "cameras: []\n")), InputError);
}

// ---- the live path on the emulator ---------------------------------------------------------

DaemonConfig liveConfig(const std::string& tag) {
  DaemonConfig c;
  c.source.kind = SourceKind::kLive;
  c.variant = Variant::kV4;  // no IMU boards: the daemon runs V2 and says so
  c.source.simulator.width = 640;
  c.source.simulator.height = 360;
  c.source.simulator.clip_seconds = 1.0;
  StereoCaptureConfig& k = c.source.live.camera.capture;
  k.left = "emulator:left";
  k.right = "emulator:right";
  k.width = 640;
  k.height = 360;
  c.source.live.camera.timeout_ms = 300;
  c.publish.shm.name = "/trocar-live-" + tag + "-" + std::to_string(getpid());
  c.publish.igtl.enabled = false;
  c.threads.odometry_priority = 0;
  c.threads.mlockall = false;
  c.threads.background_nice = 0;
  return c;
}

void runFor(double s) {
  std::this_thread::sleep_for(std::chrono::milliseconds(static_cast<int>(s * 1000)));
}

// Frames processed within `seconds` from now.
uint64_t framesWithin(const Daemon& d, double seconds) {
  const uint64_t n0 = d.stats().frames_processed;
  runFor(seconds);
  return d.stats().frames_processed - n0;
}

// Frames flow: n more processed within limit_s (30 take 0.5 s at 60 Hz on a quiet host; a
// loaded one may starve the emulated grabber for a few hundred ms).
bool framesFlow(const Daemon& d, uint64_t n, double limit_s = 3.0) {
  const uint64_t n0 = d.stats().frames_processed;
  const int64_t until = monotonicNs() + static_cast<int64_t>(limit_s * 1e9);
  while (d.stats().frames_processed < n0 + n && monotonicNs() < until) runFor(0.05);
  return d.stats().frames_processed >= n0 + n;
}

TEST(LiveSource, TracksThroughTheDriverAndSurvivesUnplugAndStall) {
  Daemon d(liveConfig("faults"));
  EXPECT_EQ(d.variant(), Variant::kV2);
  auto* live = dynamic_cast<LiveSource*>(&d.source());
  ASSERT_NE(live, nullptr);
  V4l2Emulator* emu = live->emulator();
  ASSERT_NE(emu, nullptr);
  d.start();
  runFor(2.0);
  EXPECT_TRUE(d.streaming());
  EXPECT_TRUE(d.source().health().empty()) << d.source().health();
  EXPECT_NE(d.statusLine().find("vision only"), std::string::npos);
  EXPECT_TRUE(framesFlow(d, 20));

  // Unplugged: the fault is reported, the daemon and its threads stay alive, frames stop.
  emu->unplug("emulator:right");
  runFor(0.5);
  const std::string h = d.source().health();
  EXPECT_NE(h.find("camera: emulator:"), std::string::npos) << h;
  EXPECT_NE(d.statusLine().find("camera:"), std::string::npos);
  EXPECT_TRUE(d.healthy(1'000'000'000));
  EXPECT_LE(framesWithin(d, 0.5), 1u);
  // Back within the back-off (1 s) of the device's return.
  emu->replug("emulator:right");
  const int64_t back = monotonicNs();
  while (d.source().health().size() && monotonicNs() - back < 3'000'000'000) runFor(0.05);
  EXPECT_LT((monotonicNs() - back) * 1e-9, 2.0);  // not a back-off grown to 2 s
  EXPECT_TRUE(framesFlow(d, 20));
  // Vision alone across the gap: the poses go on from where it was (no absolute reference).
  const DaemonAccuracy a = d.accuracy();
  EXPECT_TRUE(a.aligned_first_pose);
  EXPECT_GT(a.poses, 150u);
  EXPECT_LT(a.ate_rmse_mm, 1.0);

  // Stalled (no signal): after timeout_ms a stall fault, reopened when frames come again.
  emu->setStalled("emulator:left", true);
  runFor(0.8);
  // One eye stalled, the other still delivering: its frames find no partner.
  EXPECT_NE(d.source().health().find("no pair within 4 ms for 300 ms"), std::string::npos)
      << d.source().health();
  emu->setStalled("emulator:left", false);
  runFor(1.5);
  EXPECT_TRUE(d.source().health().empty()) << d.source().health();
  EXPECT_TRUE(framesFlow(d, 20));

  // A damaged buffer and a sequence gap are counted, never tracked.
  emu->damageNext("emulator:left", 1);
  emu->skipNext("emulator:right", 3);
  runFor(0.5);
  d.stop();
  const CameraCounters& cc = live->cameraCounters();
  const CaptureCounters& c = live->captureCounters();
  EXPECT_EQ(cc.stalls.load(), 1u);
  EXPECT_GE(cc.faults.load(), 2u);
  EXPECT_GE(cc.opens.load(), 3u);
  EXPECT_GE(c.damaged.load(), 1u);
  EXPECT_GE(c.sequence_gaps.load(), 3u);
  const std::string summary = d.source().summary();
  EXPECT_NE(summary.find("stalls 1"), std::string::npos) << summary;
  // After a second without frames vision alone cannot know how far the scope moved: no
  // accuracy is asserted past the stall, only that tracking resumed (above).
  std::printf("live: %zu poses before the stall, ATE %.2f mm (first pose aligned)\n%s", a.poses,
              a.ate_rmse_mm, summary.c_str());
}

TEST(LiveSource, ADeviceMissingAtStartKeepsTheDaemonUpAndSaysSo) {
  const auto dir = tempDir("missing");
  writeRig(dir / "rig.yaml", 640, 360);
  DaemonConfig c = liveConfig("missing");
  c.source.live.calibration = (dir / "rig.yaml").string();
  c.source.live.camera.capture.left = (dir / "video-left").string();  // no such node
  c.source.live.camera.capture.right = (dir / "video-right").string();
  Daemon d(c);
  d.start();
  runFor(1.5);
  EXPECT_TRUE(d.streaming()) << "READY=1: trocard is up, STATUS= says what is missing";
  EXPECT_TRUE(d.healthy(1'000'000'000));
  const std::string h = d.source().health();
  EXPECT_NE(h.find("video-left: cannot open: no such device"), std::string::npos) << h;
  EXPECT_EQ(d.stats().frames_processed, 0u);
  const auto t0 = std::chrono::steady_clock::now();
  d.stop();
  EXPECT_LT(std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count(), 1.0);
  const auto* live = dynamic_cast<const LiveSource*>(&d.source());
  EXPECT_GE(live->cameraCounters().attempts.load(), 2u);  // retried, at most once a second
  EXPECT_LE(live->cameraCounters().attempts.load(), 3u);
  EXPECT_FALSE(d.accuracy().poses);
}

// ATE of `est` against `gt` after aligning the first associated pose (vision only has no
// absolute frame), poses associated by equal stamps.
double firstPoseAlignedAte(const Trajectory& gt, const Trajectory& est) {
  double se = 0;
  size_t n = 0;
  bool have = false;
  SE3d T_align;
  for (size_t i = 0, j = 0; i < est.size(); ++i) {
    while (j < gt.size() && gt.t_ns[j] < est.t_ns[i]) ++j;
    if (j == gt.size() || gt.t_ns[j] != est.t_ns[i]) continue;
    if (!have) {
      T_align = gt.T_w_c[j] * est.T_w_c[i].inverse();
      have = true;
    }
    se += ((T_align * est.T_w_c[i]).translation() - gt.T_w_c[j].translation()).squaredNorm();
    ++n;
  }
  return n ? std::sqrt(se / n) * 1e3 : -1;
}

// Through the live path (emulated grabbers serving a recorded sequence) the accuracy is
// replay's on the same data (`trocar replay --frames-only`: the frames alone, as the rig).
// For the closing note's figures: TROCAR_LIVE_EQ_SEQUENCE (a sequence to serve instead of a
// fresh 640x360 one), TROCAR_LIVE_EQ_RUNS (live runs, their median compared) and
// TROCAR_LIVE_EQ_JITTER_US (the emulated stamps' jitter).
double liveAte(const std::string& seq, int w, int h, uint64_t frames) {
  DaemonConfig c = liveConfig("equal");
  c.source.live.emulator.sequence = seq;
  if (const char* j = std::getenv("TROCAR_LIVE_EQ_JITTER_US")) c.source.live.emulator.stamp_jitter_us = std::atof(j);
  c.source.live.camera.capture.width = w;
  c.source.live.camera.capture.height = h;
  Daemon d(c);
  d.start();
  const int64_t until = monotonicNs() + static_cast<int64_t>((frames / 60.0 + 30) * 1e9);
  while (d.stats().frames_processed < frames && monotonicNs() < until) runFor(0.1);
  runFor(0.3);
  d.stop();
  const DaemonStats st = d.stats();
  const DaemonAccuracy a = d.accuracy();
  std::printf("  live V2: ATE %.3f mm over %zu poses (%llu frames processed, %llu dropped)\n",
              a.ate_rmse_mm, a.poses, static_cast<unsigned long long>(st.frames_processed),
              static_cast<unsigned long long>(st.frames_dropped_ring + st.frames_no_slot));
  EXPECT_GE(a.poses, frames - 5);
  return a.ate_rmse_mm;
}

// Opening an emulated MJPEG camera encodes its whole clip (seconds at 1080p; real drivers'
// opens take seconds too): a stop meanwhile abandons the open instead of waiting for its end.
TEST(LiveSource, AStopWhileTheCameraOpensIsPrompt) {
  DaemonConfig c = liveConfig("open-stop");
  c.source.simulator.width = 1920;
  c.source.simulator.height = 1080;
  c.source.simulator.clip_seconds = 2.5;
  StereoCaptureConfig& k = c.source.live.camera.capture;
  k.width = 1920;
  k.height = 1080;
  k.format = PixelFormat::kMjpeg;
  Daemon d(c);
  auto* live = dynamic_cast<LiveSource*>(&d.source());
  ASSERT_NE(live, nullptr);
  d.start();
  for (int i = 0; i < 500 && live->cameraCounters().attempts.load() == 0; ++i) runFor(0.01);
  runFor(0.3);
  ASSERT_EQ(live->cameraCounters().opens.load(), 0u) << "opened before the stop: nothing tested";
  const int64_t t0 = monotonicNs();
  d.stop();
  const double s = (monotonicNs() - t0) * 1e-9;
  std::printf("stop while the MJPEG camera opens: %.3f s\n", s);
  EXPECT_LT(s, 1.0);
  EXPECT_EQ(live->cameraCounters().opens.load(), 0u);
  EXPECT_EQ(live->cameraCounters().faults.load(), 0u) << "a stop is not a camera fault";
}

// A BLE board that is not there is scanned for up to scan_timeout_ms (10 s by default, as long
// as systemd waits for a stop): a stop during the scan ends it at once, and ends it cleanly.
TEST(LiveSource, AStopWhileABoardIsScannedForIsPrompt) {
  if (!PrivateBus::available()) GTEST_SKIP() << "dbus-daemon is not installed";
  PrivateBus bus;
  ASSERT_TRUE(bus.ok()) << bus.error();
  BluezLookalike bluez;  // no board in range
  DaemonConfig c = liveConfig("scan-stop");
  LiveImuConfig b;
  b.transport = LiveImuConfig::Transport::kBle;
  b.address = "C8:4B:00:00:00:99";
  b.scan_timeout_ms = 10'000;
  c.source.live.imus.push_back(b);
  Daemon d(c);
  d.start();
  ASSERT_TRUE(bluez.waitFor([](const BluezLookalikeStats& s) { return s.discovering; }, 5000));
  runFor(0.3);
  const int64_t t0 = monotonicNs();
  d.stop();
  const double s = (monotonicNs() - t0) * 1e-9;
  std::printf("stop while a board is scanned for: %.3f s\n", s);
  EXPECT_LT(s, 1.0);
  const BluezLookalikeStats st = bluez.stats();
  EXPECT_EQ(st.stop_discovery, st.start_discovery);
  EXPECT_FALSE(st.discovering);
}

TEST(LiveSource, AccuracyThroughTheLivePathEqualsReplaysOnTheSameData) {
  const char* given = std::getenv("TROCAR_LIVE_EQ_SEQUENCE");
  const char* runs_env = std::getenv("TROCAR_LIVE_EQ_RUNS");
  const int runs = runs_env ? std::max(1, std::atoi(runs_env)) : 1;
  const auto dir = tempDir("equal");
  std::string seq = given ? given : (dir / "seq").string();
  if (!given) {
    Scenario sc = loadScenario("sweep", {"camera.width=640", "camera.height=360", "seed=21"});
    sc.duration_s = 4.0;
    simulateToEuroc(sc, seq, false);
  }
  const SequenceCalibration k = readCalibration(seq + "/mav0/trocar.yaml");
  OdometryOptions o;
  o.variant = Variant::kV2;
  const ReplaySummary r =
      replaySequence(seq, o, (dir / "replay.tum").string(), ReplayStreams::kFramesOnly);
  const Trajectory gt = readGroundTruth(seq);
  const double replay_ate = firstPoseAlignedAte(gt, readTum((dir / "replay.tum").string()));
  std::printf("%dx%d, %lld frames: replay V2 --frames-only ATE %.3f mm\n", k.rig.cam0.width,
              k.rig.cam0.height, static_cast<long long>(r.frames), replay_ate);
  ASSERT_GT(replay_ate, 0);
  std::vector<double> live;
  for (int i = 0; i < runs; ++i)
    live.push_back(
        liveAte(seq, k.rig.cam0.width, k.rig.cam0.height, static_cast<uint64_t>(r.frames) - 1));
  std::sort(live.begin(), live.end());
  const double median = live[live.size() / 2];
  std::printf("  live median of %d: %.3f mm (%+.1f %% of replay)\n", runs, median,
              100 * (median - replay_ate) / replay_ate);
  // The frames are the same to the bit (test_v4l2), but vision alone is chaotic in what is
  // not: a keyframe's stereo matching runs on the matcher thread and its landmarks join at
  // whichever frame finds the job done, and the keyframe interval is decided on stamps that
  // jitter. From there V2 drifts differently: 640x360, 4 s: replay 0.79 mm, five live runs
  // 0.53-1.22 mm; 1920x1080, 10 s: replay 0.44 mm, live 0.57-0.93 mm (and 0.60 mm, every
  // time, with the matching made synchronous). One run is held to that spread.
  EXPECT_LE(median, 1.7 * replay_ate + 0.3);
}

// A board that drops out mid-run (battery, radio, person): STATUS= names it, the odometry
// carries on with the other board (no frame waits for the missing one), then with vision
// alone when both are gone, and takes the boards back when they return.
TEST(LiveSource, ABoardDroppingOutIsNamedAndTrackingCarriesOn) {
  DaemonConfig c = liveConfig("dropout");
  c.source.simulator.overrides = {"imu.rate_hz=200"};
  c.source.live.camera.capture.exposure_ns = std::llround(c.source.live.emulator.exposure_ms * 1e6);
  for (int i = 0; i < 2; ++i) {
    LiveImuConfig b;
    b.transport = LiveImuConfig::Transport::kEmulator;
    b.address = "board" + std::to_string(i);
    b.name = i == 0 ? "shaft" : "handle";
    c.source.live.imus.push_back(b);
  }
  Daemon d(c);
  ASSERT_EQ(d.variant(), Variant::kV4);
  auto* live = dynamic_cast<LiveSource*>(&d.source());
  d.start();
  runFor(2.0);
  ASSERT_TRUE(d.source().health().empty()) << d.source().health();
  const uint64_t tracking0 = d.stats().status[1];
  EXPECT_GT(tracking0, 30u);
  live->imus()->emulated(1)->setInRange(false);
  runFor(1.5);
  const std::string h = d.statusLine();
  EXPECT_NE(h.find("handle: "), std::string::npos) << h;
  EXPECT_EQ(h.find("shaft: "), std::string::npos) << h;
  const DaemonStats one = d.stats();
  EXPECT_GT(one.status[1], tracking0 + 60) << "tracking on with the other board";
  EXPECT_LE(one.processed_without_imu, 2u) << "no frame waited for the missing board";
  live->imus()->emulated(0)->setInRange(false);
  runFor(1.0);
  const uint64_t without = d.stats().processed_without_imu;
  EXPECT_GT(without, 30u) << "both gone: vision alone";
  live->imus()->emulated(0)->setInRange(true);
  live->imus()->emulated(1)->setInRange(true);
  const int64_t back = monotonicNs();
  while (!d.source().health().empty() && monotonicNs() - back < 5'000'000'000) runFor(0.05);
  EXPECT_TRUE(d.source().health().empty()) << d.source().health();
  EXPECT_LT((monotonicNs() - back) * 1e-9, 3.0);
  runFor(0.2);
  const uint64_t back_without = d.stats().processed_without_imu;
  runFor(0.5);
  EXPECT_LE(d.stats().processed_without_imu, back_without + 2) << "the boards are back";
  d.stop();
  const std::string summary = d.source().summary();
  EXPECT_NE(summary.find("handle (emulated emulator:board1): connected 2x"), std::string::npos)
      << summary;
  std::printf("%s%s\n", summary.c_str(), d.statusLine().c_str());
}

// Absolute ATE of `est` against `gt`, poses associated by equal stamps (with IMU boards the
// poses are in the world frame from the first frame on: gravity and field fix it).
double absoluteAte(const Trajectory& gt, const Trajectory& est) {
  double se = 0;
  size_t n = 0;
  for (size_t i = 0, j = 0; i < est.size(); ++i) {
    while (j < gt.size() && gt.t_ns[j] < est.t_ns[i]) ++j;
    if (j == gt.size() || gt.t_ns[j] != est.t_ns[i]) continue;
    se += (est.T_w_c[i].translation() - gt.T_w_c[j].translation()).squaredNorm();
    ++n;
  }
  return n ? std::sqrt(se / n) * 1e3 : -1;
}

struct BoardsRun {
  double ate_mm = -1;
  uint64_t imu = 0, lost = 0, without_imu = 0;
  uint64_t camera_stalls = 0;  ///< the emulated grabber starved (a loaded machine)
};

// A sequence through the live path: its frames from the emulated grabbers, its two boards'
// samples from look-alikes delivering as BLE does (7.5 ms connection events with jitter):
// in-process (transport emulator) or through D-Bus and the BlueZ look-alike (transport ble).
BoardsRun liveWithBoards(const std::string& seq, int w, int h, uint64_t frames, Variant v,
                         LiveImuConfig::Transport transport) {
  DaemonConfig c = liveConfig("boards");
  c.variant = v;
  c.source.live.emulator.sequence = seq;
  c.source.live.camera.capture.width = w;
  c.source.live.camera.capture.height = h;
  // The grabbers' exposure known: their stamps are the scene's time, as the recording's.
  c.source.live.camera.capture.exposure_ns = std::llround(c.source.live.emulator.exposure_ms * 1e6);
  const bool ble = transport == LiveImuConfig::Transport::kBle;
  for (int i = 0; i < 2; ++i) {
    LiveImuConfig b;
    b.transport = transport;
    b.address = ble ? "C8:4B:00:00:00:0" + std::to_string(i + 1) : "board" + std::to_string(i);
    b.name = "imu" + std::to_string(i);
    c.source.live.imus.push_back(b);
  }
  std::unique_ptr<PrivateBus> bus;
  std::unique_ptr<BluezLookalike> bluez;
  if (ble) {
    bus = std::make_unique<PrivateBus>();
    if (!bus->ok()) ADD_FAILURE() << bus->error();
    bluez = std::make_unique<BluezLookalike>();
  }
  Daemon d(c);
  EXPECT_EQ(d.variant(), v);
  auto* live = dynamic_cast<LiveSource*>(&d.source());
  if (ble) {  // the same world and rig clock as the emulated boards of LiveImus use
    const V4l2Emulator* emu = live->emulator();
    const int64_t first = std::llround(1e9 / 60.0 - 0.5 * c.source.live.emulator.exposure_ms * 1e6);
    std::shared_ptr<const SimSensorClip> world = SimSensorClip::fromSequence(seq);
    for (int i = 0; i < 2; ++i) {
      EmulatedBoardSpec spec;
      spec.mac = c.source.live.imus[static_cast<size_t>(i)].address;
      DeliverySpec del;
      del.seed = static_cast<uint64_t>(i) + 1;
      LookalikeDeviceSpec l;
      l.peripheral = std::make_shared<MetaWearBoardEmulator>(
          spec, simBoardFeed(world, i, [emu, first] {
            const int64_t t0 = emu->rigStartNs();
            return t0 == 0 ? int64_t{0} : t0 + first;
          }),
          del);
      bluez->addDevice(l);
    }
  }
  d.start();
  const int64_t until = monotonicNs() + static_cast<int64_t>((frames / 60.0 + 30) * 1e9);
  while (d.stats().frames_processed < frames && monotonicNs() < until) runFor(0.1);
  runFor(0.3);
  d.stop();
  if (const char* t = std::getenv("TROCAR_LIVE_EQ_TUM")) d.writeTrajectory(t);
  BoardsRun r;
  r.ate_mm = d.accuracy().ate_rmse_mm;
  for (int i = 0; i < 2; ++i) {
    r.imu += live->imus()->board(i).counters().imu.load();
    r.lost += live->imus()->board(i).counters().lost.load();
  }
  r.without_imu = d.stats().processed_without_imu;
  r.camera_stalls = live->cameraCounters().stalls.load();
  std::printf("  live %s with 2 %s boards: ATE %.3f mm over %zu poses; %llu IMU samples, %llu "
              "lost, %llu frames without IMU\n%s",
              toString(v), toString(transport), r.ate_mm, d.accuracy().poses,
              static_cast<unsigned long long>(r.imu), static_cast<unsigned long long>(r.lost),
              static_cast<unsigned long long>(r.without_imu), d.source().summary().c_str());
  return r;
}

// With its boards the live path tracks as replay does on the same data (`trocar replay
// --no-ir`: a live rig has no IR tracker), through the in-process look-alikes and through
// BlueZ's D-Bus API on the BlueZ look-alike. TROCAR_LIVE_EQ_SEQUENCE / _RUNS as above.
void boardsEqualReplay(LiveImuConfig::Transport transport) {
  const char* given = std::getenv("TROCAR_LIVE_EQ_SEQUENCE");
  const char* runs_env = std::getenv("TROCAR_LIVE_EQ_RUNS");
  const int runs = runs_env ? std::max(1, std::atoi(runs_env)) : 1;
  const auto dir = tempDir("boards");
  std::string seq = given ? given : (dir / "seq").string();
  if (!given) {
    Scenario sc = loadScenario(
        "sweep", {"camera.width=640", "camera.height=360", "seed=21", "imu.rate_hz=200"});
    sc.duration_s = 4.0;
    simulateToEuroc(sc, seq, false);
  }
  const SequenceCalibration k = readCalibration(seq + "/mav0/trocar.yaml");
  OdometryOptions o;
  o.variant = Variant::kV4;
  const ReplaySummary r =
      replaySequence(seq, o, (dir / "replay.tum").string(), ReplayStreams::kWithoutIr);
  const double replay_ate =
      absoluteAte(readGroundTruth(seq), readTum((dir / "replay.tum").string()));
  std::printf("%dx%d, %lld frames: replay V4 --no-ir ATE %.3f mm\n", k.rig.cam0.width,
              k.rig.cam0.height, static_cast<long long>(r.frames), replay_ate);
  ASSERT_GT(replay_ate, 0);
  std::vector<double> live;
  for (int i = 0; i < runs; ++i) {
    const BoardsRun b = liveWithBoards(seq, k.rig.cam0.width, k.rig.cam0.height,
                                       static_cast<uint64_t>(r.frames) - 1, Variant::kV4,
                                       transport);
    // The look-alikes lose nothing; the loss counter, which has only arrival times, may count
    // a packet or two when a busy host reads late (docs/hardware.md): at most 1 in 200 here.
    EXPECT_LE(b.lost * 200, b.imu) << b.lost << " counted lost";
    EXPECT_GT(b.imu, static_cast<uint64_t>(r.frames) * 3 * 2 * 9 / 10);  // 200 Hz, two boards
    // A camera stall (the emulator's grabber starved on a loaded machine: seen once in a CI dry
    // run beside two other jobs) leaves a frame or two around it without IMU.
    EXPECT_LE(b.without_imu, 3u + 2 * b.camera_stalls);
    live.push_back(b.ate_mm);
  }
  std::sort(live.begin(), live.end());
  const double median = live[live.size() / 2];
  std::printf("  live median of %d: %.3f mm (%+.1f %% of replay)\n", runs, median,
              100 * (median - replay_ate) / replay_ate);
  EXPECT_LE(std::abs(median - replay_ate), 0.1 * replay_ate);
}

TEST(LiveSource, WithEmulatedBoardsTheLivePathTracksAsReplayDoes) {
  boardsEqualReplay(LiveImuConfig::Transport::kEmulator);
}

TEST(LiveSource, WithBoardsOnTheBlueZLookalikeTheLivePathTracksAsReplayDoes) {
  if (!PrivateBus::available()) GTEST_SKIP() << "dbus-daemon is not installed";
  boardsEqualReplay(LiveImuConfig::Transport::kBle);
}

}  // namespace
}  // namespace trocar
