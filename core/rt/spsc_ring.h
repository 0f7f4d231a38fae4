#pragma once
// A bounded lock-free ring between exactly one producer thread and one consumer thread.
//
// Head (written by the producer) and tail (written by the consumer) live on separate cache lines;
// each side keeps a cached copy of the other's index and reloads it (acquire) only when the ring
// looks full or empty, so in steady state a push or pop touches no shared line but its own.
// Storage is allocated once in the constructor; try_push / try_pop never allocate, lock or throw.
//
// Overflow policy, per ring (a template parameter, so each ring type says what it does):
// - kDropNewest: a push onto a full ring is refused (returns false) and counted as dropped.
//   Any movable T. Use it where nothing may be lost silently (IMU samples: the producer sees the
//   refusal) or where the newest item can wait.
// - kDropOldest: a push onto a full ring always succeeds; the oldest unread item is removed and
//   counted as dropped, and can be handed back to the producer (push_evicting()) so that
//   a frame-pool index is recycled instead of leaked. In SPSC the producer must not pop with the
//   consumer's protocol, so here the tail is advanced by compare-exchange on both sides: the
//   consumer copies the slot optimistically, then claims it with CAS(tail, t, t+1); the producer
//   evicts with the same CAS. Whoever wins owns the item; a consumer that loses retries with the
//   new tail. The producer overwrites slot t only after tail > t, so a copy that is later
//   confirmed by a successful CAS happened before any overwrite (its CAS releases, the
//   producer's tail load acquires). Because the losing consumer's copy may overlap an overwrite,
//   slots are copied word by word through relaxed atomics (race-free in the C++ memory model),
//   which needs a trivially copyable T (fine for real-time messages: they must not own heap
//   memory anyway; frames travel as pool indices). Lock-free, not wait-free: a producer pushing
//   back to back into a full ring can make the consumer's claim fail repeatedly (see
//   BM_SpscRing_Transfer_TwoThreads); at camera rates the consumer wins at once.
#include <atomic>
#include <cstddef>
#include <cstdint>
#include <cstring>
#include <memory>
#include <new>
#include <stdexcept>
#include <string>
#include <type_traits>
#include <utility>

namespace trocar {

enum class Overflow : uint8_t { kDropNewest, kDropOldest };

template <typename T, Overflow kPolicy = Overflow::kDropNewest>
class SpscRing {
  static constexpr bool kEvicting = kPolicy == Overflow::kDropOldest;
  static_assert(!kEvicting ||
                    (std::is_trivially_copyable_v<T> && std::is_default_constructible_v<T>),
                "kDropOldest copies slots through atomics: T must be trivially copyable");
  static_assert(kEvicting || (std::is_default_constructible_v<T> && std::is_move_assignable_v<T>));

 public:
  static constexpr Overflow kOverflow = kPolicy;
  static constexpr size_t kCacheLine = 64;

  /// capacity: a power of two >= 1 (throws std::invalid_argument otherwise; not real-time).
  explicit SpscRing(size_t capacity) : capacity_(capacity), mask_(capacity - 1) {
    if (capacity == 0 || (capacity & mask_) != 0)
      throw std::invalid_argument("SpscRing: capacity must be a power of two, got " +
                                  std::to_string(capacity));
    slots_ = std::make_unique<Slot[]>(capacity);  // the only allocation
  }
  SpscRing(const SpscRing&) = delete;
  SpscRing& operator=(const SpscRing&) = delete;

  // ---- producer thread ----

  /// kDropNewest: false (and counted as dropped) if full. kDropOldest: always true.
  bool try_push(const T& item) { return emplace(item, nullptr); }
  bool try_push(T&& item) { return emplace(std::move(item), nullptr); }
  /// kDropOldest: pushes `item` (always succeeds). If the oldest unread item had to be evicted to
  /// make room, copies it to `evicted` and returns true, so the producer can recycle what it
  /// stood for (a frame-pool index); returns false if there was room.
  bool push_evicting(const T& item, T& evicted) requires kEvicting {
    bool did = false;
    emplace(item, &evicted, &did);
    return did;
  }

  // ---- consumer thread ----

  /// The oldest item, if any.
  bool try_pop(T& out) {
    uint64_t t = cons_.tail.load(std::memory_order_relaxed);
    if constexpr (!kEvicting) {
      if (t == cons_.head_cache) {
        cons_.head_cache = prod_.head.load(std::memory_order_acquire);
        if (t == cons_.head_cache) return false;
      }
      out = std::move(slots_[t & mask_].value);
      cons_.tail.store(t + 1, std::memory_order_release);
    } else {
      for (;;) {
        // The producer may have evicted past our cached head: then reload it.
        if (t >= cons_.head_cache) {
          cons_.head_cache = prod_.head.load(std::memory_order_acquire);
          if (t >= cons_.head_cache) return false;
        }
        T copy = load_slot(t);
        if (cons_.tail.compare_exchange_strong(t, t + 1, std::memory_order_acq_rel,
                                               std::memory_order_relaxed)) {
          out = copy;
          break;
        }
        // Lost to an eviction: t now holds the current tail.
      }
    }
    bump(cons_.popped);
    return true;
  }

