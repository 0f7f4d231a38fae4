// trocard's configuration: the shipped files load (trocard.yaml to exactly the defaults), every
// class of bad input names the right file, line and key, and reloadableDiff reports every key
// that needs a restart.
#include <fcntl.h>
#include <gtest/gtest.h>
#include <sys/stat.h>
#include <unistd.h>
#include <yaml-cpp/yaml.h>

#include <chrono>
#include <filesystem>
#include <fstream>
#include <functional>
#include <future>
#include <set>
#include <string>

#include "core/frontend/lk_tracker.h"
#include "core/odometry/odometry_options_yaml.h"
#include "core/util/error.h"
#include "daemon/config.h"

namespace trocar {
namespace {

const std::string kSource = TROCAR_SOURCE_DIR;

// Every directory writeConfig makes, under one per process, removed when the tests end
// (hundreds per run used to stay in /tmp).
const std::filesystem::path& configRoot() {
  static const struct Root {
    std::filesystem::path path =
        std::filesystem::path(testing::TempDir()) / ("daemon_config_" + std::to_string(getpid()));
    ~Root() {
      std::error_code ec;
      std::filesystem::remove_all(path, ec);
    }
  } root;
  return root.path;
}

// A config file with `text` in a fresh directory of its own.
std::string writeConfig(const std::string& text, const std::string& name = "trocard.yaml") {
  static int n = 0;
  const std::filesystem::path dir = configRoot() / std::to_string(n++);
  std::filesystem::create_directories(dir);
  const std::string path = (dir / name).string();
  std::ofstream(path) << text;
  return path;
}

std::string errorOf(const std::string& text, std::string* path_out = nullptr) {
  const std::string path = writeConfig(text);
  if (path_out) *path_out = path;
  try {
    loadDaemonConfig(path);
  } catch (const ConfigError& e) {
    return e.what();
  }
  return "(no error)";
}

// The message must start "FILE:LINE: KEY: " and contain `what`.
void expectError(const std::string& text, int line, const std::string& key,
                 const std::string& what) {
  std::string path;
  const std::string e = errorOf(text, &path);
  const std::string prefix =
      path + ":" + std::to_string(line) + ": " + (key.empty() ? "" : key + ": ");
  EXPECT_EQ(e.substr(0, prefix.size()), prefix) << "config:\n" << text;
  EXPECT_NE(e.find(what), std::string::npos) << e;
  EXPECT_EQ(e.find('\n'), std::string::npos) << "one line: " << e;
}

// Dotted paths of the leaves of a YAML map ("publish.igtl.port"; odometry keys are flat).
void leafKeys(const YAML::Node& map, const std::string& prefix, std::set<std::string>* out) {
  for (const auto& kv : map) {
    const std::string k = prefix + kv.first.as<std::string>();
    if (kv.second.IsMap() && kv.second.size() > 0)
      leafKeys(kv.second, k + ".", out);
    else
      out->insert(k);
  }
}

// Every documented key, each set to a valid value other than its default.
constexpr const char* kEverythingChanged = R"(
source:
  kind: replay
  simulator:
    scenario: occlusion
    resolution: 640x480
    seed: 7
    clip_seconds: 2.5
    overrides: ["render.noise_sigma=3"]
  replay:
    path: seq
    realtime: false
    loop: true
  live:
    calibration: rig.yaml
    camera:
      layout: side-by-side
      left: /dev/v4l/by-id/usb-grabber-video-index0
      right: /dev/video5
      format: mjpeg
      resolution: 3840x1080
      fps: 50
      buffers: 6
      pair_tolerance_ms: 2
      exposure_ms: 10
      timeout_ms: 800
      reopen_interval_ms: 2000
    imus: [{ble: "C8:4B:10:12:34:56", gyro_hz: 400}]
    emulator:
      sequence: seq
      stamp_jitter_us: 50
      right_offset_us: -200
      exposure_ms: 4
      board_interval_ms: 15
      board_jitter_us: 200
      board_stalls_per_min: 6
variant: V3
max_imu_extrapolation_ms: 2.5
odometry:
  min_inliers: 30
  keyframe_min_tracked: 100
  keyframe_max_interval_s: 0.25
  keyframe_max_rotation_deg: 5
  max_landmarks: 200
  ransac_px: 3
  ransac_iterations: 50
  sanity_rotation_deg: 2
  sanity_pivot_m: 0.004
  max_rms_px: 2
  attitude_blend: 0.2
  gyro_attitude: false
  bias_attitude: false
  attitude_gain: 0.01
  initial_insertion_m: 0.09
  ir_align_s: 2
  ir_settle_s: 0.5
  insertion_rate_tau_s: 0.5
  insertion_coast_s: 2
  lk.window: 21
  lk.levels: 2
  lk.epsilon: 0.03
  lk.coarse_epsilon: 0.2
  lk.fb_max_px: 0.7
  stereo.max_features: 500
  stereo.max_hamming: 50
  stereo.ratio: 0.8
  stereo.epipolar_max: 0.003
  refine.sigma_px: 1.5
  refine.huber: 3
  refine.sigma_pivot_m: 0.001
  refine.sigma_rot_rad: 0.001
  trocar.min_lines: 10
  trocar.min_eigenvalue: 0.03
  trocar.max_rms_m: 0.004
  optimization.enabled: true
  optimization.window: 8
  optimization.trigger: 4
  optimization.gamma: 0.3
  optimization.huber_delta: 2.0
  optimization.var_reprojection: 1.0
  optimization.var_gyro: 0.001
  optimization.var_pivot: 0.5
  optimization.var_gravity: 0.05
  optimization.var_field: 5.0
  optimization.gyro_random_walk: 3.0e-05
  optimization.bias_prior_sigma: 0.5
  optimization.max_iterations: 20
  optimization.estimate_gyro_bias: false
  optimization.optimise_landmarks: false
  optimization.adaptive_weights: true
  optimization.adaptive_rate: 0.25
  optimization.normalise_counts: false
  optimization.hold_oldest: true
  optimization.feedback_pose: false
  correction_frames: 20
  correction_resolution_deg: 0.05
  bias_resolution_dps: 0.03
  correction_resolution_mm: 0.3
publish:
  device_name: Scope
  shm:
    enabled: false
    name: /trocar-test
    slots: 64
    mode: "0600"
    group: "0"
  udp:
    enabled: true
    destinations: [239.1.2.3:18945]
    multicast_ttl: 2
    multicast_loopback: false
    multicast_interface: 127.0.0.1
  igtl:
    enabled: false
    bind: 0.0.0.0
    port: 18950
    allowlist: [10.0.0.0/8]
    max_clients: 2
    client_buffer_kb: 128
    idle_timeout_s: 30
threads:
  odometry_priority: 0
  odometry_cpu: 1
  eye_helper: false
  eye_helper_cpu: 0
  mlockall: false
  background_nice: 5
rings:
  frames: 8
  frames_overflow: drop-newest
  imu: 2048
  keyframes: 32
run:
  seconds: 3
  summary: false
  trajectory: out.tum
log_level: debug
)";

const std::set<std::string> kReloadable = {"publish.udp.destinations", "publish.igtl.allowlist",
                                           "log_level"};
// Documented but not yet settable to anything but its default.
const std::set<std::string> kNotYetSettable = {};

TEST(DaemonConfig, ShippedFileLoadsToExactlyTheDefaults) {
  const std::string path = kSource + "/config/trocard.yaml";
  const DaemonConfig c = loadDaemonConfig(path);
  const DaemonConfig d;
  EXPECT_EQ(c.path, path);
  // reloadableDiff compares every restart-only key (its completeness is tested below) ...
  const std::vector<std::string> diff = reloadableDiff(d, c);
  EXPECT_TRUE(diff.empty()) << diff.front();
  // ... and these are the reloadable rest.
  EXPECT_EQ(c.publish.udp.destinations, d.publish.udp.destinations);
  EXPECT_EQ(c.publish.igtl.allowlist, d.publish.igtl.allowlist);
  EXPECT_EQ(c.log_level, d.log_level);
  EXPECT_TRUE(odometryOptionsDiff(c.odometry, d.odometry).empty());
  EXPECT_EQ(c.publish.shm.mode, 0640u);
}

TEST(DaemonConfig, ShippedFileDocumentsEveryOdometryKey) {
  std::set<std::string> keys;
  leafKeys(YAML::LoadFile(kSource + "/config/trocard.yaml"), "", &keys);
  for (const std::string& k : odometryOptionKeys()) {
    if (k != "variant") {
      EXPECT_TRUE(keys.count("odometry." + k)) << "odometry." << k;
    }
  }
  EXPECT_TRUE(keys.count("variant"));
  EXPECT_FALSE(keys.count("odometry.variant"));
}

TEST(DaemonConfig, DemoFileLoads) {
  const DaemonConfig c = loadDaemonConfig(kSource + "/config/trocard-demo.yaml");
  EXPECT_EQ(c.source.kind, SourceKind::kSimulator);
  EXPECT_EQ(c.source.simulator.width, 960);
  EXPECT_EQ(c.source.simulator.height, 540);
  EXPECT_LT(c.source.simulator.clip_seconds, SimulatorSourceConfig{}.clip_seconds);
  EXPECT_EQ(c.run.seconds, 10.0);
  EXPECT_TRUE(c.run.summary);
}

TEST(DaemonConfig, EmptyFileAndEmptySectionsAreDefaults) {
  for (const char* text : {"", "# nothing but a comment\n", "publish:\nthreads:\nodometry:\n"}) {
    const DaemonConfig c = loadDaemonConfig(writeConfig(text));
    EXPECT_TRUE(reloadableDiff(DaemonConfig{}, c).empty()) << text;
    EXPECT_EQ(c.log_level, "info");
    EXPECT_EQ(c.publish.igtl.allowlist, DaemonConfig{}.publish.igtl.allowlist);
  }
}

TEST(DaemonConfig, ReloadableDiffReportsEveryRestartOnlyKey) {
  const std::string path = writeConfig(kEverythingChanged);
  std::filesystem::create_directory(std::filesystem::path(path).parent_path() / "seq");
  const DaemonConfig changed = loadDaemonConfig(path);

  // The fixture sets exactly the keys trocard.yaml documents ...
  std::set<std::string> documented, fixture;
  leafKeys(YAML::LoadFile(kSource + "/config/trocard.yaml"), "", &documented);
  leafKeys(YAML::Load(kEverythingChanged), "", &fixture);
  EXPECT_EQ(documented, fixture);

  // ... each to a new value, so every key but the reloadable ones needs a restart.
  const std::vector<std::string> diff = reloadableDiff(DaemonConfig{}, changed);
  const std::set<std::string> reported(diff.begin(), diff.end());
  EXPECT_EQ(reported.size(), diff.size()) << "a key reported twice";
  std::set<std::string> expected;
  for (const std::string& k : documented)
    if (!kReloadable.count(k) && !kNotYetSettable.count(k)) expected.insert(k);
  EXPECT_EQ(reported, expected);

  // The reloadable keys changed too, and are not reported.
  EXPECT_EQ(changed.publish.udp.destinations, std::vector<std::string>{"239.1.2.3:18945"});
  EXPECT_EQ(changed.publish.igtl.allowlist, std::vector<std::string>{"10.0.0.0/8"});
  EXPECT_EQ(changed.log_level, "debug");
  DaemonConfig reload_only;
  reload_only.publish.udp.destinations = {"127.0.0.1:5000"};
  reload_only.publish.igtl.allowlist = {};
  reload_only.log_level = "trace";
  EXPECT_TRUE(reloadableDiff(DaemonConfig{}, reload_only).empty());
}

TEST(DaemonConfig, ValuesAreParsed) {
  const std::string path = writeConfig(kEverythingChanged);
  const std::filesystem::path dir = std::filesystem::path(path).parent_path();
  std::filesystem::create_directory(dir / "seq");
  const DaemonConfig c = loadDaemonConfig(path);
  EXPECT_EQ(c.source.kind, SourceKind::kReplay);
  EXPECT_EQ(c.source.replay.path, (dir / "seq").string()) << "relative to the config's directory";
  EXPECT_EQ(c.source.simulator.width, 640);
  EXPECT_EQ(c.source.simulator.height, 480);
  EXPECT_EQ(c.variant, Variant::kV3);
  EXPECT_EQ(c.odometry.variant, Variant::kV3) << "the odometry runs the top-level variant";
  EXPECT_EQ(c.odometry.lk.window, 21);
  EXPECT_EQ(c.odometry.stereo.epipolar_max, 0.003);
  EXPECT_EQ(c.publish.shm.mode, 0600u);
  EXPECT_EQ(c.rings.frames_overflow, RingOverflow::kDropNewest);
  EXPECT_EQ(c.publish.igtl.port, 18950);
  EXPECT_EQ(c.threads.odometry_priority, 0);
  // A bare 0640 is the mode 0640, not 640 (YAML 1.2) nor 416 (yaml-cpp's own integer reading).
  EXPECT_EQ(loadDaemonConfig(writeConfig("publish:\n  shm:\n    mode: 0640\n")).publish.shm.mode,
            0640u);
}

TEST(DaemonConfig, UnknownKeysNameTheirLine) {
  expectError("sourc:\n  kind: replay\n", 1, "sourc", "unknown key");
  expectError("# comment\npublish:\n  igtl:\n    port: 1\n    prot: 2\n", 5, "publish.igtl.prot",
              "unknown key");
  expectError("odometry:\n  min_inliers: 30\n  lk.windw: 3\n", 3, "odometry.lk.windw",
              "unknown option");
  expectError("run:\n  seconds: 1\n  seconds: 2\n", 3, "run.seconds", "duplicate key");
  expectError("odometry:\n  variant: V2\n", 2, "odometry.variant", "top-level 'variant'");
}

TEST(DaemonConfig, WrongTypesNameTheirLine) {
  expectError("threads:\n  mlockall: maybe\n", 2, "threads.mlockall", "expected true or false");
  expectError("publish:\n  igtl:\n    port: \"18944\"\n", 3, "publish.igtl.port",
              "expected an integer");
  expectError("publish:\n  igtl:\n    port: 0x10\n", 3, "publish.igtl.port", "expected an integer");
  expectError("publish:\n  igtl:\n    port:\n      a: 1\n", 3, "publish.igtl.port", "a map");
  expectError("run:\n  seconds: soon\n", 2, "run.seconds", "expected a number");
  expectError("run:\n  seconds: .inf\n", 2, "run.seconds", "expected a number");
  expectError("publish: 5\n", 1, "publish", "expected a map");
  expectError("publish:\n  igtl:\n    allowlist: 10.0.0.0/8\n", 3, "publish.igtl.allowlist",
              "expected a list");
  expectError("odometry:\n  min_inliers: many\n", 2, "odometry.min_inliers", "wrong type");
  expectError("odometry: [1]\n", 1, "odometry", "expected a map");
}

TEST(DaemonConfig, OutOfRangeValuesNameTheirLine) {
  expectError("publish:\n  igtl:\n    port: 70000\n", 3, "publish.igtl.port", "0..65535");
  expectError("publish:\n  igtl:\n    port: -1\n", 3, "publish.igtl.port", "out of range");
  expectError("threads:\n  odometry_priority: 100\n", 2, "threads.odometry_priority", "0..99");
  expectError("threads:\n  background_nice: 20\n", 2, "threads.background_nice", "0..19");
  expectError("threads:\n  background_nice: -5\n", 2, "threads.background_nice", "0..19");
  expectError("threads:\n  odometry_cpu: 99999999999999999999\n", 2, "threads.odometry_cpu",
              "out of range");
  expectError("threads:\n  eye_helper_cpu: -2\n", 2, "threads.eye_helper_cpu", "out of range");
  expectError("threads:\n  eye_helper: 2\n", 2, "threads.eye_helper", "");
  expectError("rings:\n  imu: 1000\n", 2, "rings.imu", "power of two");
  expectError("rings:\n  frames: 1\n", 2, "rings.frames", "out of range");
  expectError("publish:\n  shm:\n    slots: 3\n", 3, "publish.shm.slots", "power of two");
  expectError("publish:\n  igtl:\n    max_clients: 0\n", 3, "publish.igtl.max_clients", "1..64");
  expectError("publish:\n  igtl:\n    idle_timeout_s: 3601\n", 3, "publish.igtl.idle_timeout_s",
              "0..3600");
  expectError("publish:\n  igtl:\n    idle_timeout_s: -1\n", 3, "publish.igtl.idle_timeout_s",
              "0..3600");
  expectError("publish:\n  udp:\n    multicast_ttl: 256\n", 3, "publish.udp.multicast_ttl",
              "0..255");
  expectError("source:\n  simulator:\n    clip_seconds: 0\n", 3, "source.simulator.clip_seconds",
              "out of range");
  expectError("source:\n  simulator:\n    seed: -1\n", 3, "source.simulator.seed", "out of range");
  expectError("max_imu_extrapolation_ms: 500\n", 1, "max_imu_extrapolation_ms", "out of range");
}

TEST(DaemonConfig, BadFormatsNameTheirLine) {
  expectError("source:\n  simulator:\n    resolution: 1920*1080\n", 3,
              "source.simulator.resolution", "expected WxH");
  expectError("source:\n  simulator:\n    resolution: 1920x\n", 3, "source.simulator.resolution",
              "expected WxH");
  expectError("source:\n  simulator:\n    resolution: 1921x1080\n", 3,
              "source.simulator.resolution", "even");
  expectError("publish:\n  shm:\n    mode: \"0648\"\n", 3, "publish.shm.mode", "octal");
  expectError("publish:\n  shm:\n    mode: rw-r-----\n", 3, "publish.shm.mode", "octal");
  expectError("publish:\n  shm:\n    mode: \"0666\"\n", 3, "publish.shm.mode", "write access");
  expectError("publish:\n  shm:\n    mode: \"0440\"\n", 3, "publish.shm.mode", "owner");
  expectError("publish:\n  shm:\n    name: trocar-poses\n", 3, "publish.shm.name", "POSIX shm");
  expectError("publish:\n  shm:\n    name: /run/../etc/poses\n", 3, "publish.shm.name",
              "absolute path");
  EXPECT_EQ(
      loadDaemonConfig(writeConfig("publish:\n  shm:\n    name: /run/trocar/x\n")).publish.shm.name,
      "/run/trocar/x");
  expectError("rings:\n  frames_overflow: drop-middle\n", 2, "rings.frames_overflow",
              "drop-oldest or drop-newest");
  expectError("\nvariant: V5\n", 2, "variant", "V1, V2, V3 or V4");
  expectError("source:\n  kind: camera\n", 2, "source.kind", "simulator, replay or live");
  expectError("log_level: verbose\n", 1, "log_level", "trace, debug, info, warn or error");
  expectError("publish:\n  device_name: ThisNameIsFarTooLongForIgtl\n", 2, "publish.device_name",
              "20-byte");
  expectError("publish:\n  igtl:\n    bind: localhost\n", 3, "publish.igtl.bind", "IPv4");
  expectError("publish:\n  udp:\n    multicast_interface: eth0\n", 3,
              "publish.udp.multicast_interface", "IPv4");
  expectError("publish:\n  shm:\n    group: no-such-group-trocar-test\n", 3, "publish.shm.group",
              "no such group");
}

TEST(DaemonConfig, ListItemsNameTheirOwnLine) {
  const char* udp =
      "publish:\n"
      "  udp:\n"
      "    destinations:\n"
      "      - 127.0.0.1:5000\n"
      "      - host.example:6000\n"
      "      - 127.0.0.1\n";
  expectError(udp, 6, "publish.udp.destinations[2]", "expected host:port");
  expectError("publish:\n  udp:\n    destinations: [\"127.0.0.1:99999\"]\n", 3,
              "publish.udp.destinations[0]", "bad port");
  expectError("publish:\n  udp:\n    destinations: [\"10.0.0:5000\"]\n", 3,
              "publish.udp.destinations[0]", "not an IPv4 address or a host name");
  expectError("publish:\n  igtl:\n    allowlist:\n      - 127.0.0.1\n      - 10.0.0.0/33\n", 5,
              "publish.igtl.allowlist[1]", "0..32");
  expectError("publish:\n  igtl:\n    allowlist: [10.0.0/8]\n", 3, "publish.igtl.allowlist[0]",
              "CIDR");
  expectError("source:\n  simulator:\n    overrides:\n      - seed\n", 4,
              "source.simulator.overrides[0]", "KEY=VALUE");
}

TEST(DaemonConfig, SourcesAreChecked) {
  expectError("source:\n  kind: replay\n", 2, "source.replay.path", "required");
  expectError("source:\n  kind: replay\n  replay:\n    path: \"\"\n", 2, "source.replay.path",
              "required");
  expectError("source:\n  kind: replay\n  replay:\n    path: /no/such/sequence\n", 4,
              "source.replay.path", "no such sequence directory");
  expectError("source:\n  simulator:\n    scenario: no-such-scenario\n", 3,
              "source.simulator.scenario", "no-such-scenario");
  expectError("source:\n  simulator:\n    overrides: [\"render.nosie=3\"]\n", 3,
              "source.simulator.overrides", "nosie");
}

TEST(DaemonConfig, ScenarioFilesAreTakenFromTheConfigsDirectory) {
  const std::string path =
      writeConfig("source:\n  simulator:\n    scenario: mine.yaml\n    overrides: [seed=3]\n");
  const std::filesystem::path dir = std::filesystem::path(path).parent_path();
  std::filesystem::copy_file(kSource + "/config/scenarios/sweep.yaml", dir / "mine.yaml");
  EXPECT_EQ(loadDaemonConfig(path).source.simulator.scenario, (dir / "mine.yaml").string());
  std::filesystem::remove(dir / "mine.yaml");
  EXPECT_THROW(loadDaemonConfig(path), ConfigError);
}

TEST(DaemonConfig, UnreadableFilesAreConfigErrors) {
  const std::string missing = testing::TempDir() + "/no-such-trocard.yaml";
  try {
    loadDaemonConfig(missing);
    FAIL() << "no error";
  } catch (const ConfigError& e) {
    EXPECT_EQ(std::string(e.what()), missing + ": cannot open");
  }
  try {
    loadDaemonConfig(testing::TempDir());
    FAIL() << "no error";
  } catch (const ConfigError& e) {
    EXPECT_NE(std::string(e.what()).find("is a directory"), std::string::npos) << e.what();
  }
  std::string path;
  const std::string e = errorOf("publish:\n  igtl: [1, 2\n", &path);
  EXPECT_EQ(e.rfind(path + ":", 0), 0u) << e;
  expectError("- a\n- b\n", 1, "", "expected a map");
}

// Every odometry option has a range, checked with the rest: what passes the check cannot
// fail at start (LkTracker throws for a window or pyramid it cannot run; max_landmarks sizes
// buffers reserved at start).
TEST(DaemonConfig, OdometryOptionsHaveRanges) {
  expectError("odometry:\n  lk.window: 4\n", 2, "odometry.lk.window", "5..31");
  expectError("odometry:\n  lk.window: 16\n", 2, "odometry.lk.window", "odd");
  expectError("odometry:\n  lk.window: 33\n", 2, "odometry.lk.window", "5..31");
  expectError("odometry:\n  lk.levels: 100\n", 2, "odometry.lk.levels", "0..6");
  expectError("odometry:\n  max_landmarks: 1000000000\n", 2, "odometry.max_landmarks",
              "out of range");
  expectError("odometry:\n  max_landmarks: 1e9\n", 2, "odometry.max_landmarks",
              "expected an integer");
  expectError("odometry:\n  min_inliers: 3\n", 2, "odometry.min_inliers", "out of range");
  expectError("odometry:\n  ransac_px: 0\n", 2, "odometry.ransac_px", "out of range");
  expectError("odometry:\n  attitude_blend: 1.5\n", 2, "odometry.attitude_blend", "0..1");
}

// The windowed optimisation's keys (docs/optimization.md): variances are divisors, γ a
// fraction, a window needs a gyro interval, and a trigger beyond the window would leave
// keyframes that no window ever optimises.
TEST(DaemonConfig, OptimisationOptionsHaveRanges) {
  for (const char* var : {"var_reprojection", "var_gyro", "var_pivot", "var_gravity", "var_field"})
    for (const char* v : {"0", "-1"})
      expectError(std::string("odometry:\n  optimization.") + var + ": " + v + "\n", 2,
                  std::string("odometry.optimization.") + var, "out of range");
  expectError("odometry:\n  optimization.gamma: 1.5\n", 2, "odometry.optimization.gamma", "0..1");
  expectError("odometry:\n  optimization.gamma: -0.1\n", 2, "odometry.optimization.gamma", "0..1");
  expectError("odometry:\n  optimization.window: 1\n", 2, "odometry.optimization.window", "2..50");
  expectError("odometry:\n  optimization.window: 5\n  optimization.trigger: 6\n", 3,
              "odometry.optimization.trigger", "never be optimised");
  expectError("odometry:\n  optimization.window: 4\n", 2, "odometry.optimization.window",
              "never be optimised");  // the default trigger, 10, is above it
  expectError("odometry:\n  optimization.enabled: 1\n", 2, "odometry.optimization.enabled",
              "true or false");
  const DaemonConfig c = loadDaemonConfig(writeConfig(
      "odometry:\n  optimization.window: 6\n  optimization.trigger: 3\n  optimization.gamma: 0\n"));
  EXPECT_EQ(c.odometry.optimization.window.window, 6);
  EXPECT_EQ(c.odometry.optimization.window.trigger, 3);
  EXPECT_EQ(c.odometry.optimization.solver.gamma, 0.0);
}

// Invariant: every number and integer option refuses a value far outside any sane range.
TEST(DaemonConfig, EveryOdometryNumberRefusesFarOutOfRange) {
  for (const std::string& k : odometryOptionKeys()) {
    if (k == "variant" || k == "gyro_attitude" || k == "bias_attitude" ||
        k == "optimization.enabled" || k == "optimization.estimate_gyro_bias" ||
        k == "optimization.optimise_landmarks" || k == "optimization.adaptive_weights" ||
        k == "optimization.normalise_counts" || k == "optimization.hold_oldest" ||
        k == "optimization.feedback_pose")
      continue;  // not numbers
    for (const char* v : {"-1000000000", "1000000000"})
      expectError("odometry:\n  " + k + ": " + v + "\n", 2, "odometry." + k, "out of range");
  }
}

// Invariant: the configuration accepts exactly the LK windows and pyramids LkTracker runs.
TEST(DaemonConfig, LkRangesAreWhatTheTrackerAccepts) {
  const auto tracker_ok = [](const LkOptions& o) {
    try {
      LkTracker t(o);
      return true;
    } catch (const std::invalid_argument&) {
      return false;
    }
  };
  const auto config_ok = [](const std::string& key, int v) {
    try {
      loadDaemonConfig(writeConfig("odometry:\n  " + key + ": " + std::to_string(v) + "\n"));
      return true;
    } catch (const ConfigError&) {
      return false;
    }
  };
  for (int w = -1; w <= 40; ++w) {
    LkOptions o;
    o.window = w;
    EXPECT_EQ(config_ok("lk.window", w), tracker_ok(o)) << "lk.window " << w;
  }
  for (int l = -2; l <= 10; ++l) {
    LkOptions o;
    o.levels = l;
    EXPECT_EQ(config_ok("lk.levels", l), tracker_ok(o)) << "lk.levels " << l;
  }
}

// Options that contradict each other: vision could never support a pose, or every frame
// would be a keyframe.
TEST(DaemonConfig, OdometryOptionsAgree) {
  expectError("odometry:\n  max_landmarks: 20\n", 2, "odometry.max_landmarks", "min_inliers");
  expectError("odometry:\n  min_inliers: 50\n  max_landmarks: 40\n", 3, "odometry.max_landmarks",
              "min_inliers 50");
  expectError("odometry:\n  keyframe_min_tracked: 400\n", 2, "odometry.keyframe_min_tracked",
              "max_landmarks 300");
}

TEST(DaemonConfig, OdometryRefusesNonFiniteHexAndDuplicates) {
  expectError("odometry:\n  ransac_px: .nan\n", 2, "odometry.ransac_px", "expected a number");
  expectError("odometry:\n  attitude_gain: .inf\n", 2, "odometry.attitude_gain",
              "expected a number");
  expectError("odometry:\n  ransac_px: 1e308\n", 2, "odometry.ransac_px", "out of range");
  expectError("odometry:\n  min_inliers: 0x1E\n", 2, "odometry.min_inliers", "expected an integer");
  expectError("odometry:\n  lk.window: 017\n", 2, "odometry.lk.window", "expected an integer");
  expectError("odometry:\n  min_inliers: 30\n  min_inliers: 40\n", 3, "odometry.min_inliers",
              "duplicate key");
  expectError("odometry:\n  gyro_attitude: \"true\"\n", 2, "odometry.gyro_attitude",
              "expected true or false");
}

// Each destination is a sendto per pose on the publishing path: 10,000 of them dropped trocard
// to 23 Hz.
TEST(DaemonConfig, UdpDestinationsAreBounded) {
  std::string list;
  for (int i = 0; i < 16; ++i)
    list += (i ? ", " : "") + std::string("127.0.0.1:") + std::to_string(5000 + i);
  EXPECT_EQ(loadDaemonConfig(writeConfig("publish:\n  udp:\n    destinations: [" + list + "]\n"))
                .publish.udp.destinations.size(),
            16u);
  expectError("publish:\n  udp:\n    destinations: [" + list + ", 127.0.0.1:6000]\n", 3,
              "publish.udp.destinations", "at most 16");
}

// Loads `path` on another thread; a load that blocks on a FIFO is released by opening the
// FIFO's write end, so a regression fails instead of hanging the suite.
std::string errorWithin(const std::function<void()>& load, const std::string& fifo) {
  auto done = std::async(std::launch::async, [&]() -> std::string {
    try {
      load();
    } catch (const std::exception& e) {
      return e.what();
    }
    return "(no error)";
  });
  if (done.wait_for(std::chrono::seconds(3)) != std::future_status::ready) {
    const int fd = open(fifo.c_str(), O_WRONLY);
    if (fd >= 0) close(fd);
    done.wait();
    return "(hung)";
  }
  return done.get();
}

TEST(DaemonConfig, NonRegularFilesAreRefusedBeforeReading) {
  const std::string dir = std::filesystem::path(writeConfig("")).parent_path().string();
  const std::string fifo = dir + "/fifo.yaml";
  ASSERT_EQ(mkfifo(fifo.c_str(), 0600), 0);
  std::string e = errorWithin([&] { loadDaemonConfig(fifo); }, fifo);
  EXPECT_EQ(e, fifo + ": not a regular file");
  const std::string path = writeConfig("source:\n  simulator:\n    scenario: " + fifo + "\n");
  e = errorWithin([&] { loadDaemonConfig(path); }, fifo);
  EXPECT_EQ(e.rfind(path + ":3: source.simulator.scenario: ", 0), 0u) << e;
  EXPECT_NE(e.find("not a regular file"), std::string::npos) << e;
  if (e == "(hung)") return;  // /dev/zero would not stop: it fills memory
  expectError("source:\n  simulator:\n    scenario: /dev/zero\n", 3, "source.simulator.scenario",
              "not a regular file");
  expectError("source:\n  simulator:\n    scenario: " + dir + "\n", 3, "source.simulator.scenario",
              "not a regular file");
}

TEST(DaemonConfig, OneDocumentPerFile) {
  expectError("log_level: info\n---\nlog_level: debug\n", 3, "", "one document");
  EXPECT_NE(errorOf("log_level: info\n---\n").find("one document"), std::string::npos);
}

// A tagged or quoted scalar is a string: it is no number and no boolean.
TEST(DaemonConfig, TaggedStringsAreNotNumbers) {
  expectError("publish:\n  igtl:\n    port: !!str 5\n", 3, "publish.igtl.port",
              "expected an integer");
  expectError("run:\n  seconds: !!str 5\n", 2, "run.seconds", "expected a number");
  expectError("threads:\n  mlockall: !!str true\n", 2, "threads.mlockall",
              "expected true or false");
  expectError("odometry:\n  min_inliers: !!str 30\n", 2, "odometry.min_inliers",
              "expected an integer");
  expectError("odometry:\n  ransac_px: !!str 2\n", 2, "odometry.ransac_px", "expected a number");
  // Core-schema tags of the right type are fine.
  EXPECT_EQ(
      loadDaemonConfig(writeConfig("publish:\n  igtl:\n    port: !!int 5\n")).publish.igtl.port, 5);
}

TEST(DaemonConfig, NulBytesInNamesAreRefused) {
  expectError("publish:\n  shm:\n    name: \"/trocar\\0x\"\n", 3, "publish.shm.name", "NUL");
  expectError("publish:\n  device_name: \"Cam\\0era\"\n", 2, "publish.device_name", "NUL");
  expectError("source:\n  live:\n    camera:\n      left: \"/dev/video0\\0\"\n", 4,
              "source.live.camera.left", "NUL");
}

// The clip is rendered at start and held (locked) in memory: 8 bits x 2 eyes x frames.
TEST(DaemonConfig, SimulatorClipMustFitInMemory) {
  expectError("source:\n  simulator:\n    resolution: 7680x4320\n    clip_seconds: 60\n", 2,
              "source.simulator", "222.5 GiB");
  // The default clip (1080p, 4 s at 60 Hz: 0.93 GiB) fits.
  EXPECT_NO_THROW(loadDaemonConfig(writeConfig("source:\n  simulator:\n    clip_seconds: 4\n")));
}

TEST(DaemonConfig, GroupIdsAreInRange) {
  expectError("publish:\n  shm:\n    group: \"4294967295\"\n", 3, "publish.shm.group",
              "0..4294967294");
  expectError("publish:\n  shm:\n    group: \"99999999999999999999\"\n", 3, "publish.shm.group",
              "0..4294967294");
  EXPECT_EQ(loadDaemonConfig(writeConfig("publish:\n  shm:\n    group: \"0\"\n")).publish.shm.group,
            "0");
}

TEST(DaemonConfig, LongValuesAreShortenedInMessages) {
  const std::string big(2 << 20, 'a');
  for (const std::string& text :
       {"log_level: " + big + "\n", "publish:\n  shm:\n    name: /" + big + "\n",
        "publish:\n  igtl:\n    port: " + big + "\n", "? " + big + "\n: 1\n",
        "source:\n  simulator:\n    overrides: [\"" + big + "=1\"]\n",
        "source:\n  simulator:\n    scenario: /" + big + "\n"}) {
    const std::string e = errorOf(text);
    EXPECT_LT(e.size(), 600u) << e.substr(0, 600);
    EXPECT_NE(e.find("…"), std::string::npos)
        << e.substr(0, 600) << "\nconfig: " << text.substr(0, 60);
  }
}

TEST(DaemonConfig, ScenarioErrorsBlameTheirOwnKey) {
  expectError("source:\n  simulator:\n    scenario: no-such-scenario\n    overrides: [seed=3]\n", 3,
              "source.simulator.scenario", "no-such-scenario");
  expectError("source:\n  simulator:\n    overrides: [seed=3]\n    scenario: no-such-scenario\n", 4,
              "source.simulator.scenario", "no-such-scenario");
  expectError("source:\n  simulator:\n    scenario: sweep\n    overrides: [\"render.nosie=3\"]\n",
              4, "source.simulator.overrides", "nosie");
}

// The key table trocar replay --config uses: with no prefix, its messages name the bare key.
TEST(OdometryOptionsYaml, ReplayMessagesAndValues) {
  OdometryOptions o;
  applyOdometryOptions(YAML::Load("min_inliers: 30\nlk.window: 21\nvariant: v2\n"), "f.yaml", "",
                       &o);
  EXPECT_EQ(o.min_inliers, 30);
  EXPECT_EQ(o.lk.window, 21);
  EXPECT_EQ(o.variant, Variant::kV2);
  EXPECT_EQ(odometryOptionsDiff(o, OdometryOptions{}),
            (std::vector<std::string>{"variant", "min_inliers", "lk.window"}));
  const auto message = [](const std::string& text, const std::string& prefix) {
    OdometryOptions p;
    try {
      applyOdometryOptions(YAML::Load(text), "f.yaml", prefix, &p);
    } catch (const InputError& e) {
      return std::string(e.what());
    }
    return std::string("(no error)");
  };
  EXPECT_EQ(message("min_inliers: 30\nlk.windw: 3\n", ""), "f.yaml:2: lk.windw: unknown option");
  EXPECT_EQ(message("min_inliers: 2.5\n", ""),
            "f.yaml:1: min_inliers: wrong type: expected an integer, got '2.5'");
  EXPECT_EQ(message("min_inliers: 2.5\n", "odometry."),
            "f.yaml:1: odometry.min_inliers: wrong type: expected an integer, got '2.5'");
  // A bad value leaves the options as they were.
  OdometryOptions q;
  EXPECT_THROW(
      applyOdometryOptions(YAML::Load("min_inliers: 30\nlk.window: 4\n"), "f.yaml", "", &q),
      InputError);
  EXPECT_EQ(q.min_inliers, OdometryOptions{}.min_inliers);
  EXPECT_EQ(message("[1]\n", ""), "f.yaml: expected a map of option: value");
  EXPECT_NE(message("variant: V9\n", "").find("f.yaml:1: variant: unknown variant 'V9'"),
            std::string::npos);
}

}  // namespace
}  // namespace trocar
