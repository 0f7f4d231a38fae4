// trocar replay: runs the odometry as fast as it can over a recorded or simulated sequence.
#include "core/odometry/replay.h"

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <string>

#include "core/io/calibration.h"
#include "core/io/euroc.h"
#include "core/odometry/odometry.h"
#include "core/odometry/odometry_options_yaml.h"
#include "core/util/error.h"
#include "core/util/yaml_file.h"
#include "tools/trocar/args.h"
#include "tools/trocar/commands.h"
#include "tools/trocar/debug_view_writer.h"
#include "tools/trocar/replay_options.h"

namespace trocar::cli {

/// Odometry options from a YAML file of flat keys (core/odometry/odometry_options_yaml.h),
/// read as strictly as trocard's configuration.
void loadOdometryOptions(const std::string& path, OdometryOptions* o) {
  applyOdometryOptions(loadYamlDocument(path, "file of odometry options"), path, "", o);
}

namespace {
constexpr double kRadToDeg = 180.0 / M_PI;

double percentileOf(std::vector<double> v, double p) {
  if (v.empty()) return 0;
  std::sort(v.begin(), v.end());
  return v[std::min(v.size() - 1, static_cast<size_t>(p * (v.size() - 1) + 0.5))];
}

void printWindows(const ReplaySummary& r) {
  const KeyframeOptimizerStats& w = r.windows;
  std::printf("  windows: %llu solved of %llu (%llu discarded%s%s), %llu keyframes\n",
              static_cast<unsigned long long>(w.solved), static_cast<unsigned long long>(w.windows),
              static_cast<unsigned long long>(w.discarded),
              w.last_why.empty() ? "" : ", last: ", w.last_why.c_str(),
              static_cast<unsigned long long>(w.keyframes));
  std::printf("  solve: median %.1f ms, p99 %.1f ms, max %.1f ms\n", percentileOf(w.solve_ms, 0.5),
              percentileOf(w.solve_ms, 0.99), percentileOf(w.solve_ms, 1.0));
  std::printf("  largest correction: %.3f mm, %.3f deg\n", r.largest_correction_mm,
              r.largest_correction_deg);
  const WindowOptions& o = r.solver;
  const double used[kResidualTypeCount] = {o.var_pivot, o.var_gravity, o.var_field,
                                           o.var_reprojection, o.var_gyro};
  for (int t = 0; t < kResidualTypeCount; ++t)
    std::printf("  %-13s Var used %.3g, residuals' robust variance %.3g\n",
                toString(static_cast<ResidualType>(t)), used[t], r.variance[t]);
  for (size_t b = 0; b < r.gyro_bias.size(); ++b)
    std::printf("  gyro bias, board %zu: %.4f %.4f %.4f deg/s\n", b, r.gyro_bias[b].x() * kRadToDeg,
                r.gyro_bias[b].y() * kRadToDeg, r.gyro_bias[b].z() * kRadToDeg);
}
}  // namespace

ReplayRequest replayRequest(const Args& a) {
  ReplayRequest r;
  OdometryOptions& opt = r.options;
  if (a.has("config")) loadOdometryOptions(a.get("config"), &opt);
  const bool full = a.has("variant") && a.get("variant") == "full";
  const bool adaptive = a.has("variant") && a.get("variant") == "full-adaptive";
  if (full || adaptive) {
    opt.variant = Variant::kV4;
    opt.optimise = true;
    // full-adaptive switches the adaptive weights on; full keeps what --config says.
    if (adaptive) opt.optimization.solver.adaptive_weights = true;
  } else if (a.has("variant")) {
    opt.variant = parseVariant(a.get("variant"));
  }
  if (a.has("calibration"))
    r.rig = std::make_unique<SequenceCalibration>(readCalibration(a.get("calibration")));
  r.streams = a.has("frames-only") ? ReplayStreams::kFramesOnly
              : a.has("no-ir")     ? ReplayStreams::kWithoutIr
                                   : ReplayStreams::kAll;
  return r;
}

std::string ReplayRequest::name() const {
  return !options.optimise                              ? toString(options.variant)
         : options.optimization.solver.adaptive_weights ? "full-adaptive"
                                                        : "full";
}

const char* const kReplayOptionsUsage =
    "--frames-only: leave out the IMU, magnetometer and IR streams, as trocard's live source\n"
    "sees a rig of cameras alone (with V2: the same estimates as trocard on that rig).\n"
    "--no-ir: leave out the IR tracker only, as trocard's live source with its MetaMotion\n"
    "boards sees the rig (V4 starts from gravity, the magnetic field and a nominal depth).\n"
    "--variant full: V4 with the paper's windowed optimisation run after every keyframe and\n"
    "its corrections fed back (landmarks, pose, gyro bias); deterministic.\n"
    "--variant full-adaptive: full with each residual type's variance estimated from the\n"
    "windows' residuals instead of the paper's Table II.\n"
    "--calibration FILE: run with this rig calibration (trocar-calibration-1, e.g. from\n"
    "`trocar calibrate`) instead of the sequence's own mav0/trocar.yaml; as many boards.\n";

int replay(int argc, char** argv) {
  const Args a(argc, argv, 2, {"out", "variant", "config", "calibration", "debug-view"},
               {"quiet", "help", "frames-only", "no-ir"});
  if (a.has("help") || a.positional().size() != 1 || !a.has("out")) {
    std::fprintf(
        a.has("help") ? stdout : stderr,
        "usage: trocar replay SEQUENCE_DIR --out traj.tum [--variant "
        "V1|V2|V3|V4|full|full-adaptive] [--config FILE] [--calibration FILE] "
        "[--frames-only | --no-ir] [--debug-view view.mp4|view.avi|DIR] [--quiet]\n\n"
        "Runs the odometry over a EuRoC-layout sequence as fast as it can; writes the TUM\n"
        "trajectory and, beside it, <out stem>.status.csv "
        "(t_ns,status,quality,tracked,trocar,rejection: why vision did not support the "
        "pose).\n%s"
        "--debug-view OUT: the paper's debug view of every frame (as `trocar view`).\n",
        kReplayOptionsUsage);
    return a.has("help") ? 0 : 2;
  }
  const ReplayRequest q = replayRequest(a);
  const std::string seq = a.positional()[0];
  std::unique_ptr<DebugViewWriter> view;
  if (a.has("debug-view")) {
    const SequenceCalibration calib = q.rig ? *q.rig : EurocReader(seq).calibration();
    view = std::make_unique<DebugViewWriter>(calib, a.get("debug-view"), DebugViewRange{});
  }
  const ReplaySummary r =
      replaySequence(seq, q.options, a.get("out"), q.streams, 2, q.rig.get(), view.get());
  const int drawn = view ? view->finish() : 0;
  if (!a.has("quiet")) {
    std::printf("replay %s: %lld frames (", q.name().c_str(), static_cast<long long>(r.frames));
    bool first = true;
    for (const auto& [k, n] : r.status_counts)
      std::printf("%s%s %d", first ? "" : ", ", k.c_str(), n), first = false;
    std::printf(")\n  per frame: median %.2f ms, p99 %.2f ms\n  wrote %s and %s\n", r.median_ms,
                r.p99_ms, r.tum_path.c_str(), r.status_path.c_str());
    if (view) std::printf("  debug view: %d frames to %s\n", drawn, a.get("debug-view").c_str());
    if (r.optimised) printWindows(r);
  }
  return 0;
}

}  // namespace trocar::cli
