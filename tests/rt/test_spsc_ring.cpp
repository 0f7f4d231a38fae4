// Tests for core/rt/spsc_ring.h: FIFO order, full/empty behaviour and counters of both overflow
// policies, then a producer and a consumer thread moving millions of items through small rings:
// every item arrives intact and in order, and every item is accounted for exactly once (received,
// refused, or evicted), with the ring's counters agreeing.
#include <gtest/gtest.h>

#include <cstdint>
#include <stdexcept>
#include <thread>
#include <vector>

#include "core/rt/spsc_ring.h"
#include "tests/rt/stress.h"

namespace trocar {
namespace {

using stress::Payload;

TEST(SpscRing, CapacityMustBeAPowerOfTwo) {
  EXPECT_THROW(SpscRing<int>(0), std::invalid_argument);
  EXPECT_THROW(SpscRing<int>(3), std::invalid_argument);
  EXPECT_THROW((SpscRing<int, Overflow::kDropOldest>(12)), std::invalid_argument);
  EXPECT_EQ(SpscRing<int>(1).capacity(), 1u);
  EXPECT_EQ(SpscRing<int>(64).capacity(), 64u);
}

TEST(SpscRing, HeadAndTailOnSeparateCacheLines) {
  EXPECT_GE(alignof(SpscRing<int>), 64u);
  EXPECT_GE(sizeof(SpscRing<int>), 3 * 64u);
}

TEST(SpscRing, DropNewestRefusesWhenFullAndKeepsOrder) {
  SpscRing<int> ring(4);
  EXPECT_TRUE(ring.empty());
  for (int i = 0; i < 4; ++i) EXPECT_TRUE(ring.try_push(i));
  EXPECT_EQ(ring.size(), 4u);
  EXPECT_FALSE(ring.try_push(99));
  EXPECT_FALSE(ring.try_push(100));
  EXPECT_EQ(ring.pushed(), 4u);
  EXPECT_EQ(ring.dropped(), 2u);
  int v = -1;
  for (int i = 0; i < 4; ++i) {
    ASSERT_TRUE(ring.try_pop(v));
    EXPECT_EQ(v, i);
  }
  EXPECT_FALSE(ring.try_pop(v));
  EXPECT_EQ(ring.popped(), 4u);
  // Wraps around the storage many times.
  for (int i = 0; i < 1000; ++i) {
    ASSERT_TRUE(ring.try_push(i));
    ASSERT_TRUE(ring.try_pop(v));
    ASSERT_EQ(v, i);
  }
  EXPECT_EQ(ring.size(), 0u);
}

TEST(SpscRing, DropNewestMovesNonTrivialTypes) {
  SpscRing<std::vector<int>> ring(2);
  EXPECT_TRUE(ring.try_push(std::vector<int>{1, 2, 3}));
  std::vector<int> out;
  ASSERT_TRUE(ring.try_pop(out));
  EXPECT_EQ(out, (std::vector<int>{1, 2, 3}));
}

TEST(SpscRing, DropOldestEvictsTheOldestAndHandsItBack) {
  SpscRing<int, Overflow::kDropOldest> ring(4);
  for (int i = 0; i < 4; ++i) EXPECT_TRUE(ring.try_push(i));
  int evicted = -1;
  EXPECT_TRUE(ring.push_evicting(4, evicted));
  EXPECT_EQ(evicted, 0);
  EXPECT_TRUE(ring.try_push(5));  // evicts 1, not reported
  EXPECT_EQ(ring.size(), 4u);
  EXPECT_EQ(ring.pushed(), 6u);
  EXPECT_EQ(ring.dropped(), 2u);
  int v = -1;
  for (int want = 2; want <= 5; ++want) {
    ASSERT_TRUE(ring.try_pop(v));
    EXPECT_EQ(v, want);
  }
  EXPECT_FALSE(ring.try_pop(v));
  evicted = -1;
  EXPECT_FALSE(ring.push_evicting(6, evicted));  // there was room
  EXPECT_EQ(evicted, -1);
}

TEST(SpscRing, DropOldestCapacityOneKeepsTheNewest) {
  SpscRing<int, Overflow::kDropOldest> ring(1);
  for (int i = 0; i < 10; ++i) ring.try_push(i);
  int v = -1;
  ASSERT_TRUE(ring.try_pop(v));
  EXPECT_EQ(v, 9);
  EXPECT_EQ(ring.dropped(), 9u);
}

// The producer retries refused pushes: nothing is lost, everything arrives in order, and the
// refusals are counted.
TEST(SpscRingStress, DropNewestLosslessWhenTheProducerRetries) {
  constexpr uint64_t n = stress::kRingItems;
  SpscRing<Payload> ring(256);
  uint64_t refused = 0;
  std::thread producer([&] {
    for (uint64_t s = 0; s < n; ++s) {
      while (!ring.try_push(Payload::make(s))) ++refused;
    }
  });
  uint64_t next = 0, bad = 0;
  Payload p;
  while (next < n) {
    if (!ring.try_pop(p)) continue;
    if (p.seq != next || !p.intact()) ++bad;
    next = p.seq + 1;
  }
  producer.join();
  EXPECT_EQ(bad, 0u);
  EXPECT_EQ(next, n);
  EXPECT_FALSE(ring.try_pop(p));
  EXPECT_EQ(ring.pushed(), n);
  EXPECT_EQ(ring.popped(), n);
  EXPECT_EQ(ring.dropped(), refused);
}

// Each item is pushed once: what arrives is an increasing subsequence, and arrivals plus refusals
// account for every item.
TEST(SpscRingStress, DropNewestCountsEveryRefusal) {
  constexpr uint64_t n = stress::kRingItems;
  SpscRing<Payload> ring(64);
  std::vector<uint8_t> refused(n, 0);
  uint64_t marker_refused = 0;
  std::thread producer([&] {
    for (uint64_t s = 0; s < n; ++s) {
      if (!ring.try_push(Payload::make(s))) refused[s] = 1;
    }
    while (!ring.try_push(Payload::make(n))) ++marker_refused;  // end marker, retried
  });
  std::vector<uint8_t> received(n, 0);
  uint64_t last = 0, count = 0, bad = 0;
  bool first = true;
  Payload p;
  for (;;) {
    if (!ring.try_pop(p)) continue;
    if (!p.intact() || (!first && p.seq <= last)) ++bad;
    if (p.seq == n) break;
    received[p.seq] = 1;
    last = p.seq;
    first = false;
    ++count;
  }
  producer.join();
  EXPECT_EQ(bad, 0u);
  uint64_t accounted_once = 0, refused_count = 0;
  for (uint64_t s = 0; s < n; ++s) {
    accounted_once += (received[s] + refused[s] == 1);
    refused_count += refused[s];
  }
  EXPECT_EQ(accounted_once, n);
  EXPECT_EQ(ring.dropped(), refused_count + marker_refused);
  EXPECT_EQ(ring.pushed(), count + 1);
  EXPECT_EQ(count + refused_count, n);
}

// Each item is pushed once into a tiny ring; the consumer does some work per item so that the
// producer evicts often, racing the consumer's claim on the same slot. Every item is either
// received (in order, intact) or handed back to the producer as evicted, never both, never neither.
template <size_t kCapacity>
void dropOldestStress() {
  constexpr uint64_t n = stress::kRingItems;
  SpscRing<Payload, Overflow::kDropOldest> ring(kCapacity);
  std::vector<uint8_t> evicted(n, 0);
  uint64_t evicted_count = 0, evicted_bad = 0;
  std::thread producer([&] {
    Payload e;
    for (uint64_t s = 0; s <= n; ++s) {  // s == n: end marker
      if (ring.push_evicting(Payload::make(s), e)) {
        if (!e.intact() || e.seq >= n || evicted[e.seq]) {
          ++evicted_bad;
        } else {
          evicted[e.seq] = 1;
          ++evicted_count;
        }
      }
    }
  });
  std::vector<uint8_t> received(n, 0);
  uint64_t last = 0, count = 0, bad = 0, work = 0;
  bool first = true;
  Payload p;
  for (;;) {
    if (!ring.try_pop(p)) continue;
    if (!p.intact() || (!first && p.seq <= last)) ++bad;
    if (p.seq == n) break;
    received[p.seq] = 1;
    last = p.seq;
    first = false;
    ++count;
    for (uint64_t k = 0; k < (p.seq & 63); ++k) work += k ^ p.a;  // uneven consumer speed
  }
  producer.join();
  EXPECT_NE(work, 1u);  // keeps the busy loop
  EXPECT_EQ(bad, 0u);
  EXPECT_EQ(evicted_bad, 0u);
  uint64_t accounted_once = 0;
  for (uint64_t s = 0; s < n; ++s) accounted_once += (received[s] + evicted[s] == 1);
  EXPECT_EQ(accounted_once, n);
  EXPECT_EQ(ring.dropped(), evicted_count);
  EXPECT_EQ(ring.pushed(), n + 1);
  EXPECT_EQ(ring.popped(), count + 1);
  EXPECT_GT(evicted_count, 0u) << "the stress never overflowed the ring";
  EXPECT_GT(count, 0u);
}

TEST(SpscRingStress, DropOldestAccountsForEveryItemCapacity1) { dropOldestStress<1>(); }
TEST(SpscRingStress, DropOldestAccountsForEveryItemCapacity8) { dropOldestStress<8>(); }

}  // namespace
}  // namespace trocar
