#pragma once
// Bounded single-producer / single-consumer queue of short byte messages (<= kSlotBytes),
// preallocated at construction. push() and pop() are wait-free: no allocation, lock or
// syscall, so the odometry thread can push. When full, push() fails and the caller counts it
// (drop newest: the consumer is behind and will catch up with the messages already queued).
#include <atomic>
#include <cstddef>
#include <cstdint>
#include <cstring>
#include <memory>
#include <span>
#include <stdexcept>

namespace trocar {

class SpscMessageRing {
 public:
  static constexpr size_t kSlotBytes = 256;

  /// `capacity` is rounded up to a power of two (cheap index masking).
  explicit SpscMessageRing(size_t capacity) {
    if (capacity == 0) throw std::invalid_argument("SpscMessageRing: capacity must be > 0");
    size_t c = 1;
    while (c < capacity) c <<= 1;
    mask_ = c - 1;
    slots_.reset(new Slot[c]);
  }

  size_t capacity() const { return mask_ + 1; }

  /// Producer side. False if the message is empty, too long or the ring is full.
  bool push(std::span<const uint8_t> message) noexcept {
    if (message.empty() || message.size() > kSlotBytes) return false;
    const uint64_t head = head_.load(std::memory_order_relaxed);
    if (head - tail_.load(std::memory_order_acquire) > mask_) return false;
    Slot& s = slots_[head & mask_];
    s.size = message.size();
    std::memcpy(s.bytes, message.data(), message.size());
    head_.store(head + 1, std::memory_order_release);
    return true;
  }

  /// Consumer side. Copies the oldest message into `out` and returns its size; 0 if empty.
  size_t pop(std::span<uint8_t, kSlotBytes> out) noexcept {
    const uint64_t tail = tail_.load(std::memory_order_relaxed);
    if (tail == head_.load(std::memory_order_acquire)) return 0;
    const Slot& s = slots_[tail & mask_];
    const size_t n = s.size;
    std::memcpy(out.data(), s.bytes, n);
    tail_.store(tail + 1, std::memory_order_release);
    return n;
  }

 private:
  struct Slot {
    size_t size = 0;
    uint8_t bytes[kSlotBytes];
  };
  std::unique_ptr<Slot[]> slots_;
  size_t mask_ = 0;
  // On separate cache lines so producer and consumer do not false-share.
  alignas(64) std::atomic<uint64_t> head_{0};  ///< next slot to write (producer)
  alignas(64) std::atomic<uint64_t> tail_{0};  ///< next slot to read (consumer)
};

}  // namespace trocar
