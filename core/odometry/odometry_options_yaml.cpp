#include "core/odometry/odometry_options_yaml.h"

#include <charconv>
#include <cmath>
#include <cstdio>
#include <map>
#include <type_traits>
#include <utility>

#include "core/util/error.h"

namespace trocar {
namespace {

// One key of the table: where its value lives and the values the code can run with.
template <class T>
struct Entry {
  const char* key;
  T* value;
  double lo, hi;
  bool odd = false;  ///< the code needs an odd value (a patch with a centre pixel)
};

// The key table, for a mutable or a const OdometryOptions (O deduces the constness). The
// ranges are what the code accepts (LkTracker throws outside lk.window/lk.levels), what keeps
// a divisor or a count meaningful, and what the real-time path affords.
template <class O, class D = std::conditional_t<std::is_const_v<O>, const double, double>>
std::vector<Entry<D>> numberFields(O* o) {
  return {
      {"keyframe_max_interval_s", &o->keyframe_max_interval_s, 0.01, 60},
      {"keyframe_max_rotation_deg", &o->keyframe_max_rotation_deg, 0.1, 90},
      {"ransac_px", &o->ransac_px, 0.1, 50},
      {"sanity_rotation_deg", &o->sanity_rotation_deg, 0.01, 45},
      {"sanity_pivot_m", &o->sanity_pivot_m, 1e-5, 0.1},
      {"max_rms_px", &o->max_rms_px, 0.1, 50},
      {"attitude_blend", &o->attitude_blend, 0, 1},   // a fraction of the way
      {"attitude_gain", &o->attitude_gain, 1e-6, 1},  // 1 / gain is a count of frames (an int)
      {"initial_insertion_m", &o->initial_insertion_m, 0, 0.5},
      {"ir_align_s", &o->ir_align_s, 0, 60},
      {"ir_settle_s", &o->ir_settle_s, 0, 60},
      {"insertion_rate_tau_s", &o->insertion_rate_tau_s, 0, 10},
      {"insertion_coast_s", &o->insertion_coast_s, 0, 60},
      {"lk.fb_max_px", &o->lk.fb_max_px, 0.01, 20},
      {"lk.epsilon", &o->lk.epsilon, 1e-4, 1},  // px: a convergence threshold
      {"lk.coarse_epsilon", &o->lk.coarse_epsilon, 1e-4, 1},
      {"stereo.epipolar_max", &o->stereo.epipolar_max, 1e-5, 0.1},
      {"stereo.ratio", &o->stereo.ratio, 0.1, 1},
      {"refine.sigma_px", &o->refine.sigma_px, 0.01, 100},  // divisors: never 0
      {"refine.huber", &o->refine.huber, 0.1, 100},
      {"refine.sigma_pivot_m", &o->refine.sigma_pivot_m, 1e-6, 0.1},
      {"refine.sigma_rot_rad", &o->refine.sigma_rot_rad, 1e-6, 1},
      {"trocar.min_eigenvalue", &o->trocar.min_eigenvalue, 0, 1},  // of A / N: ~ sin^2
      {"trocar.max_rms_m", &o->trocar.max_rms_m, 1e-5, 0.1},
      // The windowed optimisation: variances are divisors (never 0), γ a fraction.
      {"optimization.var_reprojection", &o->optimization.solver.var_reprojection, 1e-12, 1e6},
      {"optimization.var_gyro", &o->optimization.solver.var_gyro, 1e-12, 1e6},
      {"optimization.var_pivot", &o->optimization.solver.var_pivot, 1e-12, 1e6},
      {"optimization.var_gravity", &o->optimization.solver.var_gravity, 1e-12, 1e6},
      {"optimization.var_field", &o->optimization.solver.var_field, 1e-12, 1e6},
      {"optimization.gamma", &o->optimization.solver.gamma, 0, 1},
      {"optimization.huber_delta", &o->optimization.solver.huber_delta, 0.01, 100},
      {"optimization.gyro_random_walk", &o->optimization.solver.gyro_random_walk, 1e-9, 1},
      {"optimization.bias_prior_sigma", &o->optimization.window.bias_prior_sigma, 1e-6, 1e4},
      {"correction_resolution_deg", &o->correction_resolution_deg, 0, 10},
      {"bias_resolution_dps", &o->bias_resolution_dps, 0, 10},
      {"correction_resolution_mm", &o->correction_resolution_mm, 0, 100},
      {"optimization.adaptive_rate", &o->optimization.solver.adaptive_rate, 0.01, 1},
  };
}

template <class O, class I = std::conditional_t<std::is_const_v<O>, const int, int>>
std::vector<Entry<I>> intFields(O* o) {
  return {
      {"min_inliers", &o->min_inliers, 4, 2000},  // PnP needs 4 points
      {"keyframe_min_tracked", &o->keyframe_min_tracked, 0, 2000},
      // Sizes buffers reserved at start; each landmark is tracked in both eyes every frame
      // (~25 us: 200 took 5.3 ms at 1080p, docs/odometry.md), so 2000 is already far past a
      // 60 Hz frame on that machine.
      {"max_landmarks", &o->max_landmarks, 10, 2000},
      {"ransac_iterations", &o->ransac_iterations, 1, 1000},       // on the real-time thread
      {"lk.window", &o->lk.window, 5, 31, /*odd=*/true},           // LkTracker's kernels
      {"lk.levels", &o->lk.levels, 0, 6},                          // LkTracker's pyramid
      {"stereo.max_features", &o->stereo.max_features, 40, 5000},  // >= 1 per grid cell (8x5)
      {"stereo.max_hamming", &o->stereo.max_hamming, 0, 256},      // of 256 bits
      {"trocar.min_lines", &o->trocar.min_lines, 2, 200},          // the estimator keeps 200
      {"correction_frames", &o->correction_frames, 0, 600},        // 10 s at 60 Hz
      // A window needs two keyframes for a gyro interval; 50 is ~0.5 s of solving.
      {"optimization.window", &o->optimization.window.window, 2, 50},
      {"optimization.trigger", &o->optimization.window.trigger, 1, 50},
      {"optimization.max_iterations", &o->optimization.solver.max_iterations, 1, 100},
  };
}

template <class O, class B = std::conditional_t<std::is_const_v<O>, const bool, bool>>
std::vector<Entry<B>> boolFields(O* o) {
  return {
      {"gyro_attitude", &o->gyro_attitude, 0, 1},
      {"bias_attitude", &o->bias_attitude, 0, 1},
      {"optimization.enabled", &o->optimise, 0, 1},
      {"optimization.estimate_gyro_bias", &o->optimization.solver.estimate_gyro_bias, 0, 1},
      {"optimization.optimise_landmarks", &o->optimization.solver.optimise_landmarks, 0, 1},
      {"optimization.adaptive_weights", &o->optimization.solver.adaptive_weights, 0, 1},
      {"optimization.normalise_counts", &o->optimization.solver.normalise_counts, 0, 1},
      {"optimization.hold_oldest", &o->optimization.solver.hold_oldest, 0, 1},
      {"optimization.feedback_pose", &o->optimization.feedback_pose, 0, 1},
  };
}

template <class T>
const Entry<T>* entry(const std::vector<Entry<T>>& table, const std::string& key) {
  for (const Entry<T>& e : table)
    if (key == e.key) return &e;
  return nullptr;
}

std::string fmt(double v) {
  char b[32];
  std::snprintf(b, sizeof(b), "%g", v);
  return b;
}

std::string echo(const std::string& s) { return echoValue(s); }

// One option's value: plain (or core-schema tagged) scalars only, as the daemon's
// configuration reads them. A quoted or !!str-tagged "5" is a string, not a number.
class Value {
 public:
  Value(const YAML::Node& n, std::string at) : n_(n), at_(std::move(at)) {}
  [[noreturn]] void fail(const std::string& message) const {
    throw InputError(at_ + ": " + message);
  }
  bool tagged(const char* type) const {
    return n_.IsScalar() &&
           (n_.Tag() == "?" || n_.Tag() == std::string("tag:yaml.org,2002:") + type);
  }
  std::string shown() const {
    if (n_.IsNull()) return "nothing";
    if (n_.IsMap()) return "a map";
    if (n_.IsSequence()) return "a list";
    return (n_.Tag() == "?" ? "'" : "the string '") + echo(n_.Scalar()) + "'";
  }
  template <class T>
  void range(const Entry<T>& e, double v, const std::string& text) const {
    if (!(v >= e.lo && v <= e.hi))
      fail("out of range: " + echo(text) + " (expected " + fmt(e.lo) + ".." + fmt(e.hi) + ")");
  }
  /// Decimal only: yaml-cpp would take 0x1E as 30 and 017 as 15.
  int asInt(const Entry<int>& e) const {
    const std::string& s = n_.IsScalar() ? n_.Scalar() : std::string();
    long long v = 0;
    const auto [end, ec] = std::from_chars(s.data(), s.data() + s.size(), v);
    if (!tagged("int") || s.empty() || ec == std::errc::invalid_argument ||
        end != s.data() + s.size() || (s.size() > 1 && s[0] == '0') ||
        (s.size() > 2 && s[0] == '-' && s[1] == '0'))
      fail("wrong type: expected an integer, got " + shown());
    range(e, ec == std::errc::result_out_of_range ? -HUGE_VAL : static_cast<double>(v), s);
    if (e.odd && v % 2 == 0)
      fail("must be odd, got " + s + " (" + fmt(e.lo) + ".." + fmt(e.hi) + ")");
    return static_cast<int>(v);
  }
  double asDouble(const Entry<double>& e) const {
    double v = 0;
    if (!(tagged("float") || tagged("int")) || !YAML::convert<double>::decode(n_, v) ||
        !std::isfinite(v))
      fail("wrong type: expected a number, got " + shown());
    range(e, v, n_.Scalar());
    return v;
  }
  bool asBool() const {
    bool b = false;
    if (!tagged("bool") || !YAML::convert<bool>::decode(n_, b))
      fail("wrong type: expected true or false, got " + shown());
    return b;
  }

