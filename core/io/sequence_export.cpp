#include "core/io/sequence_export.h"

#include <filesystem>

#include "core/io/euroc.h"
#include "core/util/error.h"

namespace fs = std::filesystem;

namespace trocar {

namespace {
// The calibration of the copy: offsets 0, neutral intrinsics where corrected, and the IR rows
// the camera's pose (the reader hands them out so), so no marker.
SequenceCalibration exportedCalibration(SequenceCalibration c, const ExportOptions& o) {
  c.ir_time_offset_ns = 0;
  c.T_c_m = SE3d();
  for (ImuCalibration& m : c.imus) {
    m.time_offset_ns = 0;
    if (o.corrected) m.intrinsics = ImuIntrinsics{};
  }
  return c;
}
}  // namespace

ExportSummary exportSequence(const std::string& in_dir, const std::string& out_dir,
                             const ExportOptions& o) {
  if (fs::weakly_canonical(in_dir) == fs::weakly_canonical(out_dir)) {
    throw InputError(out_dir + ": is the sequence being exported");
  }
  EurocReader r(in_dir);
  const SequenceCalibration& in = r.calibration();
  EurocWriter w(out_dir, exportedCalibration(in, o), o.overwrite);
  auto offset = [&](int board) { return in.imus.at(board).time_offset_ns; };
  ExportSummary s;
  SequenceEvent e;
  while (r.next(&e)) {
    switch (e.kind) {
      case SequenceEvent::Kind::kFrame:
        ++(w.linkFrame(e.t_ns, e.left_path, e.right_path) ? s.hard_links : s.symbolic_links);
        ++s.frames;
        break;
      case SequenceEvent::Kind::kImu: {
        ImuSample m = e.imu;
        m.t_ns -= offset(m.imu);
        if (o.corrected) {
          const ImuIntrinsics& k = in.imus.at(m.imu).intrinsics;
          m.gyro_i = k.correctGyro(m.gyro_i);
          m.accel_i = k.correctAccel(m.accel_i);
        }
        w.addImu(m);
        ++s.imu_samples;
        break;
      }
      case SequenceEvent::Kind::kMag: {
        MagSample m = e.mag;
        m.t_ns -= offset(m.imu);
        if (o.corrected) m.mag_i = in.imus.at(m.imu).intrinsics.correctMag(m.mag_i);
        w.addMag(m);
        ++s.mag_samples;
        break;
      }
      case SequenceEvent::Kind::kIr: {
        PoseStamped p = e.ir;
        p.t_ns -= in.ir_time_offset_ns;
        w.addIr(p);
        ++s.ir_poses;
        break;
      }
    }
  }
  // Ground truth is in true time. Its biases are those of the readings: what is left of them
  // once the calibration is taken out (f = d_a (ã - b_a)).
  GroundTruthSample g;
  while (r.nextGroundTruth(&g)) {
    if (o.corrected && !in.imus.empty()) {
      const ImuIntrinsics& k = in.imus[0].intrinsics;
      g.b_g -= k.b_g;
      g.b_a = k.d_a * (g.b_a - k.b_a);
    }
    w.addGroundTruth(g);
    ++s.ground_truth;
  }
  const fs::path scenario = fs::path(in_dir) / "scenario.yaml";
  if (fs::exists(scenario)) {
    std::error_code ec;
    fs::copy_file(scenario, fs::path(w.partialDir()) / "scenario.yaml", ec);
    if (ec) throw InputError(scenario.string() + ": cannot copy (" + ec.message() + ")");
  }
  w.commit();
  return s;
}

}  // namespace trocar
