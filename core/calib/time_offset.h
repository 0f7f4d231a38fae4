#pragma once
// The time offset of a sensor against a reference (the cameras) from how fast each turns: the
// paper's §V and Fig. 2, matching angular velocities over time. The angular speed over an
// interval is the same in every frame, so neither the extrinsics nor the world frame enter.
//
// With intervals [a_j, b_j] between stamps of the slower track (`window_ns` or more apart),
// for an offset δ
//   θ_ref,j(δ) = ∠ R_ref(a_j)ᵀ R_ref(b_j),   θ_s,j(δ) = ∠ R_s(a_j + δ)ᵀ R_s(b_j + δ)
// (the reference's interval shifted by −δ instead when the sensor is the slower one), and
//   f(δ) = 1/n Σ_j ((θ_ref,j − θ_s,j) / (b_j − a_j))²,   δ̂ = argmin f
// over a grid of `step_ns`, then golden-section search between the grid's neighbours of its
// best point, to 1 µs. Then, near it, the velocity vectors themselves: with R solved at each δ
// (Kabsch: the rotation from the reference's frame to the sensor's),
//   g(δ) = min_R 1/n Σ_j |ω_s,j(δ) − R ω_ref,j|²,   ω = log(R(a)ᵀ R(b)) / (b − a),
// which is sharper, the directions changing where the speed does not. When both tracks are
// attitudes (camera and IR tracker), an optional third stage matches the attitudes themselves,
//   h(δ) = min_{X,Y} 1/n Σ_j ∠(X R_ref(s_j − δ) Y, R_s(s_j))²,
// X between the two worlds and Y = R_ref_s: each pose counts once, not twice over a window's
// length, which for a noisy tracker on a slow scope is several times sharper. Sensor stamp =
// reference stamp + δ̂ at the same instant, which is the calibration's `time_offset_ns` (stamp =
// true time + offset) when the reference is the camera. The intervals are the ones both tracks
// cover at every δ tried, so f compares the same sums.
#include <cmath>
#include <cstdint>
#include <vector>

#include "core/calib/rotation_track.h"

namespace trocar {

struct TimeOffsetOptions {
  int64_t guess_ns = 0;             ///< the search is centred here
  int64_t search_ns = 500'000'000;  ///< offsets tried: guess ± this
  int64_t step_ns = 1'000'000;      ///< the grid's spacing
  /// Each interval spans this long at least, in whole periods of the slower track. An
  /// attitude's noise at the ends weighs less the longer it is; and where the ends fall between
  /// a noisy track's stamps, interpolation averages that noise by amounts that vary with δ (at
  /// 50 ms, a camera's 0.3 mrad moved an IR tracker's offset by 3.7 ms).
  int64_t window_ns = 100'000'000;
  /// The reference's attitudes are smoothed over ± this many stamps first
  /// (RotationTrack::smoothed). Where the sensor is the slower track the reference is read
  /// between its stamps, and its noise, unsmoothed, moved an IR tracker's offset by 1.5 ms
  /// (0.3 mrad per axis at 60 Hz); smoothed, by less than 0.01 ms.
  int smooth_half_width = 2;
  /// Stage 3 (both tracks attitudes). Off by default: against the cameras' attitudes from
  /// vision alone it was sharper on one 1080p sweep (IR 6.5 → 2.1 ms off) and worse on
  /// fast-lateral (0.3 → 6.8 ms off): vision's attitude errors move with the motion.
  bool match_attitudes = false;
  int min_intervals = 100;        ///< fewer covered at every offset: an error
  double min_speed_rad_s = 0.02;  ///< RMS angular speed below this: too little rotation
  /// The cost's median over the grid must be this many times its minimum: a flatter curve
  /// says the motion cannot tell offsets apart.
  double min_contrast = 2.0;
  /// A second valley this much (or less) above the best one and more than `valley_ns` away
  /// makes the offset ambiguous (periodic motion, or a search wider than the motion's period).
  double ambiguity_ratio = 1.5;
  int64_t valley_ns = 40'000'000;
};

struct TimeOffsetResult {
  int64_t offset_ns = 0;  ///< sensor stamp − reference stamp for the same instant
  double sigma_ns = 0;    ///< formal 1σ from the curvature (white residuals assumed)
  /// The rotation from the reference's frame to the sensor's that the velocities were matched
  /// with: R_i_c for a board against the cameras (its extrinsic rotation), R_m_c for a marker.
  SO3d R_s_ref;
  double residual_rms_rad_s = 0;   ///< RMS of |ω_s − R_s_ref ω_ref| at the offset
  /// Formal 1σ of R_s_ref about its worst axis (white residuals), and the motion's second
  /// direction against its first (eigenvalues of Σ ω ωᵀ): near 0, a turn about one axis only,
  /// and R_s_ref is not known about it.
  double rotation_sigma_rad = 0;
  double excitation = 0;
  int64_t speed_offset_ns = 0;     ///< stage 1's answer, from speeds alone
  int64_t velocity_offset_ns = 0;  ///< stage 2's, from velocities
  double attitude_rms_rad = NAN;   ///< stage 3 (both tracks attitudes): RMS angle at the offset
  double speed_sigma_ns = 0;
  double contrast = 0;         ///< stage 1: median of f over the grid / its minimum
  double speed_rms_rad_s = 0;  ///< RMS angular speed over the intervals (the slower track's)
  int intervals = 0;
  std::vector<double> grid_offset_s, grid_cost;  ///< stage 1's f over the grid, for the plot
};

/// The angular speeds of both tracks over the intervals, at offset `offset_ns`: what the plot
/// of Fig. 2 shows (times in s of the interval's middle on the reference clock).
struct SpeedSeries {
  std::vector<double> t_s, reference_rad_s, sensor_rad_s;
};

/// Throws InputError saying why when the offset cannot be told: fewer than `min_intervals`
/// covered, too little rotation, a flat cost, the best offset at the edge of the search, or
/// two valleys alike.
TimeOffsetResult estimateTimeOffset(const RotationTrack& reference, const RotationTrack& sensor,
                                    const TimeOffsetOptions& options);

SpeedSeries angularSpeeds(const RotationTrack& reference, const RotationTrack& sensor,
                          const TimeOffsetOptions& options, int64_t offset_ns);

}  // namespace trocar
