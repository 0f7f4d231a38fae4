#pragma once
// A simulated laparoscopy as a stream of sensor events in stamp order, exactly as the sensors
// would report them (camera frames, two IMUs at 220 Hz, their magnetometers, an IR tracker at
// 20 Hz), plus the exact ground truth at any time. The EuRoC writer and the daemon's live
// source both consume this one stream.
//
// Time: camera stamps are the true time. IMU and IR stamps are late by their configured
// offsets (paper §V-C): stamp = t_true + offset.
#include <Eigen/Core>
#include <cstdint>
#include <memory>
#include <vector>

#include "core/geometry/se3.h"
#include "core/models/camera.h"
#include "core/models/imu_model.h"
#include "core/models/trocar_constraint.h"
#include "core/sim/scenario.h"
#include "core/types/messages.h"

namespace trocar {

class AbdomenScene;
class ScopeTrajectory;
class StereoRenderer;

struct SimEvent {
  enum class Kind { kFrame, kImu, kMag, kIr };
  Kind kind = Kind::kFrame;
  int64_t t_ns = 0;   ///< stamp as reported
  int64_t index = 0;  ///< frame number for kFrame
  ImuSample imu;
  MagSample mag;
  PoseStamped ir;
};

/// Calibration of one IMU board as the simulator built it (the truth).
struct SimImu {
  SE3d T_c_i;
  int64_t time_offset_ns = 0;
  ImuIntrinsics intrinsics;  ///< at t = 0
  ImuNoise noise;
};

class Simulator {
 public:
  explicit Simulator(const Scenario& scenario);
  ~Simulator();

  const Scenario& scenario() const { return sc_; }
  const StereoRig& rig() const { return rig_; }
  const TrocarConstraint& constraint() const { return constraint_; }
  const std::vector<SimImu>& imus() const { return imus_; }
  const MagneticField& field() const { return field_; }
  int64_t irTimeOffsetNs() const { return ir_offset_ns_; }
  const SE3d& T_c_m() const { return T_c_m_; }

  int64_t frameCount() const { return n_frames_; }
  int64_t frameTime(int64_t k) const;
  double seconds(int64_t t_true_ns) const { return (t_true_ns - sc_.start_time_ns) * 1e-9; }

  /// Exact pose of c0 at true time t_ns.
  SE3d T_w_c(int64_t t_true_ns) const;
  /// Exact velocity in w of IMU board `b` and its sensor errors at true time t_ns.
  Eigen::Vector3d velocity_w_i(int b, int64_t t_true_ns) const;
  ImuIntrinsics imuIntrinsicsAt(int b, int64_t t_true_ns) const;
  /// True angular velocity of c0 in c0 (rad/s).
  Eigen::Vector3d omega_c(int64_t t_true_ns) const;
  /// Distance from c0 along its optical axis to the first surface (m).
  double centreDepth(int64_t t_true_ns) const { return rayDistance(t_true_ns, Eigen::Vector3d::UnitZ()); }
  /// Distance from c0 along the ray ray_c0 to the cavity wall or an organ (m).
  double rayDistance(int64_t t_true_ns, const Eigen::Vector3d& ray_c0) const;

  /// The calibration board's pose at true time t_ns (the scenario's scene.board; identity when
  /// it has none).
  SE3d T_w_b(int64_t t_true_ns) const;

  /// Next event in stamp order; false when the sequence is over.
  bool next(SimEvent& e);
  /// Renders frame k; reuses out's buffers.
  void renderFrame(int64_t k, StereoFrame& out);

 private:
  struct Stream {
    SimEvent::Kind kind;
    int board;
    double rate_hz;
    int64_t offset_ns;
    int64_t count;
    int64_t next = 0;
    int64_t trueTime(const Simulator& s, int64_t j) const;
  };

  Scenario sc_;
  StereoRig rig_;
  TrocarConstraint constraint_;
  MagneticField field_;
  std::vector<SimImu> imus_;
  std::vector<ImuSampler> samplers_;
  std::unique_ptr<ScopeTrajectory> traj_;
  std::unique_ptr<AbdomenScene> scene_;
  std::unique_ptr<StereoRenderer> renderer_;
  std::vector<Stream> streams_;
  int64_t n_frames_ = 0;
  int64_t ir_offset_ns_ = 0;
  SE3d T_c_m_;  ///< the IR marker in c0
  uint64_t ir_rng_state_ = 0;
};

}  // namespace trocar
