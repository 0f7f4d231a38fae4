// trocar replay: runs the odometry as fast as it can over a recorded or simulated sequence.
#include "core/odometry/replay.h"

#include <cstdio>
#include <string>

#include "core/odometry/odometry.h"
#include "core/odometry/odometry_options_yaml.h"
#include "core/util/error.h"
#include "core/util/yaml_file.h"
#include "tools/trocar/args.h"
#include "tools/trocar/commands.h"

namespace trocar::cli {

/// Odometry options from a YAML file of flat keys (core/odometry/odometry_options_yaml.h),
/// read as strictly as trocard's configuration.
void loadOdometryOptions(const std::string& path, OdometryOptions* o) {
  applyOdometryOptions(loadYamlDocument(path, "file of odometry options"), path, "", o);
}

int replay(int argc, char** argv) {
  const Args a(argc, argv, 2, {"out", "variant", "config"}, {"quiet", "help", "frames-only", "no-ir"});
  if (a.has("help") || a.positional().size() != 1 || !a.has("out")) {
    std::fputs(
        "usage: trocar replay SEQUENCE_DIR --out traj.tum [--variant V1|V2|V3|V4] [--config FILE] "
        "[--frames-only | --no-ir] [--quiet]\n\n"
        "Runs the odometry over a EuRoC-layout sequence as fast as it can; writes the TUM\n"
        "trajectory and, beside it, <out stem>.status.csv "
        "(t_ns,status,quality,tracked,trocar,rejection: why vision did not support the pose).\n"
        "--frames-only: leave out the IMU, magnetometer and IR streams, as trocard's live source\n"
        "sees a rig of cameras alone (with V2: the same estimates as trocard on that rig).\n"
        "--no-ir: leave out the IR tracker only, as trocard's live source with its MetaMotion\n"
        "boards sees the rig (V4 starts from gravity, the magnetic field and a nominal depth).\n",
        a.has("help") ? stdout : stderr);
    return a.has("help") ? 0 : 2;
  }
  OdometryOptions opt;
  if (a.has("config")) loadOdometryOptions(a.get("config"), &opt);
  if (a.has("variant")) opt.variant = parseVariant(a.get("variant"));
  const ReplaySummary r =
      replaySequence(a.positional()[0], opt, a.get("out"),
                     a.has("frames-only") ? ReplayStreams::kFramesOnly
                     : a.has("no-ir")     ? ReplayStreams::kWithoutIr
                                          : ReplayStreams::kAll);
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
