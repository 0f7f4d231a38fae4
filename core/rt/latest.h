#pragma once
// A "latest wins" mailbox between one writer thread and one reader thread: the writer overwrites,
// the reader takes the newest value if there is one it has not taken yet. Neither side ever
// blocks or retries: this is a triple buffer, one atomic exchange per publish and per take.
//
// Why a triple buffer and not a seqlock: the reader here is the real-time odometry thread and the
// payload (the optimiser's corrected window) is large. A seqlock reader retries while the writer
// is mid-copy, so its time is unbounded, and it needs a trivially copyable payload copied through
// atomics. With three buffers the writer always has a back buffer nobody reads, the reader owns its
// front buffer until its next take, and the middle one is swapped atomically; so each side is
// wait-free, T can be any copy-assignable type, and the reader reads in place without copying.
// The price is 3 x sizeof(T), allocated once, here.
#include <atomic>
#include <cstdint>

namespace trocar {

template <typename T>
class Latest {
 public:
  Latest() = default;
  /// All three buffers start as `init` (e.g. a window preallocated to its full size, so that
  /// copy-assignment into them later does not allocate).
  explicit Latest(const T& init) : buf_{init, init, init} {}
  Latest(const Latest&) = delete;
  Latest& operator=(const Latest&) = delete;

  // ---- writer thread ----

  /// The buffer to fill before publish(); nobody else touches it.
  T& back() { return buf_[back_]; }
  /// Makes back() the newest value; the writer gets another free buffer as back().
  void publish() {
    const uint8_t prev = middle_.exchange(back_ | kFresh, std::memory_order_acq_rel);
    back_ = prev & kIndex;
    published_.store(published_.load(std::memory_order_relaxed) + 1, std::memory_order_relaxed);
  }
  void publish(const T& value) {
    back() = value;
    publish();
  }

  // ---- reader thread ----

  /// The newest value if one was published since the last take, else nullptr. The pointer stays
  /// valid (and the value unchanged) until the next take().
  const T* take() {
    if ((middle_.load(std::memory_order_relaxed) & kFresh) == 0) return nullptr;
    const uint8_t prev = middle_.exchange(front_, std::memory_order_acq_rel);
    front_ = prev & kIndex;
    return &buf_[front_];
  }
  /// Copying variant of take().
  bool try_take(T& out) {
    const T* v = take();
    if (v) out = *v;
    return v != nullptr;
  }
  /// The value returned by the last take() (the initial value before any).
  const T& current() const { return buf_[front_]; }

  // ---- any thread ----

  /// Values published so far (a reader that takes less often sees fewer: latest wins).
  uint64_t published() const { return published_.load(std::memory_order_relaxed); }

 private:
  static constexpr uint8_t kIndex = 0x3;
  static constexpr uint8_t kFresh = 0x4;  ///< middle holds a value the reader has not taken

  T buf_[3]{};
  alignas(64) uint8_t back_ = 0;  ///< writer only
  std::atomic<uint64_t> published_{0};
  alignas(64) std::atomic<uint8_t> middle_{1};
  alignas(64) uint8_t front_ = 2;  ///< reader only
};

}  // namespace trocar
