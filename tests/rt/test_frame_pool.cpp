// Tests for core/rt/frame_pool.h: 1080p frames borrow distinct, aligned pixel buffers of the pool;
// under a capture/odometry stress through a drop-oldest ready ring no slot is ever held by two
// parties, no slot is lost, every frame's pixels arrive as written, and no pixel pointer changes.
#include <gtest/gtest.h>

#include <algorithm>
#include <atomic>
#include <cstdint>
#include <cstring>
#include <set>
#include <stdexcept>
#include <thread>
#include <vector>

#include "core/rt/frame_pool.h"
#include "core/rt/spsc_ring.h"
#include "tests/rt/stress.h"

namespace trocar {
namespace {

using Ready = SpscRing<FramePool::Index, Overflow::kDropOldest>;

std::vector<const uint8_t*> pointers(const FramePool& pool) {
  std::vector<const uint8_t*> p;
  for (uint32_t i = 0; i < pool.slots(); ++i) {
    p.push_back(pool.frame(i).left.data);
    p.push_back(pool.frame(i).right.data);
  }
  return p;
}

TEST(FramePool, Stereo1080pSlotsBorrowDistinctAlignedBuffers) {
  FramePool pool(4, 1920, 1080);
  EXPECT_EQ(pool.stride(), 1920u);
  std::vector<std::pair<const uint8_t*, const uint8_t*>> ranges;
  for (uint32_t i = 0; i < pool.slots(); ++i) {
    for (const ImageU8* img : {&pool.frame(i).left, &pool.frame(i).right}) {
      EXPECT_EQ(img->width, 1920);
      EXPECT_EQ(img->height, 1080);
      EXPECT_EQ(img->stride, 1920);
      EXPECT_EQ(img->storage, nullptr);  // borrowed: copying a frame copies no ownership
      ASSERT_NE(img->data, nullptr);
      EXPECT_EQ(reinterpret_cast<uintptr_t>(img->data) % 64, 0u);
      ranges.emplace_back(img->data, img->data + 1920 * 1080);
    }
  }
  std::sort(ranges.begin(), ranges.end());
  for (size_t k = 1; k < ranges.size(); ++k) EXPECT_LE(ranges[k - 1].second, ranges[k].first);
  // Every byte is writable (the whole buffer is ours).
  for (uint32_t i = 0; i < pool.slots(); ++i) {
    std::memset(pool.frame(i).left.data, 0xab, 1920 * 1080);
    std::memset(pool.frame(i).right.data, 0xcd, 1920 * 1080);
  }
  EXPECT_EQ(pool.frame(3).right.row(1079)[1919], 0xcd);
}

TEST(FramePool, RowsAreAlignedForOddWidths) {
  FramePool pool(2, 1001, 3);
  EXPECT_EQ(pool.stride(), 1024u);
  EXPECT_EQ(reinterpret_cast<uintptr_t>(pool.frame(1).left.row(2)) % 64, 0u);
  EXPECT_THROW(FramePool(0, 10, 10), std::invalid_argument);
  EXPECT_THROW(FramePool(2, 0, 10), std::invalid_argument);
}

TEST(FramePool, AcquireHandsOutEachSlotOnceUntilReleased) {
  FramePool pool(5, 16, 4);
  std::set<FramePool::Index> got;
  FramePool::Index i = 0;
  while (pool.acquire(i)) EXPECT_TRUE(got.insert(i).second) << "slot " << i << " twice";
  EXPECT_EQ(got.size(), 5u);
  pool.release(3);
  pool.recycle(1);
  ASSERT_TRUE(pool.acquire(i));
  EXPECT_EQ(i, 1u);  // recycled first
  ASSERT_TRUE(pool.acquire(i));
  EXPECT_EQ(i, 3u);
  EXPECT_FALSE(pool.acquire(i));
}

uint8_t pixel(uint64_t frame, int eye) { return static_cast<uint8_t>(frame * 7 + eye * 101); }

TEST(FramePoolStress, NoSlotLostOrSharedAndPixelsArriveAsWritten) {
  constexpr int kW = 32, kH = 8;
  const uint64_t n = 100'000 * stress::kScale;
  FramePool pool(4, kW, kH);
  Ready ready(2);
  const std::vector<const uint8_t*> ptrs = pointers(pool);
  // 0: free or in the ready ring as far as the test knows; 1: owned by producer; 2: by consumer.
  std::vector<std::atomic<int>> owner(pool.slots());
  std::atomic<bool> done{false};
  std::atomic<uint64_t> violations{0};

  std::thread producer([&] {
    FramePool::Index evicted;
    for (uint64_t f = 0; f < n; ++f) {
      FramePool::Index i;
      while (!pool.acquire(i)) std::this_thread::yield();
      int expect = 0;
      if (!owner[i].compare_exchange_strong(expect, 1)) violations.fetch_add(1);
      StereoFrame& fr = pool.frame(i);
      fr.sequence = static_cast<int64_t>(f);
      fr.t_ns = static_cast<int64_t>(f) * 1000;
      std::memset(fr.left.data, pixel(f, 0), kW * kH);
      std::memset(fr.right.data, pixel(f, 1), kW * kH);
      owner[i].store(0);
      if (ready.push_evicting(i, evicted)) {
        // Still the producer's: the consumer never saw it.
        expect = 0;
        if (!owner[evicted].compare_exchange_strong(expect, 1)) violations.fetch_add(1);
        owner[evicted].store(0);
        pool.recycle(evicted);
      }
    }
    done.store(true);
  });

  uint64_t frames = 0, bad_pixels = 0, out_of_order = 0;
  int64_t last = -1;
  for (;;) {
    FramePool::Index i;
    if (!ready.try_pop(i)) {
      if (done.load() && ready.empty()) break;
      continue;
    }
    int expect = 0;
    if (!owner[i].compare_exchange_strong(expect, 2)) violations.fetch_add(1);
    const StereoFrame& fr = pool.frame(i);
    const uint64_t f = static_cast<uint64_t>(fr.sequence);
    if (fr.sequence <= last) ++out_of_order;
    last = fr.sequence;
    for (int k = 0; k < kW * kH; ++k) {
      bad_pixels += fr.left.data[k] != pixel(f, 0);
      bad_pixels += fr.right.data[k] != pixel(f, 1);
    }
    if (fr.left.data != ptrs[2 * i] || fr.right.data != ptrs[2 * i + 1]) ++bad_pixels;
    ++frames;
    owner[i].store(0);
    pool.release(i);
  }
  producer.join();

  EXPECT_EQ(violations.load(), 0u);
  EXPECT_EQ(bad_pixels, 0u);
  EXPECT_EQ(out_of_order, 0u);
  EXPECT_EQ(frames + ready.dropped(), n);
  EXPECT_GT(frames, 0u);
  EXPECT_EQ(pointers(pool), ptrs);
  // Every slot is back: the producer can acquire all of them, each once.
  std::set<FramePool::Index> got;
  FramePool::Index i;
  while (pool.acquire(i)) got.insert(i);
  EXPECT_EQ(got.size(), pool.slots());
}

}  // namespace
}  // namespace trocar
