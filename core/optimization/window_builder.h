#pragma once
// Collects what the windowed optimisation needs from a stream — the odometry's keyframe records
// (core/odometry/keyframe_record.h) and the raw IMU samples — and builds a Window of the newest
// `window` keyframes every `trigger` keyframes (paper §VI-D: 10 and 10). Older keyframes that
// anchor landmarks seen in the window join it as fixed poses. The gyroscope is preintegrated
// per board between consecutive keyframes at the current bias estimate; each keyframe gets each
// board's mean specific force and field over `imu_mean_ns` around it. apply() keeps a solved
// window's poses, landmarks and biases, so the next window starts from them.
// Synchronous and allocating: it runs beside the solver, off the real-time path.
#include <Eigen/Core>
#include <cstdint>
#include <deque>
#include <unordered_map>
#include <vector>

#include "core/io/calibration.h"
#include "core/odometry/keyframe_record.h"
#include "core/odometry/map_correction.h"
#include "core/optimization/optimization_options.h"
#include "core/optimization/window.h"
#include "core/optimization/window_optimizer.h"
#include "core/types/messages.h"

namespace trocar {

class WindowBuilder {
 public:
  WindowBuilder(const SequenceCalibration& calib, const WindowBuilderOptions& options);

  void addImu(const ImuSample& s);
  void addMag(const MagSample& s);
  void addKeyframe(const KeyframeRecord& k);
  /// A window is due: `trigger` keyframes since the last one, and at least `window` in all.
  bool due() const;
  Window build() const;
  /// Keeps the solution of the window last built (its poses, landmarks, biases); false if the
  /// result is not ok (nothing kept).
  bool apply(const Window& w, const WindowResult& r);
  /// The feedback of the window last applied (map_correction.h): its landmarks in the world,
  /// the biases, and every window's world map composed. Fills *out without allocating once
  /// reserved.
  void correction(MapCorrection* out) const;
  /// The odometry was not moved (bias-only feedback): its records stay in the old world.
  void resetWorldMap() { T_total_ = SE3d(); }
  int keyframes() const { return added_; }
  /// The current estimate of keyframe `index` (false if no longer kept).
  bool pose(int index, SE3d* T_c_w) const;
  const std::vector<Eigen::Vector3d>& bias() const { return bias_; }

 private:
  struct Kf {
    int index = 0;
    int64_t t_ns = 0;
    SE3d T_c_w;
    std::vector<KeyframeObservation> seen;
    Eigen::Vector3d p_w_trocar = Eigen::Vector3d::Zero();
    bool trocar_known = false;
  };
  struct Lm {
    int anchor = 0;  ///< keyframe index
    Eigen::Vector3d x_c;
  };
  struct Imu {
    int64_t t;  ///< true time
    Eigen::Vector3d w_i, f_c;
  };
  struct Mag {
    int64_t t;
    Eigen::Vector3d m_c;
  };
  const Kf* find(int index) const;
  std::vector<const Kf*> keyframesOf(size_t first) const;
  void addLandmarksAndObservations(const std::vector<const Kf*>& kfs, Window* w) const;
  bool preintegrate(int board, int64_t t1, int64_t t2, GyroPreintegration* out) const;
  std::vector<WindowImuMean> means(int64_t t) const;
  void prune();

  SequenceCalibration calib_;
  WindowBuilderOptions opt_;
  std::deque<Kf> kfs_;
  std::unordered_map<uint32_t, Lm> lms_;
  std::vector<std::deque<Imu>> imu_;
  std::vector<std::deque<Mag>> mag_;
  std::vector<Eigen::Vector3d> bias_;  ///< per board, rad/s
  int added_ = 0, last_window_at_ = 0;
  // The last built window's bookkeeping, for apply().
  mutable std::vector<int> built_kf_index_;
  mutable std::vector<uint32_t> built_lm_id_;
  SE3d T_total_;  ///< the world map of every window applied (map_correction.h)
  SE3d T_align_;  ///< the odometry's own world moves, as its newest record says
  bool world_settled_ = true;
  uint64_t applied_ = 0;
};

}  // namespace trocar
