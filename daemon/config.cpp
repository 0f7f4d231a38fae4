#include "daemon/config.h"

#include <arpa/inet.h>
#include <fcntl.h>
#include <grp.h>
#include <sys/stat.h>
#include <unistd.h>
#include <yaml-cpp/yaml.h>

#include <algorithm>
#include <cerrno>
#include <charconv>
#include <climits>
#include <cmath>
#include <cstdint>
#include <cstdio>
#include <cstring>
#include <filesystem>
#include <functional>
#include <optional>
#include <set>
#include <tuple>
#include <utility>

#include "core/io/calibration.h"
#include "core/odometry/odometry_options_yaml.h"
#include "core/publish/pose_shm.h"
#include "core/sim/scenario.h"
#include "core/util/error.h"
#include "core/util/yaml_file.h"

namespace trocar {
namespace {

std::string join(const std::string& prefix, const std::string& key) {
  return prefix.empty() ? key : prefix + "." + key;
}

std::string echo(const std::string& s) { return echoValue(s); }

// "'value'", shortened.
std::string q(const std::string& s) { return "'" + echo(s) + "'"; }

bool isPowerOfTwo(int64_t v) { return v > 0 && (v & (v - 1)) == 0; }

bool isIpv4(const std::string& s) {
  in_addr a{};
  return inet_pton(AF_INET, s.c_str(), &a) == 1;
}

// RFC 1123 host name: letters, digits, '-' and '.'; all-digit-and-dot names must be addresses.
bool isHostName(const std::string& s) {
  if (s.empty() || s.size() > 253) return false;
  if (s.find_first_not_of("0123456789.") == std::string::npos) return false;
  return s.find_first_not_of("abcdefghijklmnopqrstuvwxyzABCDEFGHIJKLMNOPQRSTUVWXYZ0123456789-.") ==
             std::string::npos &&
         s.front() != '-' && s.front() != '.';
}

// One key of the document: its dotted path and its key and value nodes. Every error names the
// file, the line of the offending node and the path.
class Field {
 public:
  Field(const std::string& file, std::string path, YAML::Node key, YAML::Node value)
      : file_(file), path_(std::move(path)), key_(std::move(key)), value_(std::move(value)) {}

  const std::string& path() const { return path_; }
  const YAML::Node& node() const { return value_; }
  bool isNull() const { return value_.IsNull(); }

  /// The value's line if it is a scalar (it may sit below its key), else the key's.
  int line() const {
    if (value_.IsScalar() && value_.Mark().line >= 0) return value_.Mark().line + 1;
    if (key_.IsDefined() && key_.Mark().line >= 0) return key_.Mark().line + 1;
    return value_.Mark().line >= 0 ? value_.Mark().line + 1 : 0;
  }

  [[noreturn]] void fail(const std::string& message) const {
    throw ConfigError(where(file_, line(), echo(path_)) + ": " + message);
  }

  /// The map's keys, each handed to `handle`, which returns false for a key it does not know.
  /// A null value (a section with every key commented out) is an empty map.
  void forEachKey(const std::function<bool(const Field&)>& handle) const {
    if (isNull()) return;
    if (!value_.IsMap()) fail("expected a map of key: value");
    std::set<std::string> seen;
    for (const auto& kv : value_) {
      if (!kv.first.IsScalar()) {
        Field(file_, path_, kv.first, kv.first).fail("expected a plain key");
      }
      const std::string key = kv.first.Scalar();
      const Field child(file_, join(path_, key), kv.first, kv.second);
      if (!seen.insert(key).second)
        Field(file_, child.path(), kv.first, kv.first).fail("duplicate key");
      if (!handle(child)) Field(file_, child.path(), kv.first, kv.first).fail("unknown key");
    }
  }

  /// A sequence of maps (null: empty): handle(item, i) for each; errors name "path[i]".
  void forEachItem(const std::function<void(const Field& item, size_t i)>& handle) const {
    if (isNull()) return;
    if (!value_.IsSequence()) fail("expected a list");
    for (size_t i = 0; i < value_.size(); ++i)
      handle(Field(file_, path_ + "[" + std::to_string(i) + "]", YAML::Node(), value_[i]), i);
  }

  /// A sequence of scalars (null: empty); items' errors name "path[i]" and the item's line.
  std::vector<std::string> asStringList(
      const std::function<void(const Field& item, const std::string& value)>& check) const {
    std::vector<std::string> out;
    if (isNull()) return out;
    if (!value_.IsSequence()) fail("expected a list");
    for (size_t i = 0; i < value_.size(); ++i) {
      const Field item(file_, path_ + "[" + std::to_string(i) + "]", YAML::Node(), value_[i]);
      const std::string v = item.asString();
      check(item, v);
      out.push_back(v);
    }
    return out;
  }

  /// Any scalar, quoted or not; null is "" only where `empty_ok`.
  std::string asString(bool empty_ok = false) const {
    if (isNull() && empty_ok) return {};
    if (!value_.IsScalar()) fail("expected a string");
    const std::string s = value_.Scalar();
    if (s.empty() && !empty_ok) fail("must not be empty");
    // Names reach C APIs (shm_open, open, getgrnam) that would stop at the NUL.
    if (s.find('\0') != std::string::npos) fail("contains a NUL byte: " + q(s));
    return s;
  }

  bool asBool() const {
    bool b = false;
    if (!plainScalar("bool") || !YAML::convert<bool>::decode(value_, b))
      fail("expected true or false, got " + shown());
    return b;
  }

  /// A decimal integer in [lo, hi] (no hex, no octal: "0640" would silently be 416).
  int64_t asInt(int64_t lo, int64_t hi) const {
    int64_t v = 0;
    const std::string& s = plainScalar("int") ? value_.Scalar() : std::string();
    const auto [end, ec] = std::from_chars(s.data(), s.data() + s.size(), v);
    if (s.empty() || ec == std::errc::invalid_argument || end != s.data() + s.size())
      fail("expected an integer, got " + shown());
    if (ec == std::errc::result_out_of_range || v < lo || v > hi)
      fail("out of range: " + echo(s) + " (expected " + std::to_string(lo) + ".." +
           std::to_string(hi) + ")");
    return v;
  }

