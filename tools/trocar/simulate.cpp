// trocar simulate: a synthetic laparoscopy sequence with exact ground truth, EuRoC layout.
#include <atomic>
#include <csignal>
#include <cstdio>
#include <string>
#include <vector>

#include "core/sim/export.h"
#include "core/sim/scenario.h"
#include "core/util/error.h"
#include "core/util/progress.h"
#include "tools/trocar/args.h"
#include "tools/trocar/commands.h"

namespace trocar::cli {

namespace {
std::atomic<bool> g_stop{false};
void onSignal(int) { g_stop = true; }

constexpr const char* kHelp =
    "usage: trocar simulate --scenario NAME|FILE --out DIR [options]\n\n"
    "Writes a deterministic synthetic sequence (same scenario + seed -> same bytes) in the\n"
    "EuRoC/ASL layout with exact ground truth. Scenario keys: docs/scenarios.md.\n\n"
    "  --scenario NAME|FILE  built-in scenario or a YAML file (default: sweep)\n"
    "  --out DIR             output directory (refused if it exists, unless --force)\n"
    "  --seconds S           duration (duration_s)\n"
    "  --resolution WxH      image size (camera.width, camera.height)\n"
    "  --rate HZ             frame rate (camera.rate_hz)\n"
    "  --seed N              random seed (seed)\n"
    "  --set KEY=VALUE       override any scenario key, e.g. --set render.noise_sigma=3\n"
    "  --force               replace an existing DIR\n"
    "  --quiet               no progress line\n"
    "  --list                list the built-in scenarios\n";
}  // namespace

int simulate(int argc, char** argv) {
  const Args a(argc, argv, 2, {"scenario", "out", "seconds", "resolution", "rate", "seed"},
               {"force", "quiet", "list", "help"}, {"set"});
  if (a.has("help")) {
    std::fputs(kHelp, stdout);
    return 0;
  }
  if (a.has("list")) {
    for (const std::string& n : builtinScenarioNames()) {
      const Scenario s = loadScenario(n);
      std::printf("%-14s %s\n", n.c_str(), s.description.c_str());
    }
    return 0;
  }
  if (!a.positional().empty()) throw InputError("unexpected argument '" + a.positional()[0] + "'");
  if (!a.has("out")) throw InputError("--out DIR is required");
  const std::vector<std::string> overrides = scenarioOverrides(a);
  const Scenario sc = loadScenario(a.get("scenario", "sweep"), overrides);

  std::signal(SIGINT, onSignal);
  std::signal(SIGTERM, onSignal);
  const int64_t frames = static_cast<int64_t>(sc.duration_s * sc.camera.rate_hz);
  Progress progress("simulate " + sc.name, frames, a.has("quiet"));
  const std::string out = a.get("out");
  const SimulationSummary s = simulateToEuroc(sc, out, a.has("force"), &progress, &g_stop);

  std::printf("sequence     %s\n", out.c_str());
  std::printf("scenario     %s (seed %llu): %s\n", sc.name.c_str(),
              static_cast<unsigned long long>(sc.seed), sc.description.c_str());
  std::printf("camera       %dx%d stereo @ %.0f Hz, %.0f deg hfov, baseline %.1f mm, scope %s\n",
              sc.camera.width, sc.camera.height, sc.camera.rate_hz, sc.camera.hfov_deg,
              sc.camera.baseline_m * 1e3, sc.scope.type.c_str());
  std::printf(
      "duration     %.2f s: %lld frame pairs, %lld IMU samples (%zu boards @ %.0f Hz), "
      "%lld magnetometer, %lld IR poses\n",
      s.duration_s, static_cast<long long>(s.frames), static_cast<long long>(s.imu_samples),
      sc.imu.boards.size(), sc.imu.rate_hz, static_cast<long long>(s.mag_samples),
      static_cast<long long>(s.ir_poses));
  std::printf(
      "motion       rotation speed median %.1f deg/s, max %.1f deg/s; insertion %.1f-%.1f cm\n",
      s.median_rot_speed_dps, s.max_rot_speed_dps, s.min_insertion_m * 100,
      s.max_insertion_m * 100);
  std::printf("tissue       distance along the optical axis %.1f-%.1f cm (median %.1f cm)\n",
              s.min_tissue_m * 100, s.max_tissue_m * 100, s.median_tissue_m * 100);
  std::printf(
      "disturbance  %lld occluded frames, %lld smoky frames, %d instruments, breathing %.1f mm\n",
      static_cast<long long>(s.occluded_frames), static_cast<long long>(s.smoky_frames),
      sc.disturbances.instruments, sc.disturbances.breathing_amplitude_m * 1e3);
  std::printf("written      %.1f MB in %.1f s (rendering %.1f ms per stereo pair)\n",
              static_cast<double>(s.bytes) / 1e6, s.wall_s, s.render_ms_per_pair);
  return 0;
}

}  // namespace trocar::cli
