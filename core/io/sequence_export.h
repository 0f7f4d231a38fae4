#pragma once
// A copy of a sequence for tools that read the EuRoC/Kalibr files alone (docs/benchmark.md).
//
// Our sequences are what a rig records: each board's IMU and magnetometer samples stamped
// `time_offset_ns` late, the IR tracker's `ir_time_offset_ns` late (stamp = true time +
// offset, mav0/trocar.yaml), and raw readings that carry each board's biases and scale (the
// paper's model, core/models/imu_model.h). trocar reads both from trocar.yaml; a peer that
// ignores a camera-IMU offset, or takes imu.yaml's `model: calibrated` at its word, does not.
//   always:    every IMU, magnetometer and IR stamp moved back by its offset, so all streams
//              are on the cameras' clock; the calibration's offsets become 0.
//   corrected: every IMU and magnetometer reading with its board's calibrated biases and scale
//              taken out (ImuIntrinsics::correct*); the calibration's become neutral, so
//              `model: calibrated` is true of the copy.
// Images are hard-linked (symbolic links across file systems), never copied; ground truth is
// in true time already and is copied as it is. Written as DIR.partial and renamed when
// complete (EurocWriter).
#include <cstdint>
#include <string>

namespace trocar {

struct ExportOptions {
  bool corrected = true;
  bool overwrite = false;
};

struct ExportSummary {
  int64_t frames = 0, imu_samples = 0, mag_samples = 0, ir_poses = 0, ground_truth = 0;
  int64_t hard_links = 0, symbolic_links = 0;
};

/// Throws InputError naming the file on unreadable input, an existing `out_dir` (unless
/// overwrite) or an output that cannot be written; nothing is left at `out_dir` then.
ExportSummary exportSequence(const std::string& in_dir, const std::string& out_dir,
                             const ExportOptions& options);

}  // namespace trocar
