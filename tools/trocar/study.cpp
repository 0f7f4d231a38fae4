// trocar study variants: the paper's Fig. 4 as numbers — V1..V4 on one simulated sequence,
// and `full` (V4 with the windowed optimisation fed back), `full-adaptive` (its weights
// estimated online).
#include <cstdio>
#include <filesystem>
#include <string>
#include <vector>

#include "core/eval/metrics.h"
#include "core/eval/plots.h"
#include "core/eval/trajectory.h"
#include "core/odometry/replay.h"
#include "core/sim/export.h"
#include "core/sim/scenario.h"
#include "core/util/error.h"
#include "core/util/progress.h"
#include "tools/trocar/args.h"
#include "tools/trocar/commands.h"

namespace trocar::cli {

namespace {
constexpr const char* kHelp =
    "usage: trocar study variants --scenario NAME|FILE [options]\n\n"
    "Simulates one sequence, runs the odometry variants V1..V4 of the paper (Table tab_fig4) and\n"
    "full (V4 with the windowed optimisation, §IV-C, fed back) over\n"
    "it and prints their errors against the exact ground truth; plots per variant and together.\n\n"
    "  --scenario NAME|FILE  (default sweep)    --seconds S   --resolution WxH   --seed N\n"
    "  --set KEY=VALUE       scenario override  --config FILE odometry options\n"
    "  --out DIR             (default study-<scenario>-<seed>)   --json   --quiet\n";
}  // namespace

int study(int argc, char** argv) {
  if (argc < 3 || std::string(argv[2]) != "variants") {
    std::fputs(kHelp, argc >= 3 && std::string(argv[2]) == "--help" ? stdout : stderr);
    return argc >= 3 && std::string(argv[2]) == "--help" ? 0 : 2;
  }
  const Args a(argc, argv, 3, {"scenario", "seconds", "resolution", "seed", "out", "config"},
               {"json", "quiet", "help"}, {"set"});
  if (a.has("help")) {
    std::fputs(kHelp, stdout);
    return 0;
  }
  const std::vector<std::string> overrides = scenarioOverrides(a);
  const Scenario sc = loadScenario(a.get("scenario", "sweep"), overrides);
  OdometryOptions base;
  if (a.has("config")) loadOdometryOptions(a.get("config"), &base);
  const std::string out = a.get("out", "study-" + sc.name + "-" + std::to_string(sc.seed));
  std::filesystem::create_directories(out);
  const std::string seq = out + "/sequence";
  {
    Progress p("simulate " + sc.name, static_cast<int64_t>(sc.duration_s * sc.camera.rate_hz),
               a.has("quiet"));
    simulateToEuroc(sc, seq, true, &p);
  }
  const Trajectory gt = readGroundTruth(seq);
  std::vector<std::string> names;
  std::vector<EvalResult> results;
  // The paper's four variants, then `full`: V4 with the windowed optimisation fed back.
  for (int k = 0; k < 6; ++k) {
    const bool full = k >= 4;
    OdometryOptions o = base;
    o.variant = full ? Variant::kV4 : static_cast<Variant>(k);
    o.optimise = full;
    o.optimization.solver.adaptive_weights = k == 5;
    const std::string name = k == 5 ? "full-adaptive" : full ? "full" : toString(o.variant);
    const ReplaySummary r = replaySequence(seq, o, out + "/" + name + ".tum");
    const Trajectory est = readTum(r.tum_path);
    const std::vector<FrameStatus> status = readStatus(r.status_path);
    EvalOptions eo;
    eo.occluded_ns = occlusionsOf(seq);
    results.push_back(evaluate(gt, est, &status, eo));
    names.push_back(name);
    writePlots(out + "/" + name, gt, est, results.back(), &status, sc.name + " " + name);
  }
  writeVariantsPlot(out + "/variants.png", gt, names, results, "variants on " + sc.name);
  if (a.has("json")) {
    std::printf("{");
    for (size_t k = 0; k < names.size(); ++k) {
      std::printf("%s\"%s\": %s", k ? ", " : "", names[k].c_str(), toJson(results[k]).c_str());
    }
    std::printf("}\n");
    return 0;
  }
  std::printf(
      "variants on %s (seed %llu, %.0f s, %dx%d) — paper Table tab_fig4:\n"
      "  V1 gyro only | V2 LK/PnP only | V3 both, trocar given | V4 both, trocar online\n\n",
      sc.name.c_str(), static_cast<unsigned long long>(sc.seed), sc.duration_s, sc.camera.width,
      sc.camera.height);
  std::printf(
      "  variant  ATE mm  aligned mm  rot deg  RPE/1s mm  RPE deg  tracked  (visible)  worst "
      "tracking mm\n");
  for (size_t k = 0; k < names.size(); ++k) {
    const EvalResult& r = results[k];
    std::printf("  %-7s %7.2f %11.2f %8.2f %10.2f %8.2f %8.3f %10.3f %19.2f\n", names[k].c_str(),
                r.ate_rmse_mm, r.ate_aligned_rmse_mm, r.rot_rmse_deg, r.rpe_trans_mm, r.rpe_rot_deg,
                r.tracked_fraction, r.tracked_fraction_visible, r.max_tracking_error_mm);
  }
  std::printf(
      "\n  plots: %s/variants.png and %s/{V1..V4,full,full-adaptive}/{trajectory,errors}.png\n",
      out.c_str(), out.c_str());
  return 0;
}

}  // namespace trocar::cli
