#include "core/sim/scenario.h"

#include <fcntl.h>
#include <sys/stat.h>
#include <unistd.h>
#include <yaml-cpp/yaml.h>

#include <cerrno>
#include <cmath>
#include <cstring>
#include <map>
#include <set>
#include <sstream>
#include <type_traits>

#include "core/util/error.h"

namespace trocar {

// Built into the binary by CMake from config/scenarios/*.yaml (builtin_scenarios.cpp).
extern const std::map<std::string, std::string>& builtinScenarioTexts();

namespace {

std::string shorten(const std::string& s) { return echoValue(s); }

// ---- One list of fields per struct, shared by the reader and the writer. ----
template <class V> void visit(V& v, Ramp& r) {
  v("start_s", r.start_s);
  v("duration_s", r.duration_s);
  v("delta", r.delta);
}
template <class V> void visit(V& v, DofMotion& d) {
  v("mean", d.mean);
  v("amplitude", d.amplitude);
  v("freq_hz", d.freq_hz);
  v("ramps", d.ramps);
}
template <class V> void visit(V& v, MotionOptions& m) {
  v("tilt_deg", m.tilt_deg);
  v("pivot_x_deg", m.pivot_x_deg);
  v("pivot_y_deg", m.pivot_y_deg);
  v("roll_deg", m.roll_deg);
  v("insertion_m", m.insertion_m);
}
template <class V> void visit(V& v, CameraOptions& c) {
  v("width", c.width);
  v("height", c.height);
  v("rate_hz", c.rate_hz);
  v("hfov_deg", c.hfov_deg);
  v("baseline_m", c.baseline_m);
  v("distortion", c.distortion);
  v("right_yaw_deg", c.right_yaw_deg);
  v("exposure_s", c.exposure_s);
}
template <class V> void visit(V& v, ScopeOptions& s) {
  v("type", s.type);
  v("shaft_offset_m", s.shaft_offset_m);
}
template <class V> void visit(V& v, ImuBoardOptions& b) {
  v("position_m", b.position_m);
  v("rpy_deg", b.rpy_deg);
  v("time_offset_s", b.time_offset_s);
  v("gyro_bias_dps", b.gyro_bias_dps);
  v("accel_bias", b.accel_bias);
  v("accel_scale", b.accel_scale);
  v("mag_bias_ut", b.mag_bias_ut);
  v("mag_scale", b.mag_scale);
  v("gyro_noise_density", b.gyro_noise_density);
  v("gyro_random_walk", b.gyro_random_walk);
  v("accel_noise_density", b.accel_noise_density);
  v("accel_random_walk", b.accel_random_walk);
  v("mag_noise_ut", b.mag_noise_ut);
}
template <class V> void visit(V& v, ImuOptions& i) {
  v("rate_hz", i.rate_hz);
  v("mag_rate_hz", i.mag_rate_hz);
  v("calibration_gyro_bias_error_dps", i.calibration_gyro_bias_error_dps);
  v("boards", i.boards);
}
template <class V> void visit(V& v, IrOptions& i) {
  v("rate_hz", i.rate_hz);
  v("noise_m", i.noise_m);
  v("noise_rad", i.noise_rad);
  v("time_offset_s", i.time_offset_s);
  v("marker_position_m", i.marker_position_m);
  v("marker_rpy_deg", i.marker_rpy_deg);
}
template <class V>
void visit(V& v, BoardOptions& b) {
  v("squares", b.squares);
  v("square_m", b.square_m);
  v("margin_m", b.margin_m);
  v("centre_m", b.centre_m);
  v("x_m", b.x_m);
  v("y_m", b.y_m);
  v("z_m", b.z_m);
  v("tilt_x_deg", b.tilt_x_deg);
  v("tilt_y_deg", b.tilt_y_deg);
  v("spin_deg", b.spin_deg);
}
template <class V> void visit(V& v, SceneOptions& s) {
  v("cavity_axes_m", s.cavity_axes_m);
  v("organs", s.organs);
  v("field_ut", s.field_ut);
  v("inclination_deg", s.inclination_deg);
  v("dipole_moment", s.dipole_moment);
  v("dipole_position_m", s.dipole_position_m);
  v("texture_size", s.texture_size);
  v("board", s.board);
}
template <class V> void visit(V& v, Interval& i) {
  v("start_s", i.start_s);
  v("duration_s", i.duration_s);
  v("density", i.density);
}
template <class V> void visit(V& v, DisturbanceOptions& d) {
  v("instruments", d.instruments);
  v("instrument_speed", d.instrument_speed);
  v("occlusions", d.occlusions);
  v("smoke", d.smoke);
  v("breathing_amplitude_m", d.breathing_amplitude_m);
  v("breathing_freq_hz", d.breathing_freq_hz);
  v("breathing_phase_rad", d.breathing_phase_rad);
}
template <class V> void visit(V& v, RenderOptions& r) {
  v("noise_sigma", r.noise_sigma);
  v("vignetting", r.vignetting);
  v("specular", r.specular);
  v("brightness", r.brightness);
  v("motion_blur_samples", r.motion_blur_samples);
}
template <class V> void visit(V& v, Scenario& s) {
  v("name", s.name);
  v("description", s.description);
  v("duration_s", s.duration_s);
  v("seed", s.seed);
  v("start_time_ns", s.start_time_ns);
  v("camera", s.camera);
  v("scope", s.scope);
  v("motion", s.motion);
  v("imu", s.imu);
  v("ir", s.ir);
  v("scene", s.scene);
  v("disturbances", s.disturbances);
  v("render", s.render);
}

template <class T> struct IsVector : std::false_type {};
template <class T> struct IsVector<std::vector<T>> : std::true_type {};
template <class T> struct IsArray : std::false_type {};
template <class T, size_t N> struct IsArray<std::array<T, N>> : std::true_type {};

/// Reads a YAML map into a struct; remembers where every key came from.
class Reader {
 public:
  Reader(const std::string& origin, std::map<std::string, std::string>* where)
      : origin_(origin), where_(where) {}

