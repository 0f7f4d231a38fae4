#pragma once
// The figures `trocar calibrate` writes for a person to check its numbers.
#include <Eigen/Core>
#include <string>
#include <vector>

#include "core/calib/stereo_calibration.h"
#include "core/calib/time_offset.h"

namespace trocar {

/// One sensor timed against the cameras: its angular speed beside theirs once shifted by the
/// offset found (the paper's Fig. 2), and the cost over the offsets tried.
struct TimeOffsetPanel {
  std::string name;    ///< "imu0", "ir"
  SpeedSeries speeds;  ///< at the offset found
  TimeOffsetResult result;
};

/// One row per sensor: speeds over the first `seconds` (left), cost against offset (right).
/// Throws InputError if the file cannot be written.
void writeTimeOffsetPlot(const std::string& png, const std::vector<TimeOffsetPanel>& panels,
                         double seconds = 10.0);

/// One sensor's readings once corrected (the paper's Fig. 1): they lie on a sphere of `radius`
/// when the fit is right. `raw` (optional) are the readings as recorded, drawn paler.
struct SpherePanel {
  std::string name;  ///< "imu0 accelerometer"
  std::string unit;  ///< "m/s^2"
  double radius = 1;
  std::vector<Eigen::Vector3d> corrected, raw;
  std::vector<std::string> summary;  ///< lines beside the views (the fit's numbers)
};

/// Each panel seen along two axes (z, then x): a point red in front of the sphere's centre,
/// blue behind, over the sphere's outline. Throws InputError if the file cannot be written.
void writeSpherePlot(const std::string& png, const std::vector<SpherePanel>& panels);

/// A camera calibration for a person to check: each view's reprojection RMS per eye (dropped
/// views marked), and every corner used drawn where it fell in each eye's image (coverage: the
/// distortion is known only where corners were).
void writeCameraCalibrationPlot(const std::string& png, const StereoCalibrationResult& r,
                                const std::vector<BoardView>& views);

}  // namespace trocar
