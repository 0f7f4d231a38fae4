#pragma once
// The simulator's world as the emulated boards feel it: every board's IMU and magnetometer
// samples of a rendered clip, by true time, played forwards and backwards without end in step
// with the emulated camera's frames (the clip frame shown at rig time r is the one whose
// samples the boards deliver around r). Backwards, the rotation rate reverses about the bias
// (ω' = 2·b_g - ω̃) while specific force and field stay; the simulator source does the same.
#include <cstdint>
#include <functional>
#include <memory>
#include <string>
#include <vector>

#include "core/io/calibration.h"
#include "drivers/metamotion/board_emulator.h"

namespace trocar {

struct SimClip;

class SimSensorClip {
 public:
  /// Takes every sensor sample of the clip's world within the clip's frames (it runs the clip's
  /// simulator's event stream to its end; the clip's frames and ground truth are unaffected).
  explicit SimSensorClip(SimClip& clip);
  /// A recorded sequence's samples (our EuRoC layout), played once from its first frame, as the
  /// emulated camera plays its frames. Throws InputError naming the file.
  static std::shared_ptr<SimSensorClip> fromSequence(const std::string& dir);
  int boards() const { return static_cast<int>(imu_.size()); }
  /// Samples of `board` whose output time is in [t0, t1), when the clip's first frame is shown
  /// at frame0_ns and the clip's frames are period_ns apart.
  void between(int board, int64_t frame0_ns, int64_t t0, int64_t t1,
               std::vector<BoardFeedSample>* out) const;
  int64_t cycleNs() const { return cycle_; }

 private:
  void cycle(int board, int64_t base, bool forward, int64_t t0, int64_t t1,
             std::vector<BoardFeedSample>* out) const;

  SimSensorClip() = default;
  void add(int board, int64_t t_true, const ImuSample* imu, const MagSample* mag);
  void sortSamples();

  int64_t tau0_ = 0, cycle_ = 0;  ///< the clip's first frame's true time; its duration
  bool once_ = false;             ///< a recording: played forwards once
  std::vector<std::vector<BoardFeedSample>> imu_;  ///< per board, by true time (t_ns = tau)
  std::vector<Eigen::Vector3d> bias_;              ///< per board, the gyro bias for reversal
};

/// Board `board` of the clip, its first frame shown at frame0_ns() (0: not yet: no samples).
std::shared_ptr<BoardFeed> simBoardFeed(std::shared_ptr<const SimSensorClip> clip, int board,
                                        std::function<int64_t()> frame0_ns);

}  // namespace trocar
