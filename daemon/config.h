#pragma once
// trocard's configuration: one YAML file (config/trocard.yaml documents every key with its
// default). Validation is strict: an unknown key, a wrong type or an out-of-range value is a
// ConfigError naming the file, line and key path; trocard then exits with 78 (EX_CONFIG) and
// starts nothing.
#include <cstdint>
#include <stdexcept>
#include <string>
#include <vector>

#include "core/odometry/odometry.h"
#include "core/publish/pose_shm.h"
#include "drivers/metamotion/metawear_codec.h"
#include "drivers/v4l2/stereo_capture.h"

namespace trocar {

/// "FILE:LINE: KEY.PATH: what is wrong" (one line).
class ConfigError : public std::runtime_error {
 public:
  using std::runtime_error::runtime_error;
};

enum class SourceKind { kSimulator, kReplay, kLive };
enum class RingOverflow { kDropOldest, kDropNewest };

struct SimulatorSourceConfig {
  std::string scenario = "sweep";   ///< built-in name or a scenario YAML file
  int width = 1920, height = 1080;  ///< "resolution: 1920x1080"
  uint64_t seed = 1;
  /// Pre-rendered, held in memory (at most 8 GiB or half the RAM), played back and forth.
  double clip_seconds = 4.0;
  std::vector<std::string> overrides;  ///< scenario overrides, as `trocar simulate --set`
};

struct ReplaySourceConfig {
  std::string path;      ///< a sequence in our EuRoC layout (required for kind: replay)
  bool realtime = true;  ///< pace at the recorded rate (false: as fast as the odometry runs)
  bool loop = false;
};

/// The laparoscope's video through V4L2 (drivers/v4l2).
struct LiveCameraConfig {
  StereoCaptureConfig capture;    ///< layout, devices, format, size, rate, buffers, pairing
  int timeout_ms = 500;           ///< no stereo pair this long: the stream has stalled
  int reopen_interval_ms = 1000;  ///< back-off between attempts to (re)open the devices
};

/// Devices named "emulator:..." are served by the in-process V4L2 emulator, which films
/// source.simulator's world (or a recorded sequence): the whole live path without hardware.
struct LiveEmulatorConfig {
  std::string sequence;          ///< a recorded sequence to serve once; "": the simulator's world
  double stamp_jitter_us = 100;  ///< ± on each buffer stamp
  double right_offset_us = 300;  ///< the right grabber's stamps against the left's
  double exposure_ms = 8;        ///< the stamp is the end of the frame, the scene its middle
  /// The emulated boards' BLE delivery: connection interval, its jitter, stalls of 50-100 ms.
  double board_interval_ms = 7.5;
  double board_jitter_us = 1000;
  double board_stalls_per_min = 0;
};

/// One MetaMotion board (drivers/metamotion), the calibration's IMU of the same index.
struct LiveImuConfig {
  enum class Transport : uint8_t { kBle, kUsb, kEmulator };
  Transport transport = Transport::kBle;
  /// BLE: the board's MAC, or a name to scan for; USB: its serial (the MAC without colons) or
  /// a tty path; emulator: a name (the emulated rig's board of this index).
  std::string address;
  std::string name;     ///< for the log, STATUS= and the summary; "": imu<index>
  std::string adapter;  ///< BLE: "hci0"; "": the first adapter
  int scan_timeout_ms = 10'000;
  MwStreamConfig stream;
};
const char* toString(LiveImuConfig::Transport t);

struct LiveSourceConfig {
  std::string calibration;  ///< trocar-calibration-1 or Kalibr camchain; "": the emulator's
  LiveCameraConfig camera;
  LiveEmulatorConfig emulator;
  /// MetaMotion boards; empty: vision only (V2).
  std::vector<LiveImuConfig> imus;
  /// Every camera device is "emulator:...".
  bool emulated() const;
};

struct SourceConfig {
  SourceKind kind = SourceKind::kSimulator;
  SimulatorSourceConfig simulator;
  ReplaySourceConfig replay;
  LiveSourceConfig live;
};

struct ShmPublishConfig {
  bool enabled = true;
  std::string name = TROCAR_POSE_SHM_DEFAULT_NAME;  ///< in the unit's RuntimeDirectory=
  uint32_t slots = 256;  ///< power of two
  uint32_t mode = 0640;  ///< octal in YAML ("0640")
  std::string group;     ///< a name or a gid 0..4294967294; empty: the daemon's group
};

struct UdpPublishConfig {
  bool enabled = false;
  /// "host:port", unicast or multicast IPv4; at most 16 (a sendto each per pose).
  std::vector<std::string> destinations;
  int multicast_ttl = 1;  ///< 0..255
  bool multicast_loopback = true;
  std::string multicast_interface;  ///< IPv4 address of the interface, empty: default
};

struct IgtlPublishConfig {
  bool enabled = true;
  std::string bind = "127.0.0.1";
  uint16_t port = 18944;
  std::vector<std::string> allowlist = {"127.0.0.0/8"};  ///< IPv4 addresses or CIDR blocks
  int max_clients = 4;                                   ///< 1..64
  uint32_t client_buffer_kb = 64;                        ///< per client; full: client dropped
  int idle_timeout_s = 10;  ///< 0..3600; a client stalled or silent this long is dropped; 0: never
};

struct PublishConfig {
  std::string device_name = "CameraToTrocar";  ///< OpenIGTLink device name of T_w_c
  ShmPublishConfig shm;
  UdpPublishConfig udp;
  IgtlPublishConfig igtl;
};

struct ThreadConfig {
  int odometry_priority = 50;  ///< SCHED_FIFO 1..99; 0: normal scheduling
  int odometry_cpu = -1;       ///< CPU to pin the odometry thread to; -1: no affinity
  /// A second real-time thread tracks the right eye while the odometry tracks the left
  /// (Odometry::useHelper), at odometry_priority; false: both eyes on the odometry thread.
  bool eye_helper = true;
  int eye_helper_cpu = -1;  ///< CPU to pin it to (apart from odometry_cpu); -1: no affinity
  bool mlockall = true;
  int background_nice = 10;  ///< keyframe consumer, publisher service, recording: 0..19
};

struct RingConfig {
  uint32_t frames = 4;  ///< frame pool slots and ready-ring capacity (power of two, >= 2)
  RingOverflow frames_overflow = RingOverflow::kDropOldest;
  uint32_t imu = 1024;  ///< power of two
  uint32_t keyframes = 16;
};

struct RunConfig {
  double seconds = 0;      ///< stop after this long (0: until SIGTERM/SIGINT)
  bool summary = true;     ///< at exit: rates, drops, latency, accuracy vs ground truth if known
  std::string trajectory;  ///< TUM file written at exit (empty: none)
};

struct DaemonConfig {
  std::string path;  ///< the file this came from ("" for built-in defaults)
  SourceConfig source;
  Variant variant = Variant::kV4;
  OdometryOptions odometry;  ///< "odometry:" map, same keys as `trocar replay --config`
  double max_imu_extrapolation_ms = 5.0;  ///< live sources: how far the gyro may be extrapolated
  PublishConfig publish;
  ThreadConfig threads;
  RingConfig rings;
  RunConfig run;
  std::string log_level = "info";  ///< trace debug info warn error
};

/// Parses and validates a trocard YAML file (a regular file of one YAML document); throws
/// ConfigError with "FILE:LINE: KEY: ..." messages (values shown shortened to 80 bytes), also
/// when the file cannot be read (a missing file is a configuration error: 78).
/// Relative paths in it (scenario file, replay sequence) are taken from the file's directory
/// and stored resolved. A built-in or file scenario and its overrides are loaded once to check
/// them; a replay sequence must be an existing directory; a shm group must exist.
DaemonConfig loadDaemonConfig(const std::string& path);
/// What SIGHUP may change without a restart: publisher destinations and allowlist, log level.
/// Returns the keys that differ but need a restart (reported, not applied).
std::vector<std::string> reloadableDiff(const DaemonConfig& running, const DaemonConfig& fresh);

}  // namespace trocar
