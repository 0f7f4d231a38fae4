// trocar study residuals | gamma: the paper's weighting studies (§VI-C Table II, §VI-D Fig. 6)
// on one simulated sequence, with the windowed optimisation run as `full` runs it.
#include <algorithm>
#include <cmath>
#include <cstdio>
#include <limits>
#include <sstream>
#include <string>
#include <vector>

#include "core/eval/plots.h"
#include "core/eval/study_plots.h"
#include "core/eval/trajectory.h"
#include "core/optimization/keyframe_optimizer.h"
#include "core/util/error.h"
#include "tools/trocar/study_setup.h"

namespace trocar::cli {

namespace {

const std::vector<std::string> kOptions = {"scenario", "seconds", "resolution", "seed",
                                           "out",      "config",  "variant"};

// Table II of the paper (its real data): expectation and variance per type, in our order.
constexpr double kTable2Mean[kResidualTypeCount] = {0.0511, 0.0235, -0.2730, 1.6263, 0.0003};

double table2Variance(ResidualType t) {
  const WindowOptions w;
  const double v[kResidualTypeCount] = {w.var_pivot, w.var_gravity, w.var_field, w.var_reprojection,
                                        w.var_gyro};
  return v[static_cast<int>(t)];
}

/// --variant V3|V4 with the optimisation on.
OdometryOptions optimised(const OdometryOptions& base, const Args& a, const char* fallback) {
  OdometryOptions o = base;
  o.variant = parseVariant(a.get("variant", fallback));
  if (o.variant != Variant::kV3 && o.variant != Variant::kV4)
    throw InputError("--variant: the optimisation runs on V3 or V4, not " + a.get("variant"));
  o.optimise = true;
  return o;
}

std::string sequenceLine(const StudySetup& s) {
  const Scenario& sc = s.scenario;
  char buf[200];
  std::snprintf(buf, sizeof buf, "%s (seed %llu, %.0f s, %dx%d)", sc.name.c_str(),
                static_cast<unsigned long long>(sc.seed), sc.duration_s, sc.camera.width,
                sc.camera.height);
  return buf;
}

double robustVariance(std::vector<float> v) {
  if (v.empty()) return 0;
  for (float& x : v) x = std::abs(x);
  const auto mid = v.begin() + static_cast<std::ptrdiff_t>(v.size() / 2);
  std::nth_element(v.begin(), mid, v.end());
  const double sigma = 1.4826 * *mid;
  return sigma * sigma;
}

constexpr const char* kResidualsHelp =
    "usage: trocar study residuals --scenario NAME|FILE [--variant V3|V4] [options]\n\n"
    "The paper's Table II on a simulated sequence: the expectation, variance and unit of each\n"
    "residual type's components, at the windows' inputs (the odometry's keyframes, as the\n"
    "paper ran Algorithm 1) and at their solutions, with `full`'s windowed optimisation\n"
    "(default V4). Writes <out>/residuals.png (histograms) beside the sequence.\n"
    "  --scenario NAME|FILE  (default sweep)    --seconds S   --resolution WxH   --seed N\n"
    "  --set KEY=VALUE       scenario override  --config FILE odometry options\n"
    "  --out DIR             (default study-residuals-<scenario>-<seed>)   --json   --quiet\n";

constexpr const char* kGammaHelp =
    "usage: trocar study gamma --scenario NAME|FILE [--values 0,0.1,...,1] [--variant V3|V4]\n\n"
    "The paper's Fig. 6: for each γ (gyroscope γ against reprojection 1 - γ) the windowed\n"
    "optimisation's errors over time and the mean cost difference Δf of one window per\n"
    "residual type (the normalised cost ½Σ‖r/(N√Var)‖² after minus before, β taken out so\n"
    "that the types compare across γ). Default V3, as the paper's figure.\n"
    "Writes <out>/gamma-errors.png, <out>/gamma-cost.png and a trajectory per γ.\n"
    "  --values LIST         γ values in [0, 1], comma-separated (default 0,0.1,...,1)\n"
    "  --scenario NAME|FILE  (default sweep)    --seconds S   --resolution WxH   --seed N\n"
    "  --set KEY=VALUE       scenario override  --config FILE odometry options\n"
    "  --out DIR             (default study-gamma-<scenario>-<seed>)   --json   --quiet\n";

std::vector<double> parseValues(const std::string& text) {
  std::vector<double> v;
  std::stringstream ss(text);
  std::string item;
  while (std::getline(ss, item, ',')) {
    char* end = nullptr;
    const double g = std::strtod(item.c_str(), &end);
    if (item.empty() || end == item.c_str() || *end != '\0' || !(g >= 0 && g <= 1))
      throw InputError("--values: '" + item + "' is not a γ in [0, 1]");
    v.push_back(g);
  }
  if (v.empty()) throw InputError("--values: no value given");
  std::sort(v.begin(), v.end());
  v.erase(std::unique(v.begin(), v.end()), v.end());
  return v;
}

}  // namespace

int studyResiduals(int argc, char** argv) {
  const Args a(argc, argv, 3, kOptions, {"json", "quiet", "help"}, {"set"});
  if (a.has("help")) {
    std::fputs(kResidualsHelp, stdout);
    return 0;
  }
  optimised({}, a, "V4");  // a bad --variant is refused before the simulation
  const StudySetup setup = prepareStudy(a, "residuals");
  OdometryOptions o = optimised(setup.base, a, "V4");
  o.optimization.solver.keep_residuals = true;
  ReplaySummary r;
  const EvalResult e = runStudyVariant(setup, o, "full", false, &r);
  std::vector<HistogramPanel> panels;
  for (int t = 0; t < kResidualTypeCount; ++t) {
    const ResidualTotals& s = r.windows.residuals[t];
    panels.push_back({toString(ResidualType(t)), unitOf(ResidualType(t)), s.samples_before,
                      s.samples_after, table2Variance(ResidualType(t))});
  }
  writeHistogramPlot(setup.out + "/residuals.png", panels,
                     "residual statistics on " + sequenceLine(setup));
  if (a.has("json")) {
    std::printf("{\"windows\": %llu, \"solved\": %llu, \"types\": {",
                static_cast<unsigned long long>(r.windows.windows),
                static_cast<unsigned long long>(r.windows.solved));
    for (int t = 0; t < kResidualTypeCount; ++t) {
      const ResidualTotals& s = r.windows.residuals[t];
      std::printf(
          "%s\"%s\": {\"unit\": \"%s\", \"n\": %.0f, \"mean_before\": %.6g, \"var_before\": "
          "%.6g, \"mean_after\": %.6g, \"var_after\": %.6g, \"robust_var_after\": %.6g, "
          "\"table2_mean\": %.6g, \"table2_var\": %.6g}",
          t ? ", " : "", toString(ResidualType(t)), unitOf(ResidualType(t)), s.before.n,
          s.before.mean(), s.before.variance(), s.after.mean(), s.after.variance(),
          robustVariance(s.samples_after), kTable2Mean[t], table2Variance(ResidualType(t)));
    }
    std::printf("}, \"eval\": %s}\n", toJson(e).c_str());
    return 0;
  }
  std::printf(
      "residual statistics on %s, %s with the windowed optimisation: %llu of %llu "
      "windows solved\n(the paper's Table II; one component of r, without α)\n\n",
      sequenceLine(setup).c_str(), toString(o.variant),
      static_cast<unsigned long long>(r.windows.solved),
      static_cast<unsigned long long>(r.windows.windows));
  std::printf("  %-18s | %-19s | %-28s | %s\n", "", "Table II (paper)",
              "windows' inputs (odometry)", "windows' solutions");
  std::printf("  %-13s %-4s | %9s %9s | %9s %9s %8s | %9s %9s %11s\n", "type", "unit", "E[r]",
              "Var[r]", "E[r]", "Var[r]", "n", "E[r]", "Var[r]", "robust Var");
  for (int t = 0; t < kResidualTypeCount; ++t) {
    const ResidualTotals& s = r.windows.residuals[t];
    std::printf("  %-13s %-4s | %9.4g %9.4g | %9.4g %9.4g %8.0f | %9.4g %9.4g %11.4g\n",
                toString(ResidualType(t)), unitOf(ResidualType(t)), kTable2Mean[t],
                table2Variance(ResidualType(t)), s.before.mean(), s.before.variance(), s.before.n,
                s.after.mean(), s.after.variance(), robustVariance(s.samples_after));
  }
  std::printf("\n  ATE %.3f mm, rotation %.3f deg; histograms: %s/residuals.png\n", e.ate_rmse_mm,
              e.rot_rmse_deg, setup.out.c_str());
  return 0;
}

namespace {

// One replay per γ, and per residual type the mean cost difference of its windows (Fig. 6).
struct GammaSweep {
  std::vector<double> values;
  std::vector<std::string> names;
  std::vector<EvalResult> results;
  std::vector<ReplaySummary> runs;
  std::vector<Curve> delta_f;  ///< per residual type, one point per γ (NaN: no window)
};

GammaSweep sweepGamma(const StudySetup& setup, OdometryOptions o,
                      const std::vector<double>& values) {
  GammaSweep g;
  g.values = values;
  for (double v : values) {
    o.optimization.solver.gamma = v;
    char name[32];
    std::snprintf(name, sizeof name, "gamma-%.2f", v);
    g.runs.emplace_back();
    g.results.push_back(runStudyVariant(setup, o, name, false, &g.runs.back()));
    std::snprintf(name, sizeof name, "gamma %.2g", v);
    g.names.push_back(name);
  }
  for (int t = 0; t < kResidualTypeCount; ++t) {
    g.delta_f.push_back({toString(ResidualType(t)), {}});
    for (const ReplaySummary& r : g.runs) {
      const ResidualTotals& s = r.windows.residuals[t];
      g.delta_f.back().y.push_back(s.windows ? s.meanDeltaF()
                                             : std::numeric_limits<double>::quiet_NaN());
    }
  }
  return g;
}

void printGammaJson(const GammaSweep& g) {
  std::printf("{");
  for (size_t k = 0; k < g.values.size(); ++k) {
    std::printf("%s\"%.4g\": {\"eval\": %s, \"windows\": %llu, \"solved\": %llu, \"delta_f\": {",
                k ? ", " : "", g.values[k], toJson(g.results[k]).c_str(),
                static_cast<unsigned long long>(g.runs[k].windows.windows),
                static_cast<unsigned long long>(g.runs[k].windows.solved));
    for (int t = 0; t < kResidualTypeCount; ++t) {
      const double d = g.delta_f[t].y[k];
      if (std::isfinite(d))
        std::printf("%s\"%s\": %.6g", t ? ", " : "", toString(ResidualType(t)), d);
      else
        std::printf("%s\"%s\": null", t ? ", " : "", toString(ResidualType(t)));
    }
    std::printf("}}");
  }
  std::printf("}\n");
}

void printGammaTable(const GammaSweep& g, const std::string& what, const std::string& out) {
  std::printf(
      "gamma on %s\n(mean Δf of one window per type: normalised cost after - before; "
      "-: the type is off at that γ)\n\n",
      what.c_str());
  std::printf("  %5s %8s %8s %9s %8s |", "gamma", "ATE mm", "rot deg", "RPE mm", "solved");
  for (int t = 0; t < kResidualTypeCount; ++t) std::printf(" %13s", toString(ResidualType(t)));
  std::printf("\n");
  for (size_t k = 0; k < g.values.size(); ++k) {
    const EvalResult& e = g.results[k];
    std::printf("  %5.2f %8.3f %8.3f %9.3f %4llu/%-3llu |", g.values[k], e.ate_rmse_mm,
                e.rot_rmse_deg, e.rpe_trans_mm,
                static_cast<unsigned long long>(g.runs[k].windows.solved),
                static_cast<unsigned long long>(g.runs[k].windows.windows));
    for (int t = 0; t < kResidualTypeCount; ++t) {
      const double d = g.delta_f[t].y[k];
      if (std::isfinite(d))
        std::printf(" %13.4g", d);
      else
        std::printf(" %13s", "-");
    }
    std::printf("\n");
  }
  std::printf("\n  plots: %s/gamma-errors.png, %s/gamma-cost.png\n", out.c_str(), out.c_str());
}

}  // namespace

int studyGamma(int argc, char** argv) {
  std::vector<std::string> options = kOptions;
  options.push_back("values");
  const Args a(argc, argv, 3, options, {"json", "quiet", "help"}, {"set"});
  if (a.has("help")) {
    std::fputs(kGammaHelp, stdout);
    return 0;
  }
  const std::vector<double> values =
      parseValues(a.get("values", "0,0.1,0.2,0.3,0.4,0.5,0.6,0.7,0.8,0.9,1"));
  optimised({}, a, "V3");  // a bad --variant is refused before the simulation
  const StudySetup setup = prepareStudy(a, "gamma");
  const Trajectory gt = readGroundTruth(setup.sequence);
  const OdometryOptions o = optimised(setup.base, a, "V3");
  const GammaSweep g = sweepGamma(setup, o, values);
  const std::string what = std::string(toString(o.variant)) +
                           " with the windowed optimisation on " + sequenceLine(setup);
  writeVariantsPlot(setup.out + "/gamma-errors.png", gt, g.names, g.results, "gamma: " + what);
  writeCurvesPlot(setup.out + "/gamma-cost.png", values, g.delta_f,
                  "gamma (gyroscope) = 1 - beta of reprojection", "mean cost difference per window",
                  "gamma: " + what,
                  "normalised cost after minus before one window's solve, per residual type "
                  "(negative: that type was minimised)");
  if (a.has("json"))
    printGammaJson(g);
  else
    printGammaTable(g, what, setup.out);
  return 0;
}

}  // namespace trocar::cli
