#pragma once
// Trajectories and odometry status on disk, for evaluation (`trocar eval`).
//   TUM:    `t[s] tx ty tz qx qy qz qw` per line, T_w_c (camera c0 in the world w, which is
//           fixed by the trocar and gravity; docs/sequence-format.md), `#` comments.
//   status: `#t_ns,status,quality,tracked,p_w_trocar_x,p_w_trocar_y,p_w_trocar_z`, written by
//           `trocar replay` beside its `traj.tum` as `traj.status.csv`.
// Readers are strict: every malformed line is an InputError naming file and line.
#include <Eigen/Core>
#include <cstdint>
#include <string>
#include <vector>

#include "core/geometry/se3.h"

namespace trocar {

/// Poses T_w_c at strictly increasing stamps (t_ns[i] belongs to T_w_c[i]).
struct Trajectory {
  std::vector<int64_t> t_ns;
  std::vector<SE3d> T_w_c;
  size_t size() const { return t_ns.size(); }
  bool empty() const { return t_ns.empty(); }
};

/// Reads a TUM file. Stamps are parsed as text (integer and fraction part separately), so
/// `t` with up to 9 decimals maps to nanoseconds exactly; more decimals round to the nearest
/// ns. Errors (InputError, "file:line: ..."): not 8 fields, a stamp that is not a plain
/// non-negative decimal, a non-finite value, a stamp that does not increase, |q| off 1 by more
/// than 1e-3 (the quaternion is normalised otherwise).
Trajectory readTum(const std::string& path);

/// Writes a TUM file (tumLine: seconds with 9 decimals, shortest round-trip numbers), so
/// readTum(writeTum(x)) gives back x's stamps exactly and its poses to the last bit of q's
/// normalisation. Throws InputError if the file cannot be written.
void writeTum(const std::string& path, const Trajectory& traj);

/// Exact T_w_c0 at every frame of a EuRoC-layout sequence (EurocReader::nextGroundTruth).
/// Throws InputError if the sequence has no ground truth.
Trajectory readGroundTruth(const std::string& sequence_dir);

/// One row of the odometry's status file.
struct FrameStatus {
  int64_t t_ns = 0;
  std::string status;  ///< initialising | tracking | degraded | lost
  double quality = 0;  ///< the odometry's quality figure; NaN if it has none for this frame
  int tracked = 0;     ///< landmarks tracked in this frame
  Eigen::Vector3d p_w_trocar = Eigen::Vector3d::Zero();  ///< trocar estimate (NaN if none yet)
  std::string rejection;  ///< why vision did not support the pose ("" if it did; 8th column)
};

/// Reads a status file. Errors (InputError, "file:line: ..."): not 7 or 8 fields, an unknown
/// rejection, a stamp that is
/// not an integer or does not increase, an unknown status, `tracked` not a non-negative
/// integer, a value that is not a number, or infinite (NaN is allowed for quality and
/// p_w_trocar, which are unknown before the odometry has them).
std::vector<FrameStatus> readStatus(const std::string& path);

}  // namespace trocar