  // ---- any thread ----

  size_t capacity() const { return capacity_; }
  /// Items in the ring at some instant during the call (exact when both sides are quiet).
  size_t size() const {
    const uint64_t t = cons_.tail.load(std::memory_order_acquire);
    const uint64_t h = prod_.head.load(std::memory_order_acquire);  // loaded after t: h >= t
    const uint64_t n = h - t;
    return n > capacity_ ? capacity_ : static_cast<size_t>(n);
  }
  bool empty() const { return size() == 0; }
  /// Items accepted by try_push.
  uint64_t pushed() const { return prod_.pushed.load(std::memory_order_relaxed); }
  /// kDropNewest: pushes refused; kDropOldest: items evicted unread.
  uint64_t dropped() const { return prod_.dropped.load(std::memory_order_relaxed); }
  /// Items handed out by try_pop.
  uint64_t popped() const { return cons_.popped.load(std::memory_order_relaxed); }

 private:
  static constexpr size_t kWords = (sizeof(T) + 7) / 8;
  struct WordSlot {
    std::atomic<uint64_t> w[kWords];
  };
  struct PlainSlot {
    T value;
  };
  using Slot = std::conditional_t<kEvicting, WordSlot, PlainSlot>;

  // Counters have one writer each; load+store avoids a locked read-modify-write.
  static void bump(std::atomic<uint64_t>& c) {
    c.store(c.load(std::memory_order_relaxed) + 1, std::memory_order_relaxed);
  }

  T load_slot(uint64_t i) const requires kEvicting {
    uint64_t buf[kWords];
    for (size_t k = 0; k < kWords; ++k)
      buf[k] = slots_[i & mask_].w[k].load(std::memory_order_relaxed);
    T v;
    std::memcpy(static_cast<void*>(&v), buf, sizeof(T));
    return v;
  }
  void store_slot(uint64_t i, const T& v) requires kEvicting {
    uint64_t buf[kWords] = {};
    std::memcpy(buf, static_cast<const void*>(&v), sizeof(T));
    for (size_t k = 0; k < kWords; ++k)
      slots_[i & mask_].w[k].store(buf[k], std::memory_order_relaxed);
  }

  template <typename U>
  bool emplace(U&& item, T* evicted, bool* did_evict = nullptr) {
    const uint64_t h = prod_.head.load(std::memory_order_relaxed);
    if (h - prod_.tail_cache >= capacity_) {
      prod_.tail_cache = cons_.tail.load(std::memory_order_acquire);
      if (h - prod_.tail_cache >= capacity_) {
        if constexpr (!kEvicting) {
          bump(prod_.dropped);
          return false;
        } else {
          // Full: tail == h - capacity. Take the oldest item away from the consumer; the CAS
          // fails only if the consumer just popped it, which also makes room.
          uint64_t t = prod_.tail_cache;
          const T oldest = load_slot(t);  // we wrote it; the consumer only reads it
          if (cons_.tail.compare_exchange_strong(t, t + 1, std::memory_order_acq_rel,
                                                 std::memory_order_acquire)) {
            bump(prod_.dropped);
            if (evicted) {
              *evicted = oldest;
              *did_evict = true;
            }
            t = t + 1;
          }
          prod_.tail_cache = t;
        }
      }
    }
    if constexpr (kEvicting) {
      store_slot(h, item);
    } else {
      slots_[h & mask_].value = std::forward<U>(item);
    }
    prod_.head.store(h + 1, std::memory_order_release);
    bump(prod_.pushed);
    return true;
  }

  const size_t capacity_;
  const uint64_t mask_;
  std::unique_ptr<Slot[]> slots_;

  struct alignas(kCacheLine) Producer {
    std::atomic<uint64_t> head{0};
    uint64_t tail_cache = 0;  ///< the producer's view of cons_.tail
    std::atomic<uint64_t> pushed{0};
    std::atomic<uint64_t> dropped{0};
  };
  struct alignas(kCacheLine) Consumer {
    std::atomic<uint64_t> tail{0};
    uint64_t head_cache = 0;  ///< the consumer's view of prod_.head
    std::atomic<uint64_t> popped{0};
  };
  Producer prod_;
  Consumer cons_;
};

}  // namespace trocar
