// trocar replay: runs the odometry as fast as it can over a recorded or simulated sequence.
#include "core/odometry/replay.h"

#include <yaml-cpp/yaml.h>

#include <cstdio>
#include <map>
#include <string>

#include "core/odometry/odometry.h"
#include "core/util/error.h"
#include "tools/trocar/args.h"
#include "tools/trocar/commands.h"

namespace trocar::cli {

/// Odometry options from YAML: flat keys (`min_inliers: 30`, `lk.window: 25`, ...); unknown
/// keys and wrong types are errors naming file, line and key.
void loadOdometryOptions(const std::string& path, OdometryOptions* o) {
  std::map<std::string, double*> num = {
      {"keyframe_max_interval_s", &o->keyframe_max_interval_s},
      {"keyframe_max_rotation_deg", &o->keyframe_max_rotation_deg},
      {"ransac_px", &o->ransac_px},
      {"sanity_rotation_deg", &o->sanity_rotation_deg},
      {"sanity_pivot_m", &o->sanity_pivot_m},
      {"max_rms_px", &o->max_rms_px},
      {"attitude_blend", &o->attitude_blend},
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
  std::map<std::string, int*> ints = {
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
  YAML::Node root;
  try {
    root = YAML::LoadFile(path);
  } catch (const YAML::BadFile&) {
    throw InputError(path + ": cannot open");
  } catch (const YAML::ParserException& e) {
    throw InputError(where(path, e.mark.line + 1) + ": " + e.msg);
  }
  if (root.IsNull()) return;
  if (!root.IsMap()) throw InputError(path + ": expected a map of option: value");
  for (const auto& kv : root) {
    const std::string key = kv.first.as<std::string>();
    const int line = kv.first.Mark().line + 1;
    try {
      if (key == "variant") {
        o->variant = parseVariant(kv.second.as<std::string>());
      } else if (num.count(key)) {
        *num[key] = kv.second.as<double>();
      } else if (ints.count(key)) {
        *ints[key] = kv.second.as<int>();
      } else {
        throw InputError(where(path, line, key) + ": unknown option");
      }
    } catch (const YAML::Exception&) {
      throw InputError(where(path, line, key) + ": wrong type");
    }
  }
}

int replay(int argc, char** argv) {
  const Args a(argc, argv, 2, {"out", "variant", "config"}, {"quiet", "help"});
  if (a.has("help") || a.positional().size() != 1 || !a.has("out")) {
    std::fputs(
        "usage: trocar replay SEQUENCE_DIR --out traj.tum [--variant V1|V2|V3|V4] [--config FILE] "
        "[--quiet]\n\n"
        "Runs the odometry over a EuRoC-layout sequence as fast as it can; writes the TUM\n"
        "trajectory and, beside it, <out stem>.status.csv (t_ns,status,quality,tracked,trocar).\n",
        a.has("help") ? stdout : stderr);
    return a.has("help") ? 0 : 2;
  }
  OdometryOptions opt;
  if (a.has("config")) loadOdometryOptions(a.get("config"), &opt);
  if (a.has("variant")) opt.variant = parseVariant(a.get("variant"));
  const ReplaySummary r = replaySequence(a.positional()[0], opt, a.get("out"));
  if (!a.has("quiet")) {
    std::printf("replay %s: %lld frames (", toString(opt.variant),
                static_cast<long long>(r.frames));
    bool first = true;
    for (const auto& [k, n] : r.status_counts)
      std::printf("%s%s %d", first ? "" : ", ", k.c_str(), n), first = false;
    std::printf(")\n  per frame: median %.2f ms, p99 %.2f ms\n  wrote %s and %s\n", r.median_ms,
                r.p99_ms, r.tum_path.c_str(), r.status_path.c_str());
  }
  return 0;
}

}  // namespace trocar::cli
