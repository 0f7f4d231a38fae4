// Rendering one 1080p stereo pair of the synthetic laparoscopy (target: < 50 ms on one core).
#include <benchmark/benchmark.h>

#include <opencv2/core/utility.hpp>

#include "core/sim/scenario.h"
#include "core/sim/simulator.h"

namespace {

void renderScenario(benchmark::State& state, const char* scenario) {
  trocar::Scenario sc = trocar::loadScenario(scenario, {"duration_s=30"});
  trocar::Simulator sim(sc);
  trocar::StereoFrame frame;
  int64_t k = 0;
  for (auto _ : state) {
    sim.renderFrame(k, frame);
    benchmark::DoNotOptimize(frame.left.data);
    k = (k + 7) % sim.frameCount();
  }
  state.counters["pixels"] = 2.0 * sc.camera.width * sc.camera.height;
}

void BM_RenderStereo1080p_Sweep(benchmark::State& s) { renderScenario(s, "sweep"); }
void BM_RenderStereo1080p_Occlusion(benchmark::State& s) { renderScenario(s, "occlusion"); }
void BM_RenderStereo1080p_Smoke(benchmark::State& s) { renderScenario(s, "smoke"); }

BENCHMARK(BM_RenderStereo1080p_Sweep)->Unit(benchmark::kMillisecond)->MinTime(3.0);
BENCHMARK(BM_RenderStereo1080p_Occlusion)->Unit(benchmark::kMillisecond)->MinTime(3.0);
BENCHMARK(BM_RenderStereo1080p_Smoke)->Unit(benchmark::kMillisecond)->MinTime(3.0);

}  // namespace

// One core, as the odometry thread gets in the daemon: OpenCV's own thread pool would borrow
// the second core and make the per-stage figures incomparable.
int main(int argc, char** argv) {
  cv::setNumThreads(1);
  benchmark::Initialize(&argc, argv);
  if (benchmark::ReportUnrecognizedArguments(argc, argv)) return 1;
  benchmark::RunSpecifiedBenchmarks();
  benchmark::Shutdown();
  return 0;
}
