#include "core/sim/clip.h"

#include <spdlog/spdlog.h>

#include <algorithm>

#include "core/sim/export.h"
#include "core/sim/scenario.h"
#include "core/sim/simulator.h"

namespace trocar {

SimClip::SimClip() = default;
SimClip::~SimClip() = default;
SimClip::SimClip(SimClip&&) noexcept = default;
SimClip& SimClip::operator=(SimClip&&) noexcept = default;

namespace {
void throwIfCancelled(const ClipSpec& c) {
  if (cancelRequested(c.cancel)) throw ClipCancelled();
}
}  // namespace

SimClip renderClip(const ClipSpec& c) {
  throwIfCancelled(c);
  std::vector<std::string> o = c.overrides;
  o.push_back("camera.width=" + std::to_string(c.width));
  o.push_back("camera.height=" + std::to_string(c.height));
  o.push_back("seed=" + std::to_string(c.seed));
  Scenario sc = loadScenario(c.scenario, o);
  // Only the clip is needed (plus a margin for the sensor events around its ends).
  sc.duration_s = std::min(sc.duration_s, c.seconds + 0.5);
  SimClip clip;
  clip.sim = std::make_unique<Simulator>(sc);
  clip.calib = calibrationOf(*clip.sim);
  const double rate = clip.calib.camera_rate_hz;
  const int n = std::max(
      2, std::min(static_cast<int>(c.seconds * rate), static_cast<int>(clip.sim->frameCount())));
  spdlog::info("simulator: rendering a {} s clip of '{}' at {}x{} ({} stereo frames)", n / rate,
               sc.name, c.width, c.height, n);
  clip.frames.resize(static_cast<size_t>(n));
  clip.tau.resize(static_cast<size_t>(n));
  for (int k = 0; k < n; ++k) {
    throwIfCancelled(c);  // a frame at 1080p is the longest a stop request waits
    clip.sim->renderFrame(k, clip.frames[static_cast<size_t>(k)]);
    clip.tau[static_cast<size_t>(k)] = clip.sim->frameTime(k);
  }
  return clip;
}

}  // namespace trocar