 private:
  YAML::Node n_;
  std::string at_;
};

// Options that contradict each other; blames the key given (the first named if both are).
void checkAgreement(const OdometryOptions& o, const std::map<std::string, int>& lines,
                    const std::string& file, const std::string& prefix) {
  const auto fail = [&](const std::string& key, const std::string& other, const std::string& m) {
    const std::string& blamed = lines.count(key) || !lines.count(other) ? key : other;
    throw InputError(where(file, lines.at(blamed), prefix + blamed) + ": " + m);
  };
  if (o.max_landmarks < o.min_inliers)
    fail("max_landmarks", "min_inliers",
         "max_landmarks " + std::to_string(o.max_landmarks) + " is below min_inliers " +
             std::to_string(o.min_inliers) + ": vision could never support a pose");
  if (o.keyframe_min_tracked > o.max_landmarks)
    fail("keyframe_min_tracked", "max_landmarks",
         "keyframe_min_tracked " + std::to_string(o.keyframe_min_tracked) +
             " is above max_landmarks " + std::to_string(o.max_landmarks) +
             ": every frame would be a keyframe");
  const WindowBuilderOptions& w = o.optimization.window;
  if (w.trigger > w.window)
    fail("optimization.trigger", "optimization.window",
         "optimization.trigger " + std::to_string(w.trigger) + " is above optimization.window " +
             std::to_string(w.window) + ": keyframes between windows would never be optimised");
}

}  // namespace

void applyOdometryOptions(const YAML::Node& map, const std::string& file,
                          const std::string& key_prefix, OdometryOptions* o) {
  if (map.IsNull()) return;
  if (!map.IsMap()) {
    if (key_prefix.empty()) throw InputError(file + ": expected a map of option: value");
    const std::string section = key_prefix.substr(0, key_prefix.size() - 1);  // drop the '.'
    throw InputError(where(file, map.Mark().line + 1, section) +
                     ": expected a map of option: value");
  }
  OdometryOptions next = *o;  // applied only once every key is good
  const auto num = numberFields(&next);
  const auto ints = intFields(&next);
  const auto bools = boolFields(&next);
  std::map<std::string, int> lines;  // key -> line, of the keys given
  for (const auto& kv : map) {
    const int line = kv.first.Mark().line + 1;
    if (!kv.first.IsScalar()) throw InputError(where(file, line) + ": expected a plain key");
    const std::string key = kv.first.Scalar();
    const std::string at = where(file, line, key_prefix + echo(key));
    if (!lines.emplace(key, line).second) throw InputError(at + ": duplicate key");
    const Value v(kv.second, at);
    if (key == "variant") {
      const bool text = v.tagged("str") || (kv.second.IsScalar() && kv.second.Tag() == "!");
      try {
        next.variant = parseVariant(text ? kv.second.Scalar() : std::string());
      } catch (const InputError&) {  // parseVariant knows neither file nor line
        const std::string got =
            kv.second.IsScalar() ? "'" + echo(kv.second.Scalar()) + "'" : v.shown();
        v.fail("unknown variant " + got + " (expected V1, V2, V3 or V4)");
      }
    } else if (const Entry<double>* d = entry(num, key)) {
      *d->value = v.asDouble(*d);
    } else if (const Entry<int>* i = entry(ints, key)) {
      *i->value = v.asInt(*i);
    } else if (const Entry<bool>* b = entry(bools, key)) {
      *b->value = v.asBool();
    } else {
      v.fail("unknown option");
    }
  }
  checkAgreement(next, lines, file, key_prefix);
  *o = next;
}

std::vector<std::string> odometryOptionsDiff(const OdometryOptions& a, const OdometryOptions& b) {
  std::vector<std::string> out;
  if (a.variant != b.variant) out.push_back("variant");
  const auto na = numberFields(&a), nb = numberFields(&b);
  for (size_t k = 0; k < na.size(); ++k)
    if (*na[k].value != *nb[k].value) out.push_back(na[k].key);
  const auto ia = intFields(&a), ib = intFields(&b);
  for (size_t k = 0; k < ia.size(); ++k)
    if (*ia[k].value != *ib[k].value) out.push_back(ia[k].key);
  const auto ba = boolFields(&a), bb = boolFields(&b);
  for (size_t k = 0; k < ba.size(); ++k)
    if (*ba[k].value != *bb[k].value) out.push_back(ba[k].key);
  return out;
}

std::vector<std::string> odometryOptionKeys() {
  OdometryOptions o;
  std::vector<std::string> keys = {"variant"};
  for (const auto& e : numberFields(&o)) keys.push_back(e.key);
  for (const auto& e : intFields(&o)) keys.push_back(e.key);
  for (const auto& e : boolFields(&o)) keys.push_back(e.key);
  return keys;
}

}  // namespace trocar
