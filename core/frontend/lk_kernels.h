#pragma once
// Internal to core/frontend/lk_tracker*.cpp: the per-point Lucas-Kanade kernel, compiled once
// for the baseline instruction set and once for AVX2+FMA (lk_tracker_avx2.cpp), chosen at run
// time. Plain C types only across the boundary: inline functions of Eigen or the standard
// library compiled with AVX2 could be merged by the linker into baseline code (ODR) and fault
// on a CPU without it.
#include <cstddef>
#include <cstdint>

namespace trocar::lk {

inline constexpr int kMaxWindow = 31;
inline constexpr int kMaxLevels = 7;

/// A pyramid level: origin is pixel (0, 0); `pad` replicated pixels exist around it.
struct LevelView {
  const uint8_t* origin;
  int w, h, pad;
  ptrdiff_t stride;
};

struct TrackParams {
  int iterations;
  float epsilon, coarse_epsilon, min_contrast, min_eig, min_ncc;
};

/// Tracks (x0, y0) (tracked-level pixels) of pyramid `from` into `to` (levels + 1 views each,
/// [0] the tracked level); (*fx, *fy) the initial flow in, the result out.
using TrackFn = bool (*)(const LevelView* from, const LevelView* to, int levels, float x0,
                         float y0, float* fx, float* fy, const TrackParams& p);

inline constexpr int kWindows = (kMaxWindow - 5) / 2 + 1;
/// One function per odd window 5..kMaxWindow, index (window - 5) / 2.
struct TrackTable {
  TrackFn f[kWindows];
};

const TrackFn* trackTableBaseline();
/// nullptr when this build has no AVX2 kernel.
const TrackFn* trackTableAvx2();

}  // namespace trocar::lk
