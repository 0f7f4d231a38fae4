#include "core/odometry/odometry_options_yaml.h"

#include <type_traits>
#include <utility>

#include "core/util/error.h"

namespace trocar {
namespace {

// The key table, for a mutable or a const OdometryOptions (O deduces the constness).
template <class O, class D = std::conditional_t<std::is_const_v<O>, const double, double>>
std::vector<std::pair<const char*, D*>> numberFields(O* o) {
  return {
      {"keyframe_max_interval_s", &o->keyframe_max_interval_s},
      {"keyframe_max_rotation_deg", &o->keyframe_max_rotation_deg},
      {"ransac_px", &o->ransac_px},
      {"sanity_rotation_deg", &o->sanity_rotation_deg},
      {"sanity_pivot_m", &o->sanity_pivot_m},
      {"max_rms_px", &o->max_rms_px},
      {"attitude_blend", &o->attitude_blend},
      {"attitude_gain", &o->attitude_gain},
      {"initial_insertion_m", &o->initial_insertion_m},
      {"lk.fb_max_px", &o->lk.fb_max_px},
      {"stereo.epipolar_max", &o->stereo.epipolar_max},
      {"stereo.ratio", &o->stereo.ratio},
      {"refine.sigma_px", &o->refine.sigma_px},
      {"refine.huber", &o->refine.huber},
      {"refine.sigma_pivot_m", &o->refine.sigma_pivot_m},
      {"refine.sigma_rot_rad", &o->refine.sigma_rot_rad},
      {"trocar.min_eigenvalue", &o->trocar.min_eigenvalue},
      {"trocar.max_rms_m", &o->trocar.max_rms_m},
  };
}

template <class O, class I = std::conditional_t<std::is_const_v<O>, const int, int>>
std::vector<std::pair<const char*, I*>> intFields(O* o) {
  return {
      {"min_inliers", &o->min_inliers},
      {"keyframe_min_tracked", &o->keyframe_min_tracked},
      {"max_landmarks", &o->max_landmarks},
      {"ransac_iterations", &o->ransac_iterations},
      {"lk.window", &o->lk.window},
      {"lk.levels", &o->lk.levels},
      {"stereo.max_features", &o->stereo.max_features},
      {"stereo.max_hamming", &o->stereo.max_hamming},
      {"trocar.min_lines", &o->trocar.min_lines},
  };
}

template <class O, class B = std::conditional_t<std::is_const_v<O>, const bool, bool>>
std::vector<std::pair<const char*, B*>> boolFields(O* o) {
  return {
      {"gyro_attitude", &o->gyro_attitude},
  };
}

template <class T>
T* find(const std::vector<std::pair<const char*, T*>>& table, const std::string& key) {
  for (const auto& [k, p] : table)
    if (key == k) return p;
  return nullptr;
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
  const auto num = numberFields(o);
  const auto ints = intFields(o);
  const auto bools = boolFields(o);
  for (const auto& kv : map) {
    const int line = kv.first.Mark().line + 1;
    std::string key;
    try {
      key = kv.first.as<std::string>();
    } catch (const YAML::Exception&) {
      throw InputError(where(file, line) + ": expected a plain key");
    }
    try {
      if (key == "variant") {
        try {
          o->variant = parseVariant(kv.second.as<std::string>());
        } catch (const InputError& e) {  // parseVariant knows neither file nor line
          throw InputError(where(file, line, key_prefix + key) + ": " + e.what());
        }
      } else if (double* d = find(num, key)) {
        *d = kv.second.as<double>();
      } else if (int* i = find(ints, key)) {
        *i = kv.second.as<int>();
      } else if (bool* b = find(bools, key)) {
        *b = kv.second.as<bool>();
      } else {
        throw InputError(where(file, line, key_prefix + key) + ": unknown option");
      }
    } catch (const YAML::Exception&) {
      throw InputError(where(file, line, key_prefix + key) + ": wrong type");
    }
  }
}

std::vector<std::string> odometryOptionsDiff(const OdometryOptions& a, const OdometryOptions& b) {
  std::vector<std::string> out;
  if (a.variant != b.variant) out.push_back("variant");
  const auto na = numberFields(&a), nb = numberFields(&b);
  for (size_t k = 0; k < na.size(); ++k)
    if (*na[k].second != *nb[k].second) out.push_back(na[k].first);
  const auto ia = intFields(&a), ib = intFields(&b);
  for (size_t k = 0; k < ia.size(); ++k)
    if (*ia[k].second != *ib[k].second) out.push_back(ia[k].first);
  const auto ba = boolFields(&a), bb = boolFields(&b);
  for (size_t k = 0; k < ba.size(); ++k)
    if (*ba[k].second != *bb[k].second) out.push_back(ba[k].first);
  return out;
}

std::vector<std::string> odometryOptionKeys() {
  OdometryOptions o;
  std::vector<std::string> keys = {"variant"};
  for (const auto& [k, p] : numberFields(&o)) keys.push_back(k);
  for (const auto& [k, p] : intFields(&o)) keys.push_back(k);
  for (const auto& [k, p] : boolFields(&o)) keys.push_back(k);
  return keys;
}

}  // namespace trocar
