// The window solve (core/optimization/window_optimizer.h), one core: 10 keyframes, ~180
// landmarks seen by both eyes (the synthetic window of the tests), poses, landmarks and two
// boards' biases free. Issue 10's target: median <= 20 ms.
#include <benchmark/benchmark.h>

#include "core/optimization/window_optimizer.h"
#include "tests/support/synthetic_window.h"

namespace trocar {
namespace {

void BM_WindowSolve10(benchmark::State& state) {
  testing_support::SyntheticWindow s;
  s.perturb();
  WindowOptions o;
  o.threads = 1;
  const WindowOptimizer optimizer(s.rig, s.constraint, o);
  int observations = static_cast<int>(s.w.observations.size());
  int iterations = 0;
  for (auto _ : state) {
    const WindowResult r = optimizer.process(s.w);
    iterations = r.iterations;
    benchmark::DoNotOptimize(r.T_c_w.data());
  }
  state.counters["observations"] = observations;
  state.counters["landmarks"] = static_cast<double>(s.w.landmarks.size());
  state.counters["solver_iterations"] = iterations;
}
BENCHMARK(BM_WindowSolve10)
    ->Unit(benchmark::kMillisecond)
    ->Repetitions(5)
    ->ReportAggregatesOnly(true);

}  // namespace
}  // namespace trocar
