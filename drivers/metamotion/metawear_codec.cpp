#include "drivers/metamotion/metawear_codec.h"

#include <algorithm>
#include <cmath>
#include <cstring>
#include <sstream>
#include <stdexcept>

namespace trocar {
namespace {

// ---- protocol constants (see /work/shared/reference/metawear-protocol.md) ----

/// Register 0 read = module info, `[mod, 0x80]`; reads set bit 7
/// (MetaWear-SDK-Cpp src/metawear/core/cpp/register.h READ_REGISTER, metawearboard.cpp).
constexpr uint8_t kReadBit = 0x80;
constexpr uint8_t kInfoRegister = 0x80;

/// Accelerometer registers (MetaWear-SDK-Cpp src/metawear/sensor/cpp/
/// accelerometer_bosch_register.h: AccelerometerBoschRegister, AccelerometerBoschBmi270Register).
constexpr uint8_t kAccPower = 0x01, kAccIntEnable = 0x02, kAccConfig = 0x03, kAccData = 0x04;
constexpr uint8_t kAccPackedBmi160 = 0x1C, kAccPackedBmi270 = 0x05;
/// Gyroscope registers (MetaWear-SDK-Cpp src/metawear/sensor/cpp/gyro_bosch_register.h).
constexpr uint8_t kGyroPower = 0x01, kGyroIntEnable = 0x02, kGyroConfig = 0x03;
constexpr uint8_t kGyroDataBmi160 = 0x05, kGyroDataBmi270 = 0x04;
constexpr uint8_t kGyroPackedBmi160 = 0x07, kGyroPackedBmi270 = 0x05;
/// Magnetometer registers (MetaWear-SDK-Cpp src/metawear/sensor/cpp/
/// magnetometer_bmm150_register.h; PACKED_MAG_DATA 0x09 in the SDK's later revisions).
constexpr uint8_t kMagPower = 0x01, kMagIntEnable = 0x02, kMagRate = 0x03, kMagReps = 0x04;
constexpr uint8_t kMagData = 0x05, kMagPacked = 0x09;
/// Settings connection parameters (MetaWear-SDK-Cpp src/metawear/peripheral/cpp/settings.cpp
/// mbl_mw_settings_set_connection_parameters, CONNECTION_PARAMS register, revision >= 1).
constexpr uint8_t kSettingsConnParams = 0x09, kSettingsConnParamsRev = 1;
/// Tear-down (MetaWear-SDK-Cpp metawearboard.cpp mbl_mw_metawearboard_tear_down:
/// data processor REMOVE_ALL 0x08, event REMOVE_ALL 0x05, logging REMOVE_ALL 0x0A).
constexpr uint8_t kDpRemoveAll = 0x08, kEventRemoveAll = 0x05, kLogRemoveAll = 0x0A;
/// Packed signals need module revision >= 1 (accelerometer_bosch.cpp PACKED_ACC_REVISION,
/// gyro_bosch.cpp PACKED_ROT_REVISION, magnetometer_bmm150.cpp PACKED_MAG_REVISION).
constexpr uint8_t kPackedRev = 1;
/// BMM150 rev >= 2 wants a stop before configuring (magnetometer_bmm150.cpp SUSPEND_REVISION).
constexpr uint8_t kMagSuspendRev = 2;
/// Module implementations (MetaWear-SDK-Cpp src/metawear/core/module.h MBL_MW_MODULE_ACC_TYPE_*,
/// MBL_MW_MODULE_GYRO_TYPE_*).
constexpr uint8_t kAccImplBmi160 = 1, kAccImplBmi270 = 4, kGyroImplBmi160 = 0, kGyroImplBmi270 = 1;

constexpr size_t kSingleSize = 2 + 6, kPackedSize = 2 + 3 * 6;  // header + 1 or 3 × (x,y,z) int16
constexpr double kPi = 3.14159265358979323846;

struct Rate {
  double hz;
  uint8_t code;
};
/// Bosch ODR codes: 12.5 Hz = 5 ... 1600 Hz = 0xC (accelerometer_bosch.h MblMwAccBmi160Odr + 1,
/// the BMI160/BMI270 datasheets' ACC_CONF.acc_odr). Lower codes (0.78125 Hz = 1 ... 6.25 Hz = 4)
/// need under-sampling and are not offered.
constexpr Rate kAccelRates[] = {{12.5, 0x5}, {25, 0x6},  {50, 0x7},  {100, 0x8},
                                {200, 0x9},  {400, 0xA}, {800, 0xB}, {1600, 0xC}};
/// gyro_bosch.h MblMwGyroBoschOdr: 25 Hz = 6 ... 3200 Hz = 0xD.
constexpr Rate kGyroRates[] = {{25, 0x6},  {50, 0x7},  {100, 0x8},  {200, 0x9},
                               {400, 0xA}, {800, 0xB}, {1600, 0xC}, {3200, 0xD}};
/// magnetometer_bmm150.h MblMwMagBmm150Odr: 10 Hz = 0, 2 = 1, 6 = 2, 8 = 3, 15 = 4, 20 = 5, ...
constexpr Rate kMagRates[] = {{2, 1},  {6, 2},  {8, 3},  {10, 0},
                              {15, 4}, {20, 5}, {25, 6}, {30, 7}};

struct AccelRange {
  double g;
  uint8_t bmi160, bmi270;
  double lsb_per_g;
};
/// accelerometer_bosch.cpp FSR_BITMASKS / BMI270_FSR_BITMASKS and FSR_SCALE.
constexpr AccelRange kAccelRanges[] = {
    {2, 0x3, 0x0, 16384}, {4, 0x5, 0x1, 8192}, {8, 0x8, 0x2, 4096}, {16, 0xC, 0x3, 2048}};

struct GyroRange {
  double dps;
  uint8_t code;
  double lsb_per_dps;
};
/// gyro_bosch.h MblMwGyroBoschRange (2000 dps = 0 ... 125 dps = 4), gyro_bosch.cpp FSR_SCALE.
constexpr GyroRange kGyroRanges[] = {
    {125, 4, 262.4}, {250, 3, 131.2}, {500, 2, 65.6}, {1000, 1, 32.8}, {2000, 0, 16.4}};

/// bwp = 2 (normal filter) in bits 4..6 for both chips; BMI270 sets bit 7 (acc_filter_perf) at
/// >= 12.5 Hz (accelerometer_bosch.cpp AccBmi160Config / AccBmi270Config, BMI270_DEFAULT_CONFIG
/// 0xA8; gyro_bosch.cpp GyroBmi160Config gyr_bwp = 2).
constexpr uint8_t kBwpNormal = 2 << 4, kBmi270Perf = 0x80;
/// BMM150 raw int16 is 1/16 µT (magnetometer_bmm150.cpp, FirmwareConverter BOSCH_MAGNETOMETER).
constexpr double kMagLsbPerUt = 16.0;

bool same(double a, double b) { return std::fabs(a - b) <= 1e-9 * std::max(1.0, std::fabs(b)); }

template <class T, size_t N, class F>
const T* find(const T (&table)[N], double v, F field) {
  for (const T& t : table)
    if (same(field(t), v)) return &t;
  return nullptr;
}

/// "accel_hz: 300 is not offered by the BMI160 (12.5, 25, ..., 1600)"
template <class T, size_t N, class F>
[[noreturn]] void refuse(const char* field, double v, const char* chip, const T (&table)[N],
                         F value) {
  std::vector<double> offered;
  for (const T& t : table) offered.push_back(value(t));
  std::sort(offered.begin(), offered.end());
  std::ostringstream s;
  s << field << ": " << v << " is not offered by the " << chip << " (";
  for (size_t i = 0; i < offered.size(); ++i) s << (i ? ", " : "") << offered[i];
  s << ")";
  throw std::invalid_argument(s.str());
}

const char* accelName(AccelChip c) { return c == AccelChip::kBmi270 ? "BMI270" : "BMI160"; }
const char* gyroName(GyroChip c) { return c == GyroChip::kBmi270 ? "BMI270" : "BMI160"; }
uint8_t accelPackedReg(AccelChip c) {
  return c == AccelChip::kBmi270 ? kAccPackedBmi270 : kAccPackedBmi160;
}
uint8_t gyroDataReg(GyroChip c) { return c == GyroChip::kBmi270 ? kGyroDataBmi270 : kGyroDataBmi160; }
uint8_t gyroPackedReg(GyroChip c) {
  return c == GyroChip::kBmi270 ? kGyroPackedBmi270 : kGyroPackedBmi160;
}
uint8_t id(MwModule m) { return static_cast<uint8_t>(m); }

bool knownModule(uint8_t m) {
  switch (static_cast<MwModule>(m)) {
    case MwModule::kSwitch: case MwModule::kLed: case MwModule::kAccel:
    case MwModule::kTemperature: case MwModule::kGpio: case MwModule::kDataProcessor:
    case MwModule::kEvent: case MwModule::kLogging: case MwModule::kTimer: case MwModule::kI2c:
    case MwModule::kMacro: case MwModule::kSettings: case MwModule::kBarometer:
    case MwModule::kGyro: case MwModule::kAmbientLight: case MwModule::kMag:
    case MwModule::kSensorFusion: case MwModule::kDebug:
      return true;
  }
  return false;
}

/// What configure() decided for one sensor.
struct SensorPlan {
  bool on = false, packed = false;
  double lsb = 0;
};

SensorPlan planAccel(const MwBoardModules& m, const MwStreamConfig& c,
                     std::vector<MwPacket>* out) {
  SensorPlan p;
  if (c.accel_hz == 0) return p;
  const AccelChip chip = m.accelChip();
  if (chip == AccelChip::kNone)
    throw std::invalid_argument("accel_hz: the board has no BMI160/BMI270 accelerometer");
  const Rate* r = find(kAccelRates, c.accel_hz, [](const Rate& x) { return x.hz; });
  if (!r) refuse("accel_hz", c.accel_hz, accelName(chip), kAccelRates, [](auto& x) { return x.hz; });
  const AccelRange* g = find(kAccelRanges, c.accel_range_g, [](const AccelRange& x) { return x.g; });
  if (!g)
    refuse("accel_range_g", c.accel_range_g, accelName(chip), kAccelRanges,
           [](auto& x) { return x.g; });
  const bool bmi270 = chip == AccelChip::kBmi270;
  const uint8_t conf = r->code | kBwpNormal | (bmi270 ? kBmi270Perf : 0);
  p = {true, c.accel_hz >= c.packed_from_hz && m.of(MwModule::kAccel).rev >= kPackedRev,
       g->lsb_per_g};
  const uint8_t acc = id(MwModule::kAccel);
  out->push_back(MwPacket::of({acc, kAccConfig, conf, bmi270 ? g->bmi270 : g->bmi160}));
  out->push_back(MwPacket::of({acc, p.packed ? accelPackedReg(chip) : kAccData, 0x01}));
  out->push_back(MwPacket::of({acc, kAccIntEnable, 0x01, 0x00}));
  return p;
}

SensorPlan planGyro(const MwBoardModules& m, const MwStreamConfig& c,
                    std::vector<MwPacket>* out) {
  SensorPlan p;
  if (c.gyro_hz == 0) return p;
  const GyroChip chip = m.gyroChip();
  if (chip == GyroChip::kNone)
    throw std::invalid_argument("gyro_hz: the board has no BMI160/BMI270 gyroscope");
  const Rate* r = find(kGyroRates, c.gyro_hz, [](const Rate& x) { return x.hz; });
  if (!r) refuse("gyro_hz", c.gyro_hz, gyroName(chip), kGyroRates, [](auto& x) { return x.hz; });
  const GyroRange* g = find(kGyroRanges, c.gyro_range_dps, [](const GyroRange& x) { return x.dps; });
  if (!g)
    refuse("gyro_range_dps", c.gyro_range_dps, gyroName(chip), kGyroRanges,
           [](auto& x) { return x.dps; });
  p = {true, c.gyro_hz >= c.packed_from_hz && m.of(MwModule::kGyro).rev >= kPackedRev,
       g->lsb_per_dps};
  const uint8_t gyro = id(MwModule::kGyro);
  out->push_back(MwPacket::of({gyro, kGyroConfig, uint8_t(r->code | kBwpNormal), g->code}));
  out->push_back(MwPacket::of({gyro, p.packed ? gyroPackedReg(chip) : gyroDataReg(chip), 0x01}));
  out->push_back(MwPacket::of({gyro, kGyroIntEnable, 0x01, 0x00}));
  return p;
}

SensorPlan planMag(const MwBoardModules& m, const MwStreamConfig& c, std::vector<MwPacket>* out) {
  SensorPlan p;
  if (c.mag_hz == 0) return p;
  if (!m.hasMag()) throw std::invalid_argument("mag_hz: the board has no BMM150 magnetometer");
  const Rate* r = find(kMagRates, c.mag_hz, [](const Rate& x) { return x.hz; });
  if (!r) refuse("mag_hz", c.mag_hz, "BMM150", kMagRates, [](auto& x) { return x.hz; });
  // Repetitions travel as (xy-1)/2 and z-1 in one byte each (magnetometer_bmm150.cpp
  // mbl_mw_mag_bmm150_configure): xy odd in 1..511, z in 1..256.
  if (c.mag_xy_reps < 1 || c.mag_xy_reps > 511 || c.mag_xy_reps % 2 == 0)
    throw std::invalid_argument("mag_xy_reps: " + std::to_string(c.mag_xy_reps) +
                                " is not offered by the BMM150 (odd, 1 ... 511)");
  if (c.mag_z_reps < 1 || c.mag_z_reps > 256)
    throw std::invalid_argument("mag_z_reps: " + std::to_string(c.mag_z_reps) +
                                " is not offered by the BMM150 (1 ... 256)");
  const MwBoardModules::Info& info = m.of(MwModule::kMag);
  p = {true, c.mag_hz >= c.packed_from_hz && info.rev >= kPackedRev, kMagLsbPerUt};
  const uint8_t mag = id(MwModule::kMag);
  if (info.rev >= kMagSuspendRev) out->push_back(MwPacket::of({mag, kMagPower, 0x00}));
  out->push_back(MwPacket::of(
      {mag, kMagReps, uint8_t((c.mag_xy_reps - 1) / 2), uint8_t(c.mag_z_reps - 1)}));
  out->push_back(MwPacket::of({mag, kMagRate, r->code}));
  out->push_back(MwPacket::of({mag, p.packed ? kMagPacked : kMagData, 0x01}));
  out->push_back(MwPacket::of({mag, kMagIntEnable, 0x01, 0x00}));
  return p;
}

/// Power off, data interrupt off, unsubscribe.
void stopSensor(uint8_t mod, uint8_t sub_reg, std::vector<MwPacket>* out) {
  out->push_back(MwPacket::of({mod, 0x01, 0x00}));
  out->push_back(MwPacket::of({mod, 0x02, 0x00, 0x01}));
  out->push_back(MwPacket::of({mod, sub_reg, 0x00}));
}

int16_t le16(const uint8_t* p) { return static_cast<int16_t>(uint16_t(p[0] | (p[1] << 8))); }

void fill(const uint8_t* d, uint8_t count, double scale, MwSamples::Sensor s, MwSamples* out) {
  if (!out) return;
  out->sensor = s;
  out->count = count;
  for (int i = 0; i < count; ++i)
    for (int a = 0; a < 3; ++a) out->xyz[i][a] = le16(d + 2 + 6 * i + 2 * a) * scale;
}

/// One sensor's wire format as configured, for decode().
struct SensorWire {
  bool chip_known;
  uint8_t data_reg, packed_reg, last_control_reg;
  bool streaming;
  double scale;
  MwSamples::Sensor sensor;
};

MwDecoded decodeSensor(const SensorWire& w, const uint8_t* d, size_t n, MwSamples* out) {
  if (!w.chip_known) return MwDecoded::kOther;  // cannot tell registers apart yet
  const uint8_t reg = d[1];
  if (reg == w.data_reg || reg == w.packed_reg) {
    const bool packed = reg == w.packed_reg;
    if (n != (packed ? kPackedSize : kSingleSize)) return MwDecoded::kMalformed;
    if (!w.streaming) return MwDecoded::kOther;  // stale stream, or before configure()
    fill(d, packed ? 3 : 1, w.scale, w.sensor, out);
    return MwDecoded::kSamples;
  }
  const uint8_t plain = reg & ~kReadBit;
  if (plain >= 1 && plain <= w.last_control_reg) return MwDecoded::kOther;  // e.g. a config read
  return MwDecoded::kUnknown;
}

}  // namespace

// ---- MwPacket, MwBoardModules ----

MwPacket MwPacket::of(std::initializer_list<uint8_t> bytes) {
  MwPacket p;
  if (bytes.size() > p.data.size()) throw std::invalid_argument("MwPacket: more than 20 bytes");
  std::copy(bytes.begin(), bytes.end(), p.data.begin());
  p.size = static_cast<uint8_t>(bytes.size());
  return p;
}

bool MwPacket::operator==(const MwPacket& o) const {
  return size == o.size && std::equal(data.begin(), data.begin() + size, o.data.begin());
}

bool MwBoardModules::known(MwModule m) const { return replied[id(m)]; }

AccelChip MwBoardModules::accelChip() const {
  const Info& i = of(MwModule::kAccel);
  if (!i.present) return AccelChip::kNone;
  if (i.impl == kAccImplBmi160) return AccelChip::kBmi160;
  if (i.impl == kAccImplBmi270) return AccelChip::kBmi270;
  return AccelChip::kNone;
}

GyroChip MwBoardModules::gyroChip() const {
  const Info& i = of(MwModule::kGyro);
  if (!i.present) return GyroChip::kNone;
  if (i.impl == kGyroImplBmi160) return GyroChip::kBmi160;
  if (i.impl == kGyroImplBmi270) return GyroChip::kBmi270;
  return GyroChip::kNone;
}

bool MwBoardModules::hasMag() const { return of(MwModule::kMag).present; }

// ---- commands ----

namespace {
constexpr MwModule kDiscovered[] = {MwModule::kAccel,         MwModule::kGyro,  MwModule::kMag,
                                    MwModule::kSettings,      MwModule::kDataProcessor,
                                    MwModule::kEvent,         MwModule::kLogging};
}  // namespace

std::vector<MwPacket> MetaWearCodec::discovery() {
  std::vector<MwPacket> out;
  for (MwModule m : kDiscovered) out.push_back(MwPacket::of({id(m), kInfoRegister}));
  return out;
}

bool MetaWearCodec::discovered() const {
  return std::all_of(std::begin(kDiscovered), std::end(kDiscovered),
                     [this](MwModule m) { return modules_.known(m); });
}

std::vector<MwPacket> MetaWearCodec::teardown() const {
  std::vector<MwPacket> out;
  if (modules_.of(MwModule::kDataProcessor).present)
    out.push_back(MwPacket::of({id(MwModule::kDataProcessor), kDpRemoveAll}));
  if (modules_.of(MwModule::kEvent).present)
    out.push_back(MwPacket::of({id(MwModule::kEvent), kEventRemoveAll}));
  if (modules_.of(MwModule::kLogging).present)
    out.push_back(MwPacket::of({id(MwModule::kLogging), kLogRemoveAll}));
  // An earlier connection may have left either register subscribed: clear both.
  if (const AccelChip a = modules_.accelChip(); a != AccelChip::kNone) {
    stopSensor(id(MwModule::kAccel), kAccData, &out);
    out.push_back(MwPacket::of({id(MwModule::kAccel), accelPackedReg(a), 0x00}));
  }
  if (const GyroChip g = modules_.gyroChip(); g != GyroChip::kNone) {
    stopSensor(id(MwModule::kGyro), gyroDataReg(g), &out);
    out.push_back(MwPacket::of({id(MwModule::kGyro), gyroPackedReg(g), 0x00}));
  }
  if (modules_.hasMag()) {
    stopSensor(id(MwModule::kMag), kMagData, &out);
    out.push_back(MwPacket::of({id(MwModule::kMag), kMagPacked, 0x00}));
  }
  return out;
}

std::vector<MwPacket> MetaWearCodec::connectionParameters(double interval_ms) const {
  const MwBoardModules::Info& s = modules_.of(MwModule::kSettings);
  if (!s.present || s.rev < kSettingsConnParamsRev) return {};
  // 1.25 ms units, 7.5 ms ... 4 s (Bluetooth Core Specification, connInterval); supervision
  // timeout 6000 ms in 10 ms units (settings.cpp).
  const long units = std::clamp(std::lround(interval_ms / 1.25), 6L, 3200L);
  const uint8_t lo = uint8_t(units & 0xFF), hi = uint8_t(units >> 8);
  constexpr uint16_t kTimeout = 6000 / 10;
  return {MwPacket::of({id(MwModule::kSettings), kSettingsConnParams, lo, hi, lo, hi, 0x00, 0x00,
                        uint8_t(kTimeout & 0xFF), uint8_t(kTimeout >> 8)})};
}

std::vector<MwPacket> MetaWearCodec::configure(const MwStreamConfig& c) {
  if (!discovered())
    throw std::invalid_argument("configure: module discovery is not complete");
  std::vector<MwPacket> out;
  // Plan everything before changing state: a refused field leaves the codec as it was.
  const SensorPlan a = planAccel(modules_, c, &out);
  const SensorPlan g = planGyro(modules_, c, &out);
  const SensorPlan m = planMag(modules_, c, &out);
  config_ = c;
  configured_ = true;
  accel_packed_ = a.packed;
  gyro_packed_ = g.packed;
  mag_packed_ = m.packed;
  if (a.on) accel_lsb_per_g_ = a.lsb;
  if (g.on) gyro_lsb_per_dps_ = g.lsb;
  return out;
}

std::vector<MwPacket> MetaWearCodec::start() const {
  std::vector<MwPacket> out;
  if (!configured_) return out;
  if (config_.accel_hz > 0) out.push_back(MwPacket::of({id(MwModule::kAccel), kAccPower, 0x01}));
  if (config_.gyro_hz > 0) out.push_back(MwPacket::of({id(MwModule::kGyro), kGyroPower, 0x01}));
  if (config_.mag_hz > 0) out.push_back(MwPacket::of({id(MwModule::kMag), kMagPower, 0x01}));
  return out;
}

std::vector<MwPacket> MetaWearCodec::stop() const {
  std::vector<MwPacket> out;
  if (!configured_) return out;
  if (config_.accel_hz > 0)
    stopSensor(id(MwModule::kAccel), accel_packed_ ? accelPackedReg(modules_.accelChip()) : kAccData,
               &out);
  if (config_.gyro_hz > 0) {
    const GyroChip g = modules_.gyroChip();
    stopSensor(id(MwModule::kGyro), gyro_packed_ ? gyroPackedReg(g) : gyroDataReg(g), &out);
  }
  if (config_.mag_hz > 0) stopSensor(id(MwModule::kMag), mag_packed_ ? kMagPacked : kMagData, &out);
  return out;
}

// ---- notifications ----

MwDecoded MetaWearCodec::decode(const uint8_t* data, size_t size, MwSamples* out) {
  MwDecoded r = MwDecoded::kMalformed;
  if (data && size >= 2 && size <= MwPacket{}.data.size()) {
    const uint8_t mod = data[0];
    if (!knownModule(mod)) {
      r = MwDecoded::kUnknown;
    } else if (data[1] == kInfoRegister) {
      // `[mod, 0x80]` alone: absent; `[mod, 0x80, impl, rev, extra...]`: present.
      if (size == 3) {
        r = MwDecoded::kMalformed;
      } else {
        modules_.replied[mod] = true;
        modules_.module[mod] = {size > 2, size > 2 ? data[2] : uint8_t(0),
                                size > 2 ? data[3] : uint8_t(0)};
        r = MwDecoded::kDiscovery;
      }
    } else {
      const double g = kStandardGravity, rad = kPi / 180.0;
      const AccelChip ac = modules_.accelChip();
      const GyroChip gc = modules_.gyroChip();
      switch (static_cast<MwModule>(mod)) {
        case MwModule::kAccel:
          r = decodeSensor({ac != AccelChip::kNone, kAccData, accelPackedReg(ac), kAccConfig,
                            configured_ && config_.accel_hz > 0, g / accel_lsb_per_g_,
                            MwSamples::Sensor::kAccel},
                           data, size, out);
          break;
        case MwModule::kGyro:
          r = decodeSensor({gc != GyroChip::kNone, gyroDataReg(gc), gyroPackedReg(gc), kGyroConfig,
                            configured_ && config_.gyro_hz > 0, rad / gyro_lsb_per_dps_,
                            MwSamples::Sensor::kGyro},
                           data, size, out);
          break;
        case MwModule::kMag:
          r = decodeSensor({modules_.hasMag(), kMagData, kMagPacked, kMagReps,
                            configured_ && config_.mag_hz > 0, 1.0 / kMagLsbPerUt,
                            MwSamples::Sensor::kMag},
                           data, size, out);
          break;
        default:
          r = MwDecoded::kOther;  // a module trocar has no use for (e.g. the tick read)
      }
    }
  }
  switch (r) {
    case MwDecoded::kSamples: ++counters_.samples; break;
    case MwDecoded::kDiscovery: ++counters_.discovery; break;
    case MwDecoded::kOther: ++counters_.other; break;
    case MwDecoded::kUnknown: ++counters_.unknown; break;
    case MwDecoded::kMalformed: ++counters_.malformed; break;
  }
  return r;
}

std::string metaMotionModelName(const std::string& model_number) {
  // MetaWear-SDK-Cpp metawearboard.cpp mbl_mw_metawearboard_get_model: "5" MetaMotion R / RL
  // (told apart by their modules), "8" MetaMotion S.
  if (model_number == "5") return "MetaMotion R/RL";
  if (model_number == "8") return "MetaMotion S";
  return "model " + model_number;
}

}  // namespace trocar
