#pragma once
// The MetaWear protocol as trocar uses it, with no I/O: the commands that discover a board's
// modules, clear what an earlier connection left, set the connection interval, configure and
// start the accelerometer, gyroscope and magnetometer (packed at 200 Hz and more), and the
// decoding of what the board sends back into samples in SI units. Every constant names its
// source (MbientLab's MetaWear-SDK-Cpp, see ../shared/reference/metawear-protocol.md).
// Unknown or malformed packets are counted and dropped, never trusted.
#include <array>
#include <cstddef>
#include <cstdint>
#include <string>
#include <vector>

namespace trocar {

/// Module ids (MetaWear-SDK-Cpp src/metawear/core/module.h).
enum class MwModule : uint8_t {
  kSwitch = 0x01, kLed = 0x02, kAccel = 0x03, kTemperature = 0x04, kGpio = 0x05,
  kDataProcessor = 0x09, kEvent = 0x0A, kLogging = 0x0B, kTimer = 0x0C, kI2c = 0x0D,
  kMacro = 0x0F, kSettings = 0x11, kBarometer = 0x12, kGyro = 0x13, kAmbientLight = 0x14,
  kMag = 0x15, kSensorFusion = 0x19, kDebug = 0xFE,
};

enum class AccelChip : uint8_t { kNone, kBmi160, kBmi270 };  ///< accelerometer impl 1 / 4
enum class GyroChip : uint8_t { kNone, kBmi160, kBmi270 };   ///< gyroscope impl 0 / 1

/// One command or notification, [module, register, (index), payload...].
struct MwPacket {
  uint8_t size = 0;
  std::array<uint8_t, 20> data{};
  static MwPacket of(std::initializer_list<uint8_t> bytes);
  bool operator==(const MwPacket& o) const;
};

/// What the board streams, as configured. 0 Hz: that sensor off. Rates and ranges must be ones
/// the chip offers (the codec refuses others, naming the field and the values it takes).
struct MwStreamConfig {
  double accel_hz = 200.0;         ///< BMI160/BMI270: 12.5 ... 1600 Hz (powers of two × 12.5)
  double accel_range_g = 8.0;      ///< 2, 4, 8, 16
  double gyro_hz = 200.0;          ///< 25 ... 3200 Hz
  double gyro_range_dps = 1000.0;  ///< 125, 250, 500, 1000, 2000
  double mag_hz = 25.0;            ///< BMM150: 2, 6, 8, 10, 15, 20, 25, 30 Hz
  /// BMM150 repetitions (x/y, z); default "regular" preset 9 / 15
  /// (MetaWear-SDK-Cpp magnetometer_bmm150.cpp mbl_mw_mag_bmm150_set_preset).
  int mag_xy_reps = 9, mag_z_reps = 15;
  /// Packed notifications (3 samples each) from this rate up: above ~100 Hz single samples
  /// exceed what a BLE link delivers (~100 notifications/s).
  double packed_from_hz = 200.0;
};

/// The modules the board reported in discovery (impl, revision), and what follows from them.
struct MwBoardModules {
  struct Info {
    bool present = false;
    uint8_t impl = 0, rev = 0;
  };
  std::array<Info, 256> module{};   ///< by module id
  std::array<bool, 256> replied{};  ///< by module id: a discovery reply arrived
  bool known(MwModule m) const;      ///< a discovery reply for m arrived (present or absent)
  const Info& of(MwModule m) const { return module[static_cast<uint8_t>(m)]; }
  AccelChip accelChip() const;  ///< kNone while absent, not yet known or another chip
  GyroChip gyroChip() const;
  bool hasMag() const;
};

/// One decoded notification's samples: 1, or 3 for a packed one, oldest first.
struct MwSamples {
  enum class Sensor : uint8_t { kAccel, kGyro, kMag };
  Sensor sensor = Sensor::kAccel;
  uint8_t count = 0;
  std::array<std::array<double, 3>, 3> xyz{};  ///< m/s² (specific force), rad/s, µT
};

/// What a notification was.
enum class MwDecoded : uint8_t {
  kSamples,    ///< MwSamples filled
  kDiscovery,  ///< a module discovery reply, recorded in modules()
  kOther,      ///< a known reply trocar has no use for (counted, e.g. a read of the tick)
  kUnknown,    ///< an unknown module or register (counted, dropped)
  kMalformed,  ///< a known register with the wrong length or an impossible value (dropped)
};

struct MwCodecCounters {
  uint64_t samples = 0, discovery = 0, other = 0, unknown = 0, malformed = 0;
};

/// Standard gravity, for the accelerometer's g -> m/s² (the chips measure in g).
constexpr double kStandardGravity = 9.80665;

class MetaWearCodec {
 public:
  // ---- commands (host -> board) ----
  /// `[module, 0x80]` for every module trocar needs (accelerometer, gyroscope, magnetometer,
  /// settings, data processor, event, logging).
  static std::vector<MwPacket> discovery();
  /// Clears what an earlier connection may have left running: data processors, events,
  /// loggers (the SDK's tear-down), and stops and unsubscribes all three sensors.
  std::vector<MwPacket> teardown() const;
  /// Settings register 0x09: min = max = interval_ms (1.25 ms units), latency 0, supervision
  /// timeout 6000 ms. Empty when the board's settings module is older than revision 1.
  std::vector<MwPacket> connectionParameters(double interval_ms) const;
  /// Configure, subscribe and enable the data interrupt of each sensor that is on, packed where
  /// the rate reaches packed_from_hz and the module's revision offers it. Needs discovery
  /// first. Throws std::invalid_argument naming the field ("accel_hz: 300 is not offered by the
  /// BMI160 (12.5, 25, ... 1600)"), or a sensor the board lacks.
  std::vector<MwPacket> configure(const MwStreamConfig& c);
  /// Power the configured sensors on (the last step) / off and unsubscribe.
  std::vector<MwPacket> start() const;
  std::vector<MwPacket> stop() const;

  // ---- notifications (board -> host) ----
  /// Decodes one notification. Samples are scaled by the configured ranges (configure() first;
  /// before it, sample packets are kOther).
  MwDecoded decode(const uint8_t* data, size_t size, MwSamples* out);

  const MwBoardModules& modules() const { return modules_; }
  const MwCodecCounters& counters() const { return counters_; }
  /// Discovery complete: every module of discovery() has replied.
  bool discovered() const;
  /// The configuration in force (after configure()), with the packing chosen.
  const MwStreamConfig& config() const { return config_; }
  bool accelPacked() const { return accel_packed_; }
  bool gyroPacked() const { return gyro_packed_; }
  bool magPacked() const { return mag_packed_; }
  /// LSB per unit of the ranges in force (LSB per g, per °/s; 16 per µT).
  double accelLsbPerG() const { return accel_lsb_per_g_; }
  double gyroLsbPerDps() const { return gyro_lsb_per_dps_; }

 private:
  MwBoardModules modules_;
  MwCodecCounters counters_;
  MwStreamConfig config_;
  bool configured_ = false;
  bool accel_packed_ = false, gyro_packed_ = false, mag_packed_ = false;
  double accel_lsb_per_g_ = 4096.0, gyro_lsb_per_dps_ = 32.8;
};

/// The Device Information service's model number ("5": MetaMotion R/RL, "8": MetaMotion S;
/// MetaWear-SDK-Cpp metawearboard.cpp) as a name; "model <n>" when unknown.
std::string metaMotionModelName(const std::string& model_number);

}  // namespace trocar
