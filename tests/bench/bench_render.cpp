// Rendering one 1080p stereo pair of the synthetic laparoscopy (target: < 50 ms on one core).
#include <benchmark/benchmark.h>

#include <chrono>
#include <cstdio>
#include <opencv2/core/utility.hpp>
#include <thread>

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

// How much two CPUs slow each other on vector arithmetic: the wall time of a throughput-bound
// loop run on two threads at once over its time alone. ~1.0 on two real cores; 1.2-1.5 where
// the two vCPUs are hyperthreads of one host core (seen 2026-12-21 on a VM whose lscpu said one
// thread per core), and then every helper:1 and two-eye figure gains that much less.
// 64 independent chains (no latency bound); one function, so both measurements run the same
// code (an inlined copy may be compiled differently).
[[gnu::noinline]] void contentionWork() {
  float a[64];
  for (int i = 0; i < 64; ++i) a[i] = static_cast<float>(i) * 1e-3f;
  for (int r = 0; r < 40'000'000; ++r)
    for (float& x : a) x = x * 0.9999f + 0.0001f;
  float sum = 0;
  for (float x : a) sum += x;
  benchmark::DoNotOptimize(sum);
}

double cpuPairContention() {
  const auto seconds = [](auto&& f) {
    const auto t0 = std::chrono::steady_clock::now();
    f();
    return std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
  };
  contentionWork();  // warm-up (frequency, page faults)
  const double alone = seconds(contentionWork);
  const double both = seconds([] {
    std::thread other(contentionWork);
    contentionWork();
    other.join();
  });
  return both / alone;
}

// One core, as the odometry thread gets in the daemon: OpenCV's own thread pool would borrow
// the second core and make the per-stage figures incomparable.
int main(int argc, char** argv) {
  cv::setNumThreads(1);
  char contention[32];
  std::snprintf(contention, sizeof contention, "%.2f", cpuPairContention());
  benchmark::AddCustomContext("cpu_pair_contention", contention);
  benchmark::Initialize(&argc, argv);
  if (benchmark::ReportUnrecognizedArguments(argc, argv)) return 1;
  benchmark::RunSpecifiedBenchmarks();
  benchmark::Shutdown();
  return 0;
}
