// trocar study variants: the paper's Fig. 4 as numbers — V1..V4 on one simulated sequence,
// and `full` (V4 with the windowed optimisation fed back), `full-adaptive` (its weights
// estimated online). `study residuals` and `study gamma` are in study_weights.cpp.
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
#include "tools/trocar/study_setup.h"

namespace trocar::cli {

namespace {
constexpr const char* kHelp =
    "usage: trocar study variants|residuals|gamma --scenario NAME|FILE [options]\n\n"
    "  variants   V1..V4 of the paper (Table tab_fig4), full (V4 with the windowed\n"
    "             optimisation, §IV-C, fed back) and full-adaptive: errors and plots\n"
    "  residuals  each residual type's expectation and variance (the paper's Table II)\n"
    "  gamma      errors over time and the mean cost difference per type for each γ (Fig. 6)\n\n"
    "Each simulates one sequence and runs the odometry over it against the exact ground truth.\n"
    "  --scenario NAME|FILE  (default sweep)    --seconds S   --resolution WxH   --seed N\n"
    "  --set KEY=VALUE       scenario override  --config FILE odometry options\n"
    "  --out DIR             (default study-<kind>-<scenario>-<seed>)   --json   --quiet\n"
    "`trocar study residuals --help`, `trocar study gamma --help`: their own options.\n";

int studyVariants(int argc, char** argv);
}  // namespace

int study(int argc, char** argv) {
  const std::string kind = argc >= 3 ? argv[2] : "";
  if (kind == "variants") return studyVariants(argc, argv);
  if (kind == "residuals") return studyResiduals(argc, argv);
  if (kind == "gamma") return studyGamma(argc, argv);
  const bool help = kind == "--help" || kind == "-h";
  if (!help && !kind.empty())
    std::fprintf(stderr, "trocar study: unknown study '%s'\n", kind.c_str());
  std::fputs(kHelp, help ? stdout : stderr);
  return help ? 0 : 2;
}

StudySetup prepareStudy(const Args& a, const std::string& kind) {
  StudySetup s;
  s.scenario = loadScenario(a.get("scenario", "sweep"), scenarioOverrides(a));
  if (a.has("config")) loadOdometryOptions(a.get("config"), &s.base);
  s.out =
      a.get("out", "study-" + kind + "-" + s.scenario.name + "-" + std::to_string(s.scenario.seed));
  std::filesystem::create_directories(s.out);
  s.sequence = s.out + "/sequence";
  Progress p("simulate " + s.scenario.name,
             static_cast<int64_t>(s.scenario.duration_s * s.scenario.camera.rate_hz),
             a.has("quiet"));
  simulateToEuroc(s.scenario, s.sequence, true, &p);
  return s;
}

EvalResult runStudyVariant(const StudySetup& s, const OdometryOptions& o, const std::string& name,
                           bool plots, ReplaySummary* summary) {
  const ReplaySummary r = replaySequence(s.sequence, o, s.out + "/" + name + ".tum");
  const Trajectory gt = readGroundTruth(s.sequence);
  const Trajectory est = readTum(r.tum_path);
  const std::vector<FrameStatus> status = readStatus(r.status_path);
  EvalOptions eo;
  eo.occluded_ns = occlusionsOf(s.sequence);
  EvalResult e = evaluate(gt, est, &status, eo);
  if (plots) writePlots(s.out + "/" + name, gt, est, e, &status, s.scenario.name + " " + name);
  if (summary) *summary = r;
  return e;
}

namespace {

int studyVariants(int argc, char** argv) {
  const Args a(argc, argv, 3, {"scenario", "seconds", "resolution", "seed", "out", "config"},
               {"json", "quiet", "help"}, {"set"});
  if (a.has("help")) {
    std::fputs(kHelp, stdout);
    return 0;
  }
  const StudySetup setup = prepareStudy(a, "variants");
  const Scenario& sc = setup.scenario;
  const std::string& out = setup.out;
  const Trajectory gt = readGroundTruth(setup.sequence);
  std::vector<std::string> names;
  std::vector<EvalResult> results;
  // The paper's four variants, then `full`: V4 with the windowed optimisation fed back.
  for (int k = 0; k < 6; ++k) {
    const bool full = k >= 4;
    OdometryOptions o = setup.base;
    o.variant = full ? Variant::kV4 : static_cast<Variant>(k);
    o.optimise = full;
    o.optimization.solver.adaptive_weights = k == 5;
    names.push_back(k == 5 ? "full-adaptive" : full ? "full" : toString(o.variant));
    results.push_back(runStudyVariant(setup, o, names.back(), true));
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

}  // namespace
}  // namespace trocar::cli
