#pragma once
// The seam between the real-time odometry thread and the low-priority keyframe thread, which
// runs the windowed optimisation (core/optimization/keyframe_optimizer.h):
// - keyframe records go out as indices into a pool of records reserved once. The odometry
//   thread swaps its filled record into a free one (Odometry::takeKeyframeRecord) and gets that
//   record's reserved buffers back, so nothing allocates; the keyframe thread hands the index
//   back when done. With every record in use the keyframe is dropped and counted: the
//   optimiser may fall behind, the odometry never waits.
// - corrected windows come back through a latest-wins mailbox (core/rt/latest.h), which the
//   odometry thread reads in place between two frames.
#include <atomic>
#include <cstdint>
#include <vector>

#include "core/odometry/keyframe_record.h"
#include "core/odometry/map_correction.h"
#include "core/rt/latest.h"
#include "core/rt/spsc_ring.h"

namespace trocar {

using CorrectionMailbox = Latest<MapCorrection>;

class KeyframeHandoff {
 public:
  /// slots: a power of two (the rings' capacity); reserve: landmarks per record.
  KeyframeHandoff(size_t slots, size_t reserve) : records_(slots), full_(slots), free_(slots) {
    for (uint32_t i = 0; i < slots; ++i) {
      records_[i].reserve(reserve);
      free_.try_push(i);  // before any thread starts
    }
  }

  // ---- odometry thread ----
  /// A free record to swap a keyframe into, or nullptr when all are in use (counted).
  KeyframeRecord* acquire(uint32_t* index) {
    if (free_.try_pop(*index)) return &records_[*index];
    dropped_.fetch_add(1, std::memory_order_relaxed);
    return nullptr;
  }
  void send(uint32_t index) {
    full_.try_push(index);  // never full: as many slots as records
    sent_.fetch_add(1, std::memory_order_relaxed);
  }

  // ---- keyframe thread ----
  /// The oldest keyframe sent and not yet released, or nullptr.
  const KeyframeRecord* receive(uint32_t* index) {
    return full_.try_pop(*index) ? &records_[*index] : nullptr;
  }
  void release(uint32_t index) { free_.try_push(index); }

  bool empty() const { return full_.empty(); }
  uint64_t sent() const { return sent_.load(std::memory_order_relaxed); }
  uint64_t dropped() const { return dropped_.load(std::memory_order_relaxed); }

 private:
  std::vector<KeyframeRecord> records_;
  SpscRing<uint32_t> full_, free_;
  std::atomic<uint64_t> sent_{0}, dropped_{0};
};

}  // namespace trocar
