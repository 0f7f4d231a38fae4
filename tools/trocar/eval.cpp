// trocar eval: accuracy of an estimated trajectory (TUM) against a sequence's ground truth,
// with the odometry's status if it is beside the estimate; table or JSON, optional figures.
#include <cmath>
#include <cstdio>
#include <filesystem>
#include <string>
#include <vector>

#include "core/eval/metrics.h"
#include "core/eval/plots.h"
#include "core/eval/trajectory.h"
#include "core/util/error.h"
#include "tools/trocar/args.h"
#include "tools/trocar/commands.h"

namespace trocar::cli {

namespace {
constexpr const char* kHelp =
    "usage: trocar eval --gt SEQUENCE_DIR --est TRAJ.tum [options]\n\n"
    "Compares an estimated trajectory (TUM: t[s] tx ty tz qx qy qz qw, T_w_c0) with the\n"
    "sequence's exact ground truth, pairing poses whose stamps agree within 1 ms. Errors are\n"
    "in the world frame w (trocar and gravity), so the ATE is unaligned; the aligned ATE\n"
    "removes the best SE(3) first. Formulas: core/eval/metrics.h.\n\n"
    "  --gt DIR          EuRoC-layout sequence with ground truth\n"
    "  --est FILE        estimated trajectory (TUM)\n"
    "  --status FILE     the odometry's status (default: NAME.status.csv beside NAME.tum,\n"
    "                    e.g. traj.status.csv, if it exists)\n"
    "  --rpe-delta S     time between the poses of an RPE pair (default 1)\n"
    "  --plot DIR        write DIR/trajectory.png and DIR/errors.png\n"
    "  --json            print one JSON object instead of the table\n";

std::string num(double v, const char* f = "%.3f") {
  if (!std::isfinite(v)) return "n/a";
  char buf[64];
  std::snprintf(buf, sizeof buf, f, v);
  return buf;
}
}  // namespace

int eval(int argc, char** argv) {
  const Args a(argc, argv, 2, {"gt", "est", "status", "rpe-delta", "plot"}, {"json", "help"});
  if (a.has("help")) {
    std::fputs(kHelp, stdout);
    return 0;
  }
  if (!a.positional().empty()) throw InputError("unexpected argument '" + a.positional()[0] + "'");
  if (!a.has("gt")) throw InputError("--gt SEQUENCE_DIR is required");
  if (!a.has("est")) throw InputError("--est TRAJ.tum is required");
  EvalOptions options;
  options.rpe_delta_s = a.number("rpe-delta", options.rpe_delta_s);
  options.occluded_ns = occlusionsOf(a.get("gt"));
  if (!(options.rpe_delta_s > 0) || !std::isfinite(options.rpe_delta_s)) {
    throw InputError("--rpe-delta: must be a positive number of seconds");
  }

  const std::string est_path = a.get("est");
  std::string status_path = a.get("status");
  if (status_path.empty()) {
    std::filesystem::path p(est_path);
    p.replace_extension(".status.csv");
    if (std::filesystem::exists(p)) status_path = p.string();
  }

  const Trajectory gt = readGroundTruth(a.get("gt"));
  const Trajectory est = readTum(est_path);
  std::vector<FrameStatus> status;
  if (!status_path.empty()) status = readStatus(status_path);
  const std::vector<FrameStatus>* st = status_path.empty() ? nullptr : &status;
  const EvalResult r = evaluate(gt, est, st, options);
  if (r.frames == 0) {
    throw InputError(est_path + ": no pose matches a ground-truth stamp of " + a.get("gt") +
                     " within 1 ms (" + std::to_string(est.size()) + " poses, " +
                     std::to_string(gt.size()) + " ground-truth frames)");
  }
  if (a.has("plot")) {
    writePlots(a.get("plot"), gt, est, r, st,
               std::filesystem::path(est_path).filename().string() + " vs " +
                   std::filesystem::path(a.get("gt")).filename().string());
  }

  if (a.has("json")) {
    std::printf("%s\n", toJson(r).c_str());
    return 0;
  }
  std::printf("estimate     %s\n", est_path.c_str());
  std::printf("ground truth %s\n", a.get("gt").c_str());
  std::printf("status       %s\n", status_path.empty() ? "(none)" : status_path.c_str());
  std::printf("frames       %d matched (%d estimated, %d ground truth)\n", r.frames, r.est_poses,
              r.gt_poses);
  std::printf("ATE          rmse %s mm   median %s mm   max %s mm   (world frame, unaligned)\n",
              num(r.ate_rmse_mm).c_str(), num(r.ate_median_mm).c_str(), num(r.ate_max_mm).c_str());
  std::printf("ATE aligned  rmse %s mm   (after the best SE(3))\n",
              num(r.ate_aligned_rmse_mm).c_str());
  std::printf("rotation     rmse %s deg\n", num(r.rot_rmse_deg).c_str());
  const std::string rpe = "RPE " + num(r.rpe_delta_s, "%g") + " s";
  std::printf("%-12s %s mm   %s deg   (rmse over %d pairs)\n", rpe.c_str(),
              num(r.rpe_trans_mm).c_str(), num(r.rpe_rot_deg).c_str(), r.rpe_pairs);
  if (st) {
    std::printf("tracking     %s %% of %d frames; max error while tracking %s\n",
                num(r.tracked_fraction * 100, "%.1f").c_str(), r.status_rows,
                r.max_tracking_error_mm < 0 ? "n/a (no tracking frame)"
                                            : (num(r.max_tracking_error_mm) + " mm").c_str());
    if (r.occluded_frames > 0)
      std::printf("             %s %% of the %d frames outside full occlusions\n",
                  num(r.tracked_fraction_visible * 100, "%.1f").c_str(),
                  r.status_rows - r.occluded_frames);
  }
  if (a.has("plot"))
    std::printf("plots        %s/{trajectory,errors}.png\n", a.get("plot").c_str());
  return 0;
}

}  // namespace trocar::cli
