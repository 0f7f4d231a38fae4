#pragma once
// The seam to the windowed optimisation (a later issue): the odometry thread hands every
// keyframe to a low-priority consumer through an SPSC ring (drop-newest: the optimiser may fall
// behind, the odometry never waits), and takes the newest corrected window back through a
// latest-wins mailbox. Until the optimiser lands the consumer only records what it receives.
#include <atomic>
#include <cstdint>

#include "core/geometry/se3.h"
#include "core/rt/latest.h"
#include "core/rt/spsc_ring.h"

namespace trocar {

struct KeyframeMsg {
  uint64_t index = 0;  ///< keyframes handed off so far
  int64_t t_ns = 0;
  SE3d T_w_c;
  int status = 0;     ///< TrackingStatus
  int landmarks = 0;  ///< supporting the pose
  Eigen::Vector3d p_w_trocar = Eigen::Vector3d::Zero();
};

/// What the optimiser sends back: the corrected pose of its newest keyframe.
struct WindowCorrection {
  uint64_t window = 0;  ///< 0: none yet
  int64_t t_ns = 0;     ///< of that keyframe
  SE3d T_w_c;
};

using KeyframeRing = SpscRing<KeyframeMsg, Overflow::kDropNewest>;
using CorrectionMailbox = Latest<WindowCorrection>;

/// The low-priority end of the ring, for now: counts, keeps the last one, and checks order.
struct KeyframeRecorder {
  std::atomic<uint64_t> received{0}, out_of_order{0};
  std::atomic<int64_t> last_t_ns{0};
  void consume(const KeyframeMsg& k) {
    if (k.t_ns <= last_t_ns.load(std::memory_order_relaxed) && received > 0)
      out_of_order.fetch_add(1, std::memory_order_relaxed);
    last_t_ns.store(k.t_ns, std::memory_order_relaxed);
    received.fetch_add(1, std::memory_order_relaxed);
  }
};

}  // namespace trocar