  void readStruct(const YAML::Node& node, const std::string& path, auto& value) {
    if (!node.IsMap()) fail(node, path, "expected a map");
    std::set<std::string> known;
    Field f{this, &node, path, &known};
    visit(f, value);
    for (const auto& kv : node) {
      const std::string key = kv.first.as<std::string>();
      if (!known.count(key)) fail(kv.first, join(path, key), "unknown key");
    }
  }

 private:
  struct Field {
    Reader* r;
    const YAML::Node* map;
    std::string path;
    std::set<std::string>* known;
    template <class T> void operator()(const char* key, T& value) {
      known->insert(key);
      const YAML::Node n = (*map)[key];
      if (!n) return;
      const std::string p = join(path, key);
      (*r->where_)[p] = trocar::where(r->origin_, n.Mark().line + 1);
      r->readValue(n, p, value);
    }
  };

  template <class T> void readValue(const YAML::Node& n, const std::string& path, T& value) {
    if constexpr (IsVector<T>::value) {
      if (!n.IsSequence()) fail(n, path, "expected a list");
      T out(n.size());
      for (size_t i = 0; i < n.size(); ++i) {
        readValue(n[i], path + "[" + std::to_string(i) + "]", out[i]);
      }
      value = std::move(out);
    } else if constexpr (IsArray<T>::value) {
      if (!n.IsSequence() || n.size() != value.size()) {
        fail(n, path, "expected a list of " + std::to_string(value.size()) + " numbers");
      }
      for (size_t i = 0; i < value.size(); ++i) readValue(n[i], path, value[i]);
    } else if constexpr (std::is_arithmetic_v<T> || std::is_same_v<T, std::string>) {
      if (!n.IsScalar()) fail(n, path, "expected a single value");
      try {
        value = n.as<T>();
      } catch (const YAML::Exception&) {
        fail(n, path, "'" + shorten(n.Scalar()) + "' is not " + typeName<T>());
      }
      if constexpr (std::is_floating_point_v<T>) {
        if (!std::isfinite(value)) fail(n, path, "must be finite");
      }
    } else {
      readStruct(n, path, value);
    }
  }

  template <class T> static std::string typeName() {
    if constexpr (std::is_same_v<T, bool>) return "true/false";
    if constexpr (std::is_integral_v<T>) return "an integer";
    if constexpr (std::is_floating_point_v<T>) return "a number";
    return "a string";
  }
  static std::string join(const std::string& a, const std::string& b) {
    return a.empty() ? b : a + "." + b;
  }
  [[noreturn]] void fail(const YAML::Node& n, const std::string& path, const std::string& msg) {
    throw InputError(trocar::where(origin_, n.Mark().line + 1, shorten(path)) + ": " + msg);
  }