  int64_t asPowerOfTwo(int64_t lo, int64_t hi) const {
    const int64_t v = asInt(lo, hi);
    if (!isPowerOfTwo(v)) fail("must be a power of two, got " + std::to_string(v));
    return v;
  }

  double asDouble(double lo, double hi) const {
    double v = 0;
    if (!(plainScalar("float") || plainScalar("int")) ||
        !YAML::convert<double>::decode(value_, v) || !std::isfinite(v))
      fail("expected a number, got " + shown());
    if (v < lo || v > hi)
      fail("out of range: " + echo(value_.Scalar()) + " (expected " + YAML::Node(lo).Scalar() +
           ".." + YAML::Node(hi).Scalar() + ")");
    return v;
  }

 private:
  // Numbers and booleans must be plain (or carry their own core-schema tag): a quoted "42" or
  // a `!!str 42` is a string, so a typo shows.
  bool plainScalar(const char* type) const {
    return value_.IsScalar() &&
           (value_.Tag() == "?" || value_.Tag() == std::string("tag:yaml.org,2002:") + type);
  }
  std::string shown() const {
    if (isNull()) return "nothing";
    if (value_.IsMap()) return "a map";
    if (value_.IsSequence()) return "a list";
    return (value_.Tag() == "?" ? "" : "the string ") + q(value_.Scalar());
  }

