#pragma once
// A fixed set of stereo frames whose pixels are allocated once, in the constructor, so that
// capture and odometry run without allocating. Frames travel between threads as slot indices:
//
//   capture (producer)                                  odometry (consumer)
//   acquire(i) -> fill frame(i) -> ready.try_push(i) ->  ready.try_pop(i) -> use frame(i)
//        ^                                                                     |
//        +---------------- free ring (inside the pool) <------ release(i) ----+
//
// The daemon owns the ready ring (SpscRing<FramePool::Index, Overflow::kDropOldest>, so odometry
// gets the freshest frame); an index evicted from it (push_evicting) is the producer's again: give
// it back with recycle() (never release(), which is the consumer's side of the free ring). Every
// index is therefore always in exactly one place: the free ring, the producer's stash, the
// producer's hands, the ready ring or the consumer's hands.
//
// Each frame's ImageU8s borrow the pool's pixels (null `storage`): write the pixels, never call
// ImageU8::allocate() or reassign the images. Rows start on 64-byte boundaries.
#include <cstddef>
#include <cstdint>
#include <memory>
#include <stdexcept>
#include <string>
#include <vector>

#include "core/rt/spsc_ring.h"
#include "core/types/messages.h"

namespace trocar {

class FramePool {
 public:
  using Index = uint32_t;

  /// `slots` frames of two width x height 8-bit images (throws std::invalid_argument on zero
  /// sizes; not real-time).
  FramePool(uint32_t slots, int width, int height)
      : slots_(slots),
        width_(width),
        height_(height),
        stride_((static_cast<size_t>(width) + kAlign - 1) / kAlign * kAlign),
        free_(ceil_pow2(slots)) {
    if (slots == 0 || width <= 0 || height <= 0)
      throw std::invalid_argument("FramePool: need slots > 0 and a positive size, got " +
                                  std::to_string(slots) + " x " + std::to_string(width) + "x" +
                                  std::to_string(height));
    const size_t image_bytes = stride_ * static_cast<size_t>(height);
    pixels_ = std::make_unique<uint8_t[]>(2 * image_bytes * slots + kAlign);
    uint8_t* base = pixels_.get();
    base += (kAlign - reinterpret_cast<uintptr_t>(base) % kAlign) % kAlign;
    frames_ = std::make_unique<StereoFrame[]>(slots);
    for (uint32_t i = 0; i < slots; ++i) {
      borrow(frames_[i].left, base + (2 * i) * image_bytes);
      borrow(frames_[i].right, base + (2 * i + 1) * image_bytes);
      free_.try_push(i);  // threads start later: their start orders these pushes before use
    }
    stash_.reserve(slots);  // at most every index is stashed: recycle() never allocates
  }
  FramePool(const FramePool&) = delete;
  FramePool& operator=(const FramePool&) = delete;

  uint32_t slots() const { return slots_; }
  int width() const { return width_; }
  int height() const { return height_; }
  size_t stride() const { return stride_; }

  // ---- producer thread ----

  /// A free slot, if any (recycled ones first).
  bool acquire(Index& out) {
    if (!stash_.empty()) {
      out = stash_.back();
      stash_.pop_back();
      return true;
    }
    return free_.try_pop(out);
  }
  /// Gives back a slot the producer holds again without the consumer having used it (one
  /// evicted from a drop-oldest ready ring, or acquired and not submitted).
  void recycle(Index i) {
    if (stash_.size() < stash_.capacity()) stash_.push_back(i);
  }

  // ---- whichever thread holds the slot ----

  StereoFrame& frame(Index i) { return frames_[i]; }
  const StereoFrame& frame(Index i) const { return frames_[i]; }

  // ---- consumer thread ----

  /// Returns a slot the consumer has finished with to the producer.
  void release(Index i) { free_.try_push(i); }  // never full: it can hold every index

 private:
  static constexpr size_t kAlign = 64;

  static size_t ceil_pow2(uint32_t n) {
    size_t c = 1;
    while (c < n) c <<= 1;
    return c;
  }
  void borrow(ImageU8& img, uint8_t* data) const {
    img.width = width_;
    img.height = height_;
    img.stride = static_cast<int>(stride_);
    img.data = data;
    img.storage = nullptr;
  }

  const uint32_t slots_;
  const int width_;
  const int height_;
  const size_t stride_;
  std::unique_ptr<uint8_t[]> pixels_;
  std::unique_ptr<StereoFrame[]> frames_;
  SpscRing<Index, Overflow::kDropNewest> free_;  ///< consumer -> producer
  std::vector<Index> stash_;                     ///< producer only
};

}  // namespace trocar