  std::string origin_;
  std::map<std::string, std::string>* where_;
};

/// Emits every field.
class Writer {
 public:
  explicit Writer(YAML::Emitter& e) : e_(e) {}
  template <class T> void operator()(const char* key, T& value) {
    e_ << YAML::Key << key << YAML::Value;
    write(value);
  }

 private:
  template <class T> void write(T& value) {
    if constexpr (IsVector<T>::value || IsArray<T>::value) {
      e_ << YAML::Flow << YAML::BeginSeq;
      for (auto& x : value) write(x);
      e_ << YAML::EndSeq;
    } else if constexpr (std::is_floating_point_v<T>) {
      e_ << YAML::Precision(17) << value;
    } else if constexpr (std::is_arithmetic_v<T> || std::is_same_v<T, std::string>) {
      e_ << value;
    } else {
      e_ << YAML::BeginMap;
      visit(*this, value);
      e_ << YAML::EndMap;
    }
  }
  YAML::Emitter& e_;
};

/// One range check: throws InputError naming the key and where it was set.
struct Check {
  const std::map<std::string, std::string>& where;
  void operator()(bool ok, const std::string& key, const std::string& msg) const {
    if (ok) return;
    auto it = where.find(key);
    const std::string loc = it == where.end() ? "default" : it->second;
    throw InputError(loc + ": " + key + ": " + msg);
  }
};

void validateCamera(const Scenario& s, const Check& check) {
  const auto& c = s.camera;
  check(c.width >= 64 && c.width <= 7680 && c.width % 2 == 0, "camera.width",
        "must be even and in [64, 7680]");
  check(c.height >= 48 && c.height <= 4320 && c.height % 2 == 0, "camera.height",
        "must be even and in [48, 4320]");
  check(c.rate_hz >= 1 && c.rate_hz <= 240, "camera.rate_hz", "must be in [1, 240] Hz");
  check(c.hfov_deg >= 20 && c.hfov_deg <= 120, "camera.hfov_deg", "must be in [20, 120] deg");
  check(c.baseline_m > 0.0005 && c.baseline_m < 0.05, "camera.baseline_m",
        "must be in (0.5, 50) mm");
  check(c.exposure_s > 0 && c.exposure_s <= 1.0 / c.rate_hz, "camera.exposure_s",
        "must be in (0, 1/rate_hz]");
  check(s.scope.type == "zero" || s.scope.type == "oblique30" || s.scope.type == "paper-x",
        "scope.type", "must be zero, oblique30 or paper-x");
}

void validateMotion(const Scenario& s, const Check& check) {
  auto checkDof = [&](const DofMotion& d, const std::string& key) {
    check(d.amplitude.size() == d.freq_hz.size(), key + ".freq_hz",
          "needs one frequency per amplitude");
    for (double f : d.freq_hz) check(f >= 0 && f <= 10, key + ".freq_hz", "must be in [0, 10] Hz");
    for (const auto& r : d.ramps) {
      check(r.duration_s > 0, key + ".ramps", "duration_s must be > 0");
    }
  };
  checkDof(s.motion.pivot_x_deg, "motion.pivot_x_deg");
  checkDof(s.motion.pivot_y_deg, "motion.pivot_y_deg");
  checkDof(s.motion.roll_deg, "motion.roll_deg");
  checkDof(s.motion.insertion_m, "motion.insertion_m");
  check(s.motion.insertion_m.mean > 0.02 && s.motion.insertion_m.mean < 0.2,
        "motion.insertion_m.mean", "must be in (2, 20) cm");
  check(std::abs(s.motion.tilt_deg) <= 60, "motion.tilt_deg", "must be within ±60 deg");
}

void validateSensors(const Scenario& s, const Check& check) {
  check(s.imu.rate_hz >= 10 && s.imu.rate_hz <= 2000, "imu.rate_hz", "must be in [10, 2000] Hz");
  check(s.imu.mag_rate_hz > 0 && s.imu.mag_rate_hz <= s.imu.rate_hz, "imu.mag_rate_hz",
        "must be in (0, imu.rate_hz]");
  check(!s.imu.boards.empty() && s.imu.boards.size() <= 4, "imu.boards", "needs 1 to 4 boards");
  for (const auto& b : s.imu.boards) {
    check(b.accel_scale > 0.5 && b.accel_scale < 2, "imu.boards.accel_scale", "must be in (0.5, 2)");
    check(b.mag_scale > 0.5 && b.mag_scale < 2, "imu.boards.mag_scale", "must be in (0.5, 2)");
    check(std::abs(b.time_offset_s) < 2, "imu.boards.time_offset_s", "must be within ±2 s");
    check(b.gyro_noise_density >= 0 && b.accel_noise_density >= 0 && b.mag_noise_ut >= 0 &&
              b.gyro_random_walk >= 0 && b.accel_random_walk >= 0,
          "imu.boards", "noise figures must be >= 0");
  }
  check(s.ir.rate_hz > 0 && s.ir.rate_hz <= 1000, "ir.rate_hz", "must be in (0, 1000] Hz");
  check(s.ir.noise_m >= 0 && s.ir.noise_rad >= 0, "ir.noise_m", "noise must be >= 0");
}

void validateScene(const Scenario& s, const Check& check) {
  for (double a : s.scene.cavity_axes_m) {
    check(a >= 0.05 && a <= 0.5, "scene.cavity_axes_m", "semi-axes must be in [5, 50] cm");
  }
  check(s.scene.organs >= 0 && s.scene.organs <= 16, "scene.organs", "must be in [0, 16]");
  check(s.scene.texture_size >= 64 && s.scene.texture_size <= 4096 &&
            (s.scene.texture_size & (s.scene.texture_size - 1)) == 0,
        "scene.texture_size", "must be a power of two in [64, 4096]");
  check(s.scene.field_ut > 0 && s.scene.field_ut < 1000, "scene.field_ut", "must be in (0, 1000) µT");
  const BoardOptions& bo = s.scene.board;
  const bool no_board = bo.squares[0] == 0 && bo.squares[1] == 0;
  check(no_board || (bo.squares[0] >= 3 && bo.squares[1] >= 3 && bo.squares[0] <= 40 &&
                     bo.squares[1] <= 40),
        "scene.board.squares", "must be [0, 0] (no board) or 3..40 columns and rows");
  check(bo.square_m >= 0.0005 && bo.square_m <= 0.1, "scene.board.square_m",
        "must be in [0.5, 100] mm");
  check(bo.margin_m >= 0 && bo.margin_m <= 0.1, "scene.board.margin_m", "must be in [0, 100] mm");
}

void validateDisturbances(const Scenario& s, const Check& check) {
  const auto& d = s.disturbances;
  check(d.instruments >= 0 && d.instruments <= 4, "disturbances.instruments", "must be in [0, 4]");
  for (const auto& o : d.occlusions) {
    check(o.duration_s > 0 && o.start_s >= 0, "disturbances.occlusions",
          "start_s must be >= 0 and duration_s > 0");
  }
  for (const auto& o : d.smoke) {
    check(o.duration_s > 0 && o.start_s >= 0 && o.density >= 0 && o.density <= 1,
          "disturbances.smoke", "needs start_s >= 0, duration_s > 0, density in [0, 1]");
  }
  check(d.breathing_amplitude_m >= 0 && d.breathing_amplitude_m <= 0.02,
        "disturbances.breathing_amplitude_m", "must be in [0, 20] mm");
  check(d.breathing_freq_hz > 0 && d.breathing_freq_hz <= 2, "disturbances.breathing_freq_hz",
        "must be in (0, 2] Hz");
  check(d.breathing_phase_rad >= 0 && d.breathing_phase_rad <= 2 * M_PI,
        "disturbances.breathing_phase_rad", "must be in [0, 2 pi]");
}

void validateRender(const Scenario& s, const Check& check) {
  const auto& r = s.render;
  check(r.noise_sigma >= 0 && r.noise_sigma <= 50, "render.noise_sigma", "must be in [0, 50]");
  check(r.vignetting >= 0 && r.vignetting <= 1, "render.vignetting", "must be in [0, 1]");
  check(r.specular >= 0 && r.specular <= 4, "render.specular", "must be in [0, 4]");
  check(r.brightness > 0 && r.brightness <= 4, "render.brightness", "must be in (0, 4]");
  check(r.motion_blur_samples >= 1 && r.motion_blur_samples <= 16, "render.motion_blur_samples",
        "must be in [1, 16]");
}

/// Range checks, each naming the key and where it was set, in the file's order of sections.
void validate(const Scenario& s, const std::map<std::string, std::string>& where) {
  const Check check{where};
  check(s.duration_s > 0 && s.duration_s <= 3600, "duration_s", "must be in (0, 3600] s");
  check(s.start_time_ns >= 0, "start_time_ns", "must be >= 0");
  validateCamera(s, check);
  validateMotion(s, check);
  validateSensors(s, check);
  validateScene(s, check);
  validateDisturbances(s, check);
  validateRender(s, check);
}

// A scenario file's text; anything but a regular file is refused before reading (a FIFO would
// block, /dev/zero never end, a directory read as empty). Throws InputError; false: no file.
bool readScenarioFile(const std::string& path, std::string* text) {
  constexpr off_t kMaxBytes = 16 << 20;
  const int fd = open(path.c_str(), O_RDONLY | O_NONBLOCK | O_CLOEXEC);
  if (fd < 0 && errno == ENOENT) return false;
  if (fd < 0) throw InputError("'" + shorten(path) + "': cannot open: " + std::strerror(errno));
  struct stat st {};
  const char* bad = nullptr;
  if (fstat(fd, &st) != 0 || S_ISDIR(st.st_mode)) {
    bad = "not a regular file (a directory)";
  } else if (!S_ISREG(st.st_mode)) {
    bad = "not a regular file";
  } else if (st.st_size > kMaxBytes) {
    bad = "larger than 16 MiB: not a scenario";
  }
  text->assign(bad ? 0 : static_cast<size_t>(st.st_size), '\0');
  size_t got = 0;
  while (got < text->size()) {
    const ssize_t n = read(fd, text->data() + got, text->size() - got);
    if (n < 0 && errno == EINTR) continue;
    if (n <= 0) {
      if (n < 0) bad = "cannot read";
      break;
    }
    got += static_cast<size_t>(n);
  }
  close(fd);
  if (bad) throw InputError("'" + shorten(path) + "': " + bad);
  text->resize(got);
  return true;
}

YAML::Node parseYaml(const std::string& text, const std::string& origin) {
  try {
    YAML::Node n = YAML::Load(text);
    if (n.IsNull()) return YAML::Node(YAML::NodeType::Map);
    return n;
  } catch (const YAML::ParserException& e) {
    throw InputError(where(origin, e.mark.line + 1) + ": " + e.msg);
  }
}

}  // namespace

std::vector<std::string> builtinScenarioNames() {
  std::vector<std::string> names;
  for (const auto& kv : builtinScenarioTexts()) names.push_back(kv.first);
  return names;
}

Scenario parseScenario(const std::string& yaml, const std::string& origin,
                       const std::vector<std::string>& overrides) {
  Scenario s;
  std::map<std::string, std::string> where_set;
  Reader(origin, &where_set).readStruct(parseYaml(yaml, origin), "", s);
  for (const std::string& o : overrides) {
    const auto eq = o.find('=');
    const std::string origin_o = "--set " + shorten(o);
    if (eq == std::string::npos || eq == 0) {
      throw InputError(origin_o + ": expected key.path=value");
    }
    // Build {a: {b: {c: value}}} and read it over what we have.
    const std::string key = o.substr(0, eq);
    YAML::Node value = parseYaml(o.substr(eq + 1), origin_o);
    std::vector<std::string> parts;
    std::stringstream ks(key);
    for (std::string p; std::getline(ks, p, '.');) parts.push_back(p);
    // yaml-cpp's Node::operator= assigns content, so nest with reset().
    YAML::Node root;
    root.reset(value);
    for (size_t i = parts.size(); i-- > 0;) {
      YAML::Node m(YAML::NodeType::Map);
      m[parts[i]] = root;
      root.reset(m);
    }
    Reader(origin_o, &where_set).readStruct(root, "", s);
  }
  validate(s, where_set);
  return s;
}

Scenario loadScenario(const std::string& name_or_path, const std::vector<std::string>& overrides) {
  const auto& builtin = builtinScenarioTexts();
  auto it = builtin.find(name_or_path);
  if (it != builtin.end()) {
    return parseScenario(it->second, "config/scenarios/" + it->first + ".yaml", overrides);
  }
  std::string text;
  if (!readScenarioFile(name_or_path, &text)) {
    std::string names;
    for (const auto& kv : builtin) names += (names.empty() ? "" : ", ") + kv.first;
    throw InputError("unknown scenario '" + shorten(name_or_path) +
                     "' (not a file; built-in: " + names + ")");
  }
  return parseScenario(text, shorten(name_or_path), overrides);
}

std::string scenarioToYaml(const Scenario& s) {
  YAML::Emitter e;
  Scenario copy = s;
  Writer w(e);
  e << YAML::BeginMap;
  visit(w, copy);
  e << YAML::EndMap;
  return std::string(e.c_str()) + "\n";
}

}  // namespace trocar