  const std::string& file_;
  std::string path_;
  YAML::Node key_, value_;
};

uint16_t parsePort(const Field& f, const std::string& text, int lo) {
  int64_t v = -1;
  const auto [end, ec] = std::from_chars(text.data(), text.data() + text.size(), v);
  if (text.empty() || ec != std::errc() || end != text.data() + text.size() || v < lo || v > 65535)
    f.fail("bad port " + q(text) + " (expected " + std::to_string(lo) + "..65535)");
  return static_cast<uint16_t>(v);
}

void checkDestination(const Field& f, const std::string& d) {
  const size_t colon = d.rfind(':');
  if (colon == std::string::npos) f.fail("expected host:port, got " + q(d));
  const std::string host = d.substr(0, colon);
  if (!isIpv4(host) && !isHostName(host))
    f.fail(q(host) + " is not an IPv4 address or a host name (expected host:port)");
  parsePort(f, d.substr(colon + 1), 1);
}

void checkCidr(const Field& f, const std::string& e) {
  const size_t slash = e.find('/');
  if (!isIpv4(e.substr(0, slash)))
    f.fail(q(e) + " is not an IPv4 address or CIDR block (e.g. 10.0.0.0/8)");
  if (slash == std::string::npos) return;
  const std::string bits = e.substr(slash + 1);
  int v = -1;
  const auto [end, ec] = std::from_chars(bits.data(), bits.data() + bits.size(), v);
  if (bits.empty() || ec != std::errc() || end != bits.data() + bits.size() || v < 0 || v > 32)
    f.fail(q(e) + ": prefix length must be 0..32");
}

// Relative input paths are taken from the configuration file's directory, so a file works
// wherever the daemon is started from.
std::string besideConfig(const std::string& config_path, const std::string& p) {
  const std::filesystem::path path(p);
  if (path.is_absolute()) return p;
  return (std::filesystem::path(config_path).parent_path() / path).lexically_normal().string();
}

bool isBuiltinScenario(const std::string& name) {
  for (const std::string& n : builtinScenarioNames())
    if (n == name) return true;
  return false;
}

// The key after the section's path ("publish.igtl.port" in "publish.igtl" -> "port").
std::string leaf(const Field& section, const Field& f) {
  return section.path().empty() ? f.path() : f.path().substr(section.path().size() + 1);
}

// "WxH", both even, 64x64..7680x4320.
void parseResolution(const Field& f, int* width, int* height) {
  const std::string r = f.asString();
  const size_t x = r.find('x');
  const auto number = [](const std::string& t, int* v) {
    const auto [end, ec] = std::from_chars(t.data(), t.data() + t.size(), *v);
    return !t.empty() && ec == std::errc() && end == t.data() + t.size();
  };
  int w = 0, h = 0;
  if (x == std::string::npos || !number(r.substr(0, x), &w) || !number(r.substr(x + 1), &h))
    f.fail("expected WxH, e.g. 1920x1080, got " + q(r));
  if (w < 64 || h < 64 || w > 7680 || h > 4320 || w % 2 != 0 || h % 2 != 0)
    f.fail("resolution " + r + ": width and height must be even, 64x64..7680x4320");
  *width = w;
  *height = h;
}

// The scenario's error, blamed on the key that caused it: an override's message starts with
// "--set KEY=VALUE" (core/sim/scenario.h); anything else is the scenario's own.
const Field& scenarioBlame(const InputError& e, const Field& section,
                           const std::optional<Field>& scenario_at,
                           const std::optional<Field>& overrides_at) {
  const bool from_override = std::string(e.what()).rfind("--set ", 0) == 0;
  if (from_override && overrides_at) return *overrides_at;
  if (scenario_at) return *scenario_at;
  return overrides_at ? *overrides_at : section;
}

// A path: at most PATH_MAX bytes (a longer one cannot be opened, and would be echoed whole by
// the messages of the code that tries).
std::string asPath(const Field& f, bool empty_ok) {
  std::string p = f.asString(empty_ok);
  if (p.size() >= PATH_MAX)
    f.fail("path longer than " + std::to_string(PATH_MAX - 1) + " bytes: " + q(p));
  return p;
}

void readSimulator(const Field& section, const std::string& file, SimulatorSourceConfig* s,
                   double* rate_hz) {
  std::optional<Field> scenario_at, overrides_at;
  section.forEachKey([&](const Field& f) {
    const std::string k = leaf(section, f);
    if (k == "scenario") {
      s->scenario = asPath(f, /*empty_ok=*/false);
      scenario_at.emplace(f);
    } else if (k == "resolution") {
      parseResolution(f, &s->width, &s->height);
    } else if (k == "seed") {
      s->seed = static_cast<uint64_t>(f.asInt(0, INT64_MAX));
    } else if (k == "clip_seconds") {
      s->clip_seconds = f.asDouble(0.1, 60.0);
    } else if (k == "overrides") {
      s->overrides = f.asStringList([](const Field& item, const std::string& v) {
        if (v.find('=') == std::string::npos || v.front() == '=')
          item.fail("expected KEY=VALUE, got " + q(v));
      });
      overrides_at.emplace(f);
    } else {
      return false;
    }
    return true;
  });
  // The scenario and its overrides must load now, not once the daemon is half started.
  if (!isBuiltinScenario(s->scenario)) s->scenario = besideConfig(file, s->scenario);
  try {
    *rate_hz = loadScenario(s->scenario, s->overrides).camera.rate_hz;
  } catch (const InputError& e) {
    scenarioBlame(e, section, scenario_at, overrides_at).fail(e.what());
  }
}

// The clip is rendered at start and held, locked by mlockall, in memory: grey images of both
// eyes, clip_seconds at the scenario's frame rate. 8 GiB, or half of this machine's memory.
void checkClipMemory(const Field& at, const SimulatorSourceConfig& s, double rate_hz) {
  const double frames = std::max(2.0, std::floor(s.clip_seconds * rate_hz));
  const double bytes = static_cast<double>(s.width) * s.height * 2 * frames;
  const double pages = static_cast<double>(sysconf(_SC_PHYS_PAGES));
  const double half_ram = pages > 0 ? 0.5 * pages * static_cast<double>(sysconf(_SC_PAGESIZE)) : 0;
  const double gib = 1024.0 * 1024 * 1024;
  const double limit = half_ram > 0 ? std::min(8 * gib, half_ram) : 8 * gib;
  if (bytes <= limit) return;
  char b[256];
  std::snprintf(b, sizeof(b),
                "the clip needs %.1f GiB of memory (%dx%d x 2 eyes x %.0f frames: %g s at %g Hz), "
                "more than %.1f GiB (8 GiB or half the memory): lower clip_seconds or resolution",
                bytes / gib, s.width, s.height, frames, s.clip_seconds, rate_hz, limit / gib);
  at.fail(b);
}

void readReplay(const Field& section, const std::string& file, ReplaySourceConfig* r) {
  section.forEachKey([&](const Field& f) {
    const std::string k = leaf(section, f);
    if (k == "path") {
      r->path = asPath(f, /*empty_ok=*/true);
      if (r->path.empty()) return true;
      r->path = besideConfig(file, r->path);
      std::error_code ec;
      if (!std::filesystem::is_directory(r->path, ec))
        f.fail("no such sequence directory " + q(r->path));
    } else if (k == "realtime") {
      r->realtime = f.asBool();
    } else if (k == "loop") {
      r->loop = f.asBool();
    } else {
      return false;
    }
    return true;
  });
}

void readCamera(const Field& section, LiveCameraConfig* c) {
  StereoCaptureConfig& k = c->capture;
  section.forEachKey([&](const Field& f) {
    const std::string key = leaf(section, f);
    if (key == "layout") {
      if (!parseStereoLayout(f.asString(), &k.layout))
        f.fail("expected two-devices, side-by-side, top-bottom or line-interleaved, got " +
               q(f.asString()));
    } else if (key == "left" || key == "right") {
      (key == "left" ? k.left : k.right) = f.asString(/*empty_ok=*/true);
    } else if (key == "format") {
      if (!parsePixelFormat(f.asString(), &k.format))
        f.fail("expected yuyv, uyvy, nv12, grey or mjpeg, got " + q(f.asString()));
    } else if (key == "resolution") {
      parseResolution(f, &k.width, &k.height);
    } else if (key == "fps") {
      k.fps = f.asDouble(1, 240);
    } else if (key == "buffers") {
      k.buffers = static_cast<int>(f.asInt(2, 32));
    } else if (key == "pair_tolerance_ms") {
      k.pair_tolerance_ns = static_cast<int64_t>(f.asDouble(0.01, 50) * 1e6);
    } else if (key == "exposure_ms") {
      k.exposure_ns = static_cast<int64_t>(f.asDouble(0, 100) * 1e6);
    } else if (key == "timeout_ms") {
      c->timeout_ms = static_cast<int>(f.asInt(50, 10000));
    } else if (key == "reopen_interval_ms") {
      c->reopen_interval_ms = static_cast<int>(f.asInt(1000, 60000));  // at most once a second
    } else {
      return false;
    }
    return true;
  });
}

void readEmulator(const Field& section, const std::string& file, LiveEmulatorConfig* e) {
  section.forEachKey([&](const Field& f) {
    const std::string k = leaf(section, f);
    if (k == "sequence") {
      e->sequence = asPath(f, /*empty_ok=*/true);
      if (e->sequence.empty()) return true;
      e->sequence = besideConfig(file, e->sequence);
      std::error_code ec;
      if (!std::filesystem::is_directory(e->sequence, ec))
        f.fail("no such sequence directory " + q(e->sequence));
    } else if (k == "stamp_jitter_us") {
      e->stamp_jitter_us = f.asDouble(0, 5000);
    } else if (k == "right_offset_us") {
      e->right_offset_us = f.asDouble(-5000, 5000);
    } else if (k == "exposure_ms") {
      e->exposure_ms = f.asDouble(0, 8);  // under half a 60 Hz frame period
    } else if (k == "board_interval_ms") {
      e->board_interval_ms = f.asDouble(0, 100);  // 0: delivered at once, as over USB
    } else if (k == "board_jitter_us") {
      e->board_jitter_us = f.asDouble(0, 10000);
    } else if (k == "board_stalls_per_min") {
      e->board_stalls_per_min = f.asDouble(0, 600);
    } else {
      return false;
    }
    return true;
  });
}

std::string fmtMs(double v);

// Rates and ranges every MetaMotion offers (BMI160 / BMI270, BMM150): the board's chip is
// known only once connected, and the codec refuses there what this chip lacks.
void checkOffered(const Field& f, double v, std::initializer_list<double> offered) {
  std::string list;
  for (double o : offered) {
    if (std::abs(v - o) < 1e-9) return;
    list += (list.empty() ? "" : ", ") + fmtMs(o);
  }
  f.fail("not offered: " + fmtMs(v) + " (expected one of " + list + ")");
}

LiveImuConfig readImu(const Field& item, size_t index) {
  LiveImuConfig b;
  b.name = "imu" + std::to_string(index);
  int transports = 0;
  item.forEachKey([&](const Field& f) {
    const std::string k = leaf(item, f);
    MwStreamConfig& st = b.stream;
    if (k == "ble" || k == "usb" || k == "emulator") {
      ++transports;
      b.transport = k == "ble"   ? LiveImuConfig::Transport::kBle
                    : k == "usb" ? LiveImuConfig::Transport::kUsb
                                 : LiveImuConfig::Transport::kEmulator;
      b.address = f.asString();
    } else if (k == "name") {
      b.name = f.asString();
    } else if (k == "adapter") {
      b.adapter = f.asString();
    } else if (k == "scan_timeout_ms") {
      b.scan_timeout_ms = static_cast<int>(f.asInt(1000, 120000));
    } else if (k == "gyro_hz") {
      st.gyro_hz = f.asDouble(25, 3200);
      checkOffered(f, st.gyro_hz, {25, 50, 100, 200, 400, 800, 1600, 3200});
    } else if (k == "accel_hz") {
      st.accel_hz = f.asDouble(0, 1600);
      if (st.accel_hz > 0) checkOffered(f, st.accel_hz, {12.5, 25, 50, 100, 200, 400, 800, 1600});
    } else if (k == "mag_hz") {
      st.mag_hz = f.asDouble(0, 30);
      if (st.mag_hz > 0) checkOffered(f, st.mag_hz, {2, 6, 8, 10, 15, 20, 25, 30});
    } else if (k == "gyro_range_dps") {
      st.gyro_range_dps = f.asDouble(125, 2000);
      checkOffered(f, st.gyro_range_dps, {125, 250, 500, 1000, 2000});
    } else if (k == "accel_range_g") {
      st.accel_range_g = f.asDouble(2, 16);
      checkOffered(f, st.accel_range_g, {2, 4, 8, 16});
    } else {
      return false;
    }
    return true;
  });
  if (transports != 1) item.fail("exactly one of ble, usb or emulator: the board's address");
  return b;
}

void readLive(const Field& section, const std::string& file, LiveSourceConfig* l,
              std::optional<Field>* calibration_at) {
  section.forEachKey([&](const Field& f) {
    const std::string k = leaf(section, f);
    if (k == "calibration") {
      l->calibration = asPath(f, /*empty_ok=*/true);
      if (!l->calibration.empty()) l->calibration = besideConfig(file, l->calibration);
      calibration_at->emplace(f);
    } else if (k == "camera") {
      readCamera(f, &l->camera);
    } else if (k == "emulator") {
      readEmulator(f, file, &l->emulator);
    } else if (k == "imus") {
      l->imus.clear();
      f.forEachItem([&](const Field& item, size_t i) { l->imus.push_back(readImu(item, i)); });
      if (l->imus.size() > 4) f.fail("at most 4 boards");
    } else {
      return false;
    }
    return true;
  });
}

std::string fmtMs(double v) {
  char b[32];
  std::snprintf(b, sizeof(b), "%g", v);
  return b;
}

// The boards: one calibrated IMU each (by index), emulated ones only in the emulated world.
void checkImus(const Field& at, const SourceConfig& s) {
  const LiveSourceConfig& l = s.live;
  if (l.imus.empty()) return;
  size_t calibrated = 0;
  try {
    if (!l.calibration.empty()) {
      calibrated = readRigCalibration(l.calibration).imus.size();
    } else if (l.emulated() && l.emulator.sequence.empty()) {
      const Scenario sc = loadScenario(s.simulator.scenario, s.simulator.overrides);
      calibrated = sc.imu.boards.size();
      // The emulated boards stream the world's samples as they are (the look-alike holds the
      // latest sample at its own rate otherwise, shifting them by up to a world period).
      for (size_t i = 0; i < l.imus.size(); ++i)
        if (l.imus[i].transport == LiveImuConfig::Transport::kEmulator &&
            std::abs(l.imus[i].stream.gyro_hz - sc.imu.rate_hz) > 1e-6)
          at.fail("imus[" + std::to_string(i) + "].gyro_hz " + fmtMs(l.imus[i].stream.gyro_hz) +
                  " differs from the emulated world's IMU rate " + fmtMs(sc.imu.rate_hz) +
                  " Hz: add \"imu.rate_hz=" + fmtMs(l.imus[i].stream.gyro_hz) +
                  "\" to source.simulator.overrides");
    } else if (l.emulated()) {
      calibrated = readCalibration(l.emulator.sequence + "/mav0/trocar.yaml").imus.size();
    }
  } catch (const std::exception& e) {
    at.fail(e.what());
  }
  std::set<std::string> names;
  for (size_t i = 0; i < l.imus.size(); ++i) {
    const LiveImuConfig& b = l.imus[i];
    const std::string where = "imus[" + std::to_string(i) + "]";
    if (!names.insert(b.name).second) at.fail(where + ".name: " + q(b.name) + " is used twice");
    if (b.transport == LiveImuConfig::Transport::kEmulator && !l.emulated())
      at.fail(where + ".emulator: emulated boards live in the emulated camera's world "
              "(emulator:... camera devices)");
  }
  if (l.imus.size() > calibrated)
    at.fail("imus: " + std::to_string(l.imus.size()) + " boards, but the calibration has " +
            std::to_string(calibrated) +
            " IMUs (board i is the calibration's IMU i; a Kalibr camchain has none)");
}

// A live source's devices and calibration must agree before anything starts.
void checkLive(const Field& at, const Field* calibration_at, const SourceConfig& s) {
  const LiveSourceConfig& l = s.live;
  const StereoCaptureConfig& c = l.camera.capture;
  const bool two = c.layout == StereoLayout::kTwoDevices;
  if (c.left.empty()) at.fail("camera.left: required when source.kind is live");
  if (two && c.right.empty()) at.fail("camera.right: required with layout two-devices");
  if (!two && !c.right.empty())
    at.fail(std::string("camera.right: must be empty with layout ") + toString(c.layout) +
            " (one device holds both eyes)");
  if (c.layout == StereoLayout::kSideBySide && c.width % 4 != 0)
    at.fail("camera.resolution: side-by-side needs a width divisible by 4");
  if ((c.layout == StereoLayout::kTopBottom || c.layout == StereoLayout::kLineInterleaved) &&
      c.height % 4 != 0)
    at.fail(
        "camera.resolution: top-bottom and line-interleaved need a height "
        "divisible by 4");
  if (two && c.left == c.right)
    at.fail("camera.left and camera.right are the same device " + q(c.left));
  std::error_code ec;
  if (two && !l.emulated() &&
      std::filesystem::equivalent(c.left, c.right, ec))  // /dev/v4l/by-id/... -> /dev/videoN
    at.fail("camera.left " + q(c.left) + " and camera.right " + q(c.right) +
            " are the same device");
  // The pairing tolerance must stay under half a frame period, or eyes pair across frames.
  const double period_ms = 1000.0 / c.fps;
  if (two && c.pair_tolerance_ns * 1e-6 >= 0.5 * period_ms)
    at.fail("camera.pair_tolerance_ms " + fmtMs(c.pair_tolerance_ns * 1e-6) +
            " must be under half the frame period (" + fmtMs(0.5 * period_ms) + " ms at " +
            fmtMs(c.fps) + " Hz)");
  if (l.camera.timeout_ms < 3 * period_ms || l.camera.timeout_ms < 100)
    at.fail("camera.timeout_ms " + std::to_string(l.camera.timeout_ms) +
            " must be at least 3 frame periods (" + fmtMs(3 * period_ms) + " ms) and 100 ms");
  if (two && l.emulated() &&
      std::abs(l.emulator.right_offset_us) + l.emulator.stamp_jitter_us >=
          c.pair_tolerance_ns * 1e-3)
    at.fail(
        "emulator.right_offset_us + stamp_jitter_us must stay under camera.pair_tolerance_ms, "
        "or the emulated eyes never pair");
  const auto emulatedPath = [](const std::string& p) { return p.rfind("emulator:", 0) == 0; };
  if (emulatedPath(c.left) != (two ? emulatedPath(c.right) : emulatedPath(c.left)))
    at.fail("camera: either every device is emulator:... or none is");
  const int ew = eyeWidth(c), eh = eyeHeight(c);
  const auto sizeCheck = [&](const Field& where_at, const std::string& what, int w, int h) {
    if (w != ew || h != eh)
      where_at.fail(what + " is " + std::to_string(w) + "x" + std::to_string(h) +
                    ", but the rig's eyes are " + std::to_string(ew) + "x" + std::to_string(eh) +
                    " (camera.resolution " + std::to_string(c.width) + "x" +
                    std::to_string(c.height) + ", layout " + toString(c.layout) + ")");
  };
  if (!l.calibration.empty()) {
    try {
      const SequenceCalibration k = readRigCalibration(l.calibration);
      sizeCheck(*calibration_at, "the calibration's image size", k.rig.cam0.width,
                k.rig.cam0.height);
    } catch (const InputError& e) {
      calibration_at->fail(e.what());
    }
  } else if (!l.emulated()) {
    at.fail(
        "calibration: required for real devices (a trocar-calibration-1 or "
        "Kalibr camchain YAML)");
  }
  checkImus(at, s);
  if (!l.emulated()) return;
  if (!l.emulator.sequence.empty()) {
    try {
      const SequenceCalibration k = readCalibration(l.emulator.sequence + "/mav0/trocar.yaml");
      sizeCheck(at, "the emulated sequence's image size", k.rig.cam0.width, k.rig.cam0.height);
    } catch (const InputError& e) {
      at.fail(e.what());
    }
  } else {
    sizeCheck(at, "the emulated world (source.simulator.resolution)", s.simulator.width,
              s.simulator.height);
  }
}

void readSource(const Field& section, const std::string& file, SourceConfig* s) {
  std::optional<Field> kind_at, live_at, calibration_at, simulator_at;
  double rate_hz = 0;
  section.forEachKey([&](const Field& f) {
    const std::string k = leaf(section, f);
    if (k == "kind") {
      const std::string v = f.asString();
      if (v == "simulator") {
        s->kind = SourceKind::kSimulator;
      } else if (v == "replay") {
        s->kind = SourceKind::kReplay;
      } else if (v == "live") {
        s->kind = SourceKind::kLive;
      } else {
        f.fail("expected simulator, replay or live, got " + q(v));
      }
      kind_at.emplace(f);
    } else if (k == "simulator") {
      readSimulator(f, file, &s->simulator, &rate_hz);
      simulator_at.emplace(f);
    } else if (k == "replay") {
      readReplay(f, file, &s->replay);
    } else if (k == "live") {
      readLive(f, file, &s->live, &calibration_at);
      live_at.emplace(f);
    } else {
      return false;
    }
    return true;
  });
  if (s->kind == SourceKind::kReplay && s->replay.path.empty()) {
    Field at(file, "source.replay.path", YAML::Node(), kind_at->node());
    at.fail("required when source.kind is replay");
  }
  if (s->kind == SourceKind::kLive) {
    const Field& at = live_at ? *live_at : *kind_at;
    checkLive(at, calibration_at ? &*calibration_at : nullptr, *s);
  }
  // The defaults fit; the clip is rendered for the simulator and the emulator's own world.
  const bool renders =
      s->kind == SourceKind::kSimulator ||
      (s->kind == SourceKind::kLive && s->live.emulated() && s->live.emulator.sequence.empty());
  if (simulator_at && renders) checkClipMemory(*simulator_at, s->simulator, rate_hz);
}

// A numeric group is a gid_t; (gid_t)-1 is chown's "leave the group", not a group.
void checkGroupId(const Field& f, const std::string& g) {
  constexpr uint64_t kMaxGid = UINT32_MAX - 1;
  uint64_t v = 0;
  const auto [end, ec] = std::from_chars(g.data(), g.data() + g.size(), v);
  if (ec != std::errc() || end != g.data() + g.size() || v > kMaxGid)
    f.fail("group id out of range: " + echo(g) + " (expected 0.." + std::to_string(kMaxGid) +
           "; 4294967295 is chown's \"no change\")");
}

void readShm(const Field& section, ShmPublishConfig* s) {
  section.forEachKey([&](const Field& f) {
    const std::string k = leaf(section, f);
    if (k == "enabled") {
      s->enabled = f.asBool();
    } else if (k == "name") {
      s->name = f.asString();
      if (!trocar_pose_shm_name_valid(s->name.c_str()))
        f.fail("expected a POSIX shm name ('/' then up to 254 characters without '/') or an "
               "absolute path (" TROCAR_POSE_SHM_DEFAULT_NAME "), got " + q(s->name));
    } else if (k == "slots") {
      s->slots = static_cast<uint32_t>(f.asPowerOfTwo(2, 65536));
    } else if (k == "mode") {
      // A string of octal digits: YAML 1.1 and 1.2 disagree on what a bare 0640 is.
      const std::string m = f.asString();
      if (m.size() < 3 || m.size() > 4 || m.find_first_not_of("01234567") != std::string::npos ||
          (m.size() == 4 && m[0] != '0'))
        f.fail("expected an octal permission mode like \"0640\", got " + q(m));
      s->mode = static_cast<uint32_t>(std::stoul(m, nullptr, 8));
      if ((s->mode & 0600) != 0600) f.fail("mode " + m + ": the owner (trocard) needs rw (06xx)");
      // Readers map the segment read-only; anyone with write access could forge poses.
      if ((s->mode & 0022) != 0)
        f.fail("mode " + m + ": group and others must not have write access (e.g. 0640)");
    } else if (k == "group") {
      s->group = f.asString(/*empty_ok=*/true);
      const bool numeric =
          !s->group.empty() && s->group.find_first_not_of("0123456789") == std::string::npos;
      if (numeric) checkGroupId(f, s->group);
      if (!s->group.empty() && !numeric && getgrnam(s->group.c_str()) == nullptr)
        f.fail("no such group " + q(s->group));
    } else {
      return false;
    }
    return true;
  });
}

// Each destination is a sendto per pose, 60 a second, on the publishing path: 10,000 of them
// dropped trocard to 23 Hz (~43 ms a frame: ~4 us a sendto on loopback). 16 cost ~0.07 ms,
// under 0.5 % of a 60 Hz frame; more receivers can join one multicast group.
constexpr size_t kMaxUdpDestinations = 16;

void readUdp(const Field& section, UdpPublishConfig* u) {
  section.forEachKey([&](const Field& f) {
    const std::string k = leaf(section, f);
    if (k == "enabled") {
      u->enabled = f.asBool();
    } else if (k == "destinations") {
      u->destinations = f.asStringList(checkDestination);
      if (u->destinations.size() > kMaxUdpDestinations)
        f.fail("at most " + std::to_string(kMaxUdpDestinations) + " destinations, got " +
               std::to_string(u->destinations.size()) +
               ": each is a sendto per pose on the publishing path (use a multicast group)");
    } else if (k == "multicast_ttl") {
      u->multicast_ttl = static_cast<int>(f.asInt(0, 255));
    } else if (k == "multicast_loopback") {
      u->multicast_loopback = f.asBool();
    } else if (k == "multicast_interface") {
      u->multicast_interface = f.asString(/*empty_ok=*/true);
      if (!u->multicast_interface.empty() && !isIpv4(u->multicast_interface))
        f.fail("expected the IPv4 address of an interface, got " + q(u->multicast_interface));
    } else {
      return false;
    }
    return true;
  });
}

void readIgtl(const Field& section, IgtlPublishConfig* g) {
  section.forEachKey([&](const Field& f) {
    const std::string k = leaf(section, f);
    if (k == "enabled") {
      g->enabled = f.asBool();
    } else if (k == "bind") {
      g->bind = f.asString();
      if (!isIpv4(g->bind)) f.fail("expected an IPv4 address, got " + q(g->bind));
    } else if (k == "port") {
      g->port = static_cast<uint16_t>(f.asInt(0, 65535));
    } else if (k == "allowlist") {
      g->allowlist = f.asStringList(checkCidr);
    } else if (k == "max_clients") {
      g->max_clients = static_cast<int>(f.asInt(1, 64));
    } else if (k == "client_buffer_kb") {
      g->client_buffer_kb = static_cast<uint32_t>(f.asInt(1, 65536));
    } else if (k == "idle_timeout_s") {
      g->idle_timeout_s = static_cast<int>(f.asInt(0, 3600));
    } else {
      return false;
    }
    return true;
  });
}

void readPublish(const Field& section, PublishConfig* p) {
  section.forEachKey([&](const Field& f) {
    const std::string k = leaf(section, f);
    if (k == "device_name") {
      p->device_name = f.asString();
      if (p->device_name.size() > 20)
        f.fail(q(p->device_name) + " is longer than OpenIGTLink's 20-byte device name");
    } else if (k == "shm") {
      readShm(f, &p->shm);
    } else if (k == "udp") {
      readUdp(f, &p->udp);
    } else if (k == "igtl") {
      readIgtl(f, &p->igtl);
    } else {
      return false;
    }
    return true;
  });
}

void readThreads(const Field& section, ThreadConfig* t) {
  section.forEachKey([&](const Field& f) {
    const std::string k = leaf(section, f);
    if (k == "odometry_priority") {
      t->odometry_priority = static_cast<int>(f.asInt(0, 99));
    } else if (k == "odometry_cpu") {
      t->odometry_cpu = static_cast<int>(f.asInt(-1, 1023));
    } else if (k == "eye_helper") {
      t->eye_helper = f.asBool();
    } else if (k == "eye_helper_cpu") {
      t->eye_helper_cpu = static_cast<int>(f.asInt(-1, 1023));
    } else if (k == "mlockall") {
      t->mlockall = f.asBool();
    } else if (k == "background_nice") {
      t->background_nice = static_cast<int>(f.asInt(0, 19));
    } else {
      return false;
    }
    return true;
  });
}

void readRings(const Field& section, RingConfig* r) {
  section.forEachKey([&](const Field& f) {
    const std::string k = leaf(section, f);
    if (k == "frames") {
      r->frames = static_cast<uint32_t>(f.asPowerOfTwo(2, 64));
    } else if (k == "frames_overflow") {
      const std::string v = f.asString();
      if (v == "drop-oldest") {
        r->frames_overflow = RingOverflow::kDropOldest;
      } else if (v == "drop-newest") {
        r->frames_overflow = RingOverflow::kDropNewest;
      } else {
        f.fail("expected drop-oldest or drop-newest, got " + q(v));
      }
    } else if (k == "imu") {
      r->imu = static_cast<uint32_t>(f.asPowerOfTwo(16, 65536));
    } else if (k == "keyframes") {
      r->keyframes = static_cast<uint32_t>(f.asPowerOfTwo(2, 256));
    } else {
      return false;
    }
    return true;
  });
}

void readRun(const Field& section, RunConfig* r) {
  section.forEachKey([&](const Field& f) {
    const std::string k = leaf(section, f);
    if (k == "seconds") {
      r->seconds = f.asDouble(0, 1e9);
    } else if (k == "summary") {
      r->summary = f.asBool();
    } else if (k == "trajectory") {
      r->trajectory = asPath(f, /*empty_ok=*/true);
    } else {
      return false;
    }
    return true;
  });
}

// The file's one YAML document, read as strictly as every small input (core/util/yaml_file.h:
// a regular file of at most 16 MiB, refused before reading otherwise, since a FIFO would block
// and /dev/zero never end). Its errors, a missing file included, are configuration errors here:
// exit 78, so systemd does not restart-loop.
YAML::Node parseConfigFile(const std::string& path) {
  try {
    return loadYamlDocument(path, "configuration");
  } catch (const InputError& e) {
    throw ConfigError(e.what());
  }
}

}  // namespace

bool LiveSourceConfig::emulated() const { return camera.capture.left.rfind("emulator:", 0) == 0; }

DaemonConfig loadDaemonConfig(const std::string& path) {
  DaemonConfig c;
  c.path = path;
  const YAML::Node root = parseConfigFile(path);
  const Field top(path, "", YAML::Node(), root);
  top.forEachKey([&](const Field& f) {
    const std::string& k = f.path();
    if (k == "source") {
      readSource(f, path, &c.source);
    } else if (k == "variant") {
      const std::string v = f.asString();
      try {
        c.variant = parseVariant(v);
      } catch (const InputError&) {  // its message would echo the value whole
        f.fail("unknown variant " + q(v) + " (expected V1, V2, V3 or V4)");
      }
    } else if (k == "odometry") {
      if (f.node().IsMap() && f.node()["variant"])
        Field(path, "odometry.variant", YAML::Node(), f.node()["variant"])
            .fail("set the top-level 'variant' instead");
      try {
        applyOdometryOptions(f.node(), path, "odometry.", &c.odometry);
      } catch (const InputError& e) {
        throw ConfigError(e.what());
      }
    } else if (k == "max_imu_extrapolation_ms") {
      c.max_imu_extrapolation_ms = f.asDouble(0, 100);
    } else if (k == "publish") {
      readPublish(f, &c.publish);
    } else if (k == "threads") {
      readThreads(f, &c.threads);
    } else if (k == "rings") {
      readRings(f, &c.rings);
    } else if (k == "run") {
      readRun(f, &c.run);
    } else if (k == "log_level") {
      c.log_level = f.asString();
      if (c.log_level != "trace" && c.log_level != "debug" && c.log_level != "info" &&
          c.log_level != "warn" && c.log_level != "error")
        f.fail("expected trace, debug, info, warn or error, got " + q(c.log_level));
    } else {
      return false;
    }
    return true;
  });
  c.odometry.variant = c.variant;  // one variant: the odometry runs what the daemon reports
  return c;
}

const char* toString(LiveImuConfig::Transport t) {
  switch (t) {
    case LiveImuConfig::Transport::kBle: return "ble";
    case LiveImuConfig::Transport::kUsb: return "usb";
    case LiveImuConfig::Transport::kEmulator: return "emulator";
  }
  return "?";
}

namespace {
bool sameImus(const std::vector<LiveImuConfig>& a, const std::vector<LiveImuConfig>& b) {
  const auto key = [](const LiveImuConfig& i) {
    const MwStreamConfig& s = i.stream;
    return std::make_tuple(i.transport, i.address, i.name, i.adapter, i.scan_timeout_ms,
                           s.accel_hz, s.accel_range_g, s.gyro_hz, s.gyro_range_dps, s.mag_hz,
                           s.mag_xy_reps, s.mag_z_reps, s.packed_from_hz);
  };
  if (a.size() != b.size()) return false;
  for (size_t i = 0; i < a.size(); ++i)
    if (key(a[i]) != key(b[i])) return false;
  return true;
}
}  // namespace

namespace {
// source.live's restart-only keys.
template <class Differs>
void liveDiff(const LiveSourceConfig& la, const LiveSourceConfig& lb, const Differs& differs) {
  const StereoCaptureConfig &ca = la.camera.capture, &cb = lb.camera.capture;
  differs("source.live.calibration", la.calibration != lb.calibration);
  differs("source.live.camera.layout", ca.layout != cb.layout);
  differs("source.live.camera.left", ca.left != cb.left);
  differs("source.live.camera.right", ca.right != cb.right);
  differs("source.live.camera.format", ca.format != cb.format);
  differs("source.live.camera.resolution", ca.width != cb.width || ca.height != cb.height);
  differs("source.live.camera.fps", ca.fps != cb.fps);
  differs("source.live.camera.buffers", ca.buffers != cb.buffers);
  differs("source.live.camera.pair_tolerance_ms", ca.pair_tolerance_ns != cb.pair_tolerance_ns);
  differs("source.live.camera.exposure_ms", ca.exposure_ns != cb.exposure_ns);
  differs("source.live.camera.timeout_ms", la.camera.timeout_ms != lb.camera.timeout_ms);
  differs("source.live.camera.reopen_interval_ms",
          la.camera.reopen_interval_ms != lb.camera.reopen_interval_ms);
  differs("source.live.emulator.sequence", la.emulator.sequence != lb.emulator.sequence);
  differs("source.live.emulator.stamp_jitter_us",
          la.emulator.stamp_jitter_us != lb.emulator.stamp_jitter_us);
  differs("source.live.emulator.right_offset_us",
          la.emulator.right_offset_us != lb.emulator.right_offset_us);
  differs("source.live.emulator.exposure_ms", la.emulator.exposure_ms != lb.emulator.exposure_ms);
  differs("source.live.emulator.board_interval_ms",
          la.emulator.board_interval_ms != lb.emulator.board_interval_ms);
  differs("source.live.emulator.board_jitter_us",
          la.emulator.board_jitter_us != lb.emulator.board_jitter_us);
  differs("source.live.emulator.board_stalls_per_min",
          la.emulator.board_stalls_per_min != lb.emulator.board_stalls_per_min);
  differs("source.live.imus", !sameImus(la.imus, lb.imus));
}

}  // namespace

std::vector<std::string> reloadableDiff(const DaemonConfig& a, const DaemonConfig& b) {
  std::vector<std::string> out;
  const auto differs = [&](const char* key, bool d) {
    if (d) out.emplace_back(key);
  };
  differs("source.kind", a.source.kind != b.source.kind);
  differs("source.simulator.scenario", a.source.simulator.scenario != b.source.simulator.scenario);
  differs("source.simulator.resolution",
          a.source.simulator.width != b.source.simulator.width ||
              a.source.simulator.height != b.source.simulator.height);
  differs("source.simulator.seed", a.source.simulator.seed != b.source.simulator.seed);
  differs("source.simulator.clip_seconds",
          a.source.simulator.clip_seconds != b.source.simulator.clip_seconds);
  differs("source.simulator.overrides",
          a.source.simulator.overrides != b.source.simulator.overrides);
  differs("source.replay.path", a.source.replay.path != b.source.replay.path);
  differs("source.replay.realtime", a.source.replay.realtime != b.source.replay.realtime);
  differs("source.replay.loop", a.source.replay.loop != b.source.replay.loop);
  liveDiff(a.source.live, b.source.live, differs);
  differs("variant", a.variant != b.variant);
  for (const std::string& k : odometryOptionsDiff(a.odometry, b.odometry))
    if (k != "variant") out.push_back("odometry." + k);  // the variant is reported above
  differs("max_imu_extrapolation_ms", a.max_imu_extrapolation_ms != b.max_imu_extrapolation_ms);
  const PublishConfig &p = a.publish, &q = b.publish;
  differs("publish.device_name", p.device_name != q.device_name);
  differs("publish.shm.enabled", p.shm.enabled != q.shm.enabled);
  differs("publish.shm.name", p.shm.name != q.shm.name);
  differs("publish.shm.slots", p.shm.slots != q.shm.slots);
  differs("publish.shm.mode", p.shm.mode != q.shm.mode);
  differs("publish.shm.group", p.shm.group != q.shm.group);
  differs("publish.udp.enabled", p.udp.enabled != q.udp.enabled);
  // publish.udp.destinations: reloadable.
  differs("publish.udp.multicast_ttl", p.udp.multicast_ttl != q.udp.multicast_ttl);
  differs("publish.udp.multicast_loopback", p.udp.multicast_loopback != q.udp.multicast_loopback);
  differs("publish.udp.multicast_interface",
          p.udp.multicast_interface != q.udp.multicast_interface);
  differs("publish.igtl.enabled", p.igtl.enabled != q.igtl.enabled);
  differs("publish.igtl.bind", p.igtl.bind != q.igtl.bind);
  differs("publish.igtl.port", p.igtl.port != q.igtl.port);
  // publish.igtl.allowlist: reloadable.
  differs("publish.igtl.max_clients", p.igtl.max_clients != q.igtl.max_clients);
  differs("publish.igtl.client_buffer_kb", p.igtl.client_buffer_kb != q.igtl.client_buffer_kb);
  differs("publish.igtl.idle_timeout_s", p.igtl.idle_timeout_s != q.igtl.idle_timeout_s);
  const ThreadConfig &t = a.threads, &u = b.threads;
  differs("threads.odometry_priority", t.odometry_priority != u.odometry_priority);
  differs("threads.odometry_cpu", t.odometry_cpu != u.odometry_cpu);
  differs("threads.eye_helper", t.eye_helper != u.eye_helper);
  differs("threads.eye_helper_cpu", t.eye_helper_cpu != u.eye_helper_cpu);
  differs("threads.mlockall", t.mlockall != u.mlockall);
  differs("threads.background_nice", t.background_nice != u.background_nice);
  differs("rings.frames", a.rings.frames != b.rings.frames);
  differs("rings.frames_overflow", a.rings.frames_overflow != b.rings.frames_overflow);
  differs("rings.imu", a.rings.imu != b.rings.imu);
  differs("rings.keyframes", a.rings.keyframes != b.rings.keyframes);
  differs("run.seconds", a.run.seconds != b.run.seconds);
  differs("run.summary", a.run.summary != b.run.summary);
  differs("run.trajectory", a.run.trajectory != b.run.trajectory);
  // log_level: reloadable.
  return out;
}

}  // namespace trocar
