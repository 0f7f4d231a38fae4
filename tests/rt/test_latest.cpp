// Tests for core/rt/latest.h: the reader only ever sees whole values (a checksum over a payload
// larger than any atomic), never an older value after a newer one, and always the last one in the
// end; a take with nothing new returns nothing.
#include <gtest/gtest.h>

#include <array>
#include <cstdint>
#include <thread>

#include "core/rt/latest.h"
#include "tests/rt/stress.h"

namespace trocar {
namespace {

struct Window {
  uint64_t n = 0;
  std::array<uint64_t, 29> words{};
  uint64_t checksum = 0;

  static Window make(uint64_t n) {
    Window w;
    w.n = n;
    uint64_t x = n * 0x9e3779b97f4a7c15ull + 1;
    for (auto& v : w.words) {
      x ^= x << 13, x ^= x >> 7, x ^= x << 17;
      v = x;
    }
    w.checksum = w.sum();
    return w;
  }
  uint64_t sum() const {
    uint64_t s = n;
    for (uint64_t v : words) s = s * 31 + v;
    return s;
  }
  bool intact() const { return checksum == sum(); }
};

TEST(Latest, TakeReturnsOnlyNewValues) {
  Latest<int> box(7);
  EXPECT_EQ(box.take(), nullptr);
  EXPECT_EQ(box.current(), 7);
  box.publish(1);
  box.publish(2);
  const int* v = box.take();
  ASSERT_NE(v, nullptr);
  EXPECT_EQ(*v, 2);  // latest wins: 1 is never seen
  EXPECT_EQ(box.take(), nullptr);
  EXPECT_EQ(box.current(), 2);
  box.back() = 3;  // in-place writing
  box.publish();
  int out = 0;
  EXPECT_TRUE(box.try_take(out));
  EXPECT_EQ(out, 3);
  EXPECT_FALSE(box.try_take(out));
  EXPECT_EQ(box.published(), 3u);
}

TEST(Latest, TheWriterNeverWritesTheBufferTheReaderHolds) {
  Latest<int> box(0);
  box.publish(1);
  const int* held = box.take();
  ASSERT_NE(held, nullptr);
  for (int i = 2; i < 50; ++i) {
    box.back() = -1;  // would show through `held` if back() aliased the reader's buffer
    box.publish(i);
    EXPECT_EQ(*held, 1);
  }
}

TEST(LatestStress, NeverTornNeverOlderAlwaysTheLastInTheEnd) {
  const uint64_t n = 250'000 * stress::kScale;
  Latest<Window> box(Window::make(0));
  std::thread writer([&] {
    for (uint64_t i = 1; i <= n; ++i) {
      box.back() = Window::make(i);
      box.publish();
    }
  });
  uint64_t last = 0, takes = 0, torn = 0, older = 0;
  while (last < n) {
    const Window* w = box.take();
    if (!w) continue;
    ++takes;
    if (!w->intact()) ++torn;
    if (w->n <= last) ++older;
    last = w->n;
  }
  writer.join();
  EXPECT_EQ(torn, 0u);
  EXPECT_EQ(older, 0u);
  EXPECT_EQ(last, n);
  EXPECT_EQ(box.take(), nullptr);
  EXPECT_EQ(box.published(), n);
  EXPECT_GT(takes, 0u);
  EXPECT_LE(takes, n);
}

}  // namespace
}  // namespace trocar
