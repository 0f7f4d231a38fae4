// Tests for core/rt/helper.h: a posted job runs exactly once, on the helper when it serves and
// on the caller when it does not; its writes are seen by the caller after finish(); stop()
// ends serve() with nothing posted.
#include <gtest/gtest.h>

#include <atomic>
#include <chrono>
#include <cstdint>
#include <thread>

#include "core/rt/helper.h"
#include "tests/rt/stress.h"

namespace trocar {
namespace {

struct Work {
  uint64_t in = 0;
  uint64_t out = 0;  // plain: the caller reads it after finish() only
  std::thread::id ran_on;
  uint64_t runs = 0;
  static void run(void* arg) {
    auto* w = static_cast<Work*>(arg);
    w->out = w->in * 0x9e3779b97f4a7c15ull + 1;
    w->ran_on = std::this_thread::get_id();
    ++w->runs;
  }
};

TEST(Helper, RunsPostedJobsOnItsThread) {
  Helper h;
  std::thread helper([&] { h.serve(); });
  Work w;
  uint64_t on_helper = 0;
  const uint64_t n = 20'000 * stress::kScale;
  for (uint64_t i = 0; i < n; ++i) {
    w.in = i;
    h.post(&Work::run, &w);
    // A generous pickup time: on a loaded machine the helper may wake late, and then the job is
    // run here, which is also correct (counted below).
    const bool helped = h.finish(50'000'000);
    ASSERT_EQ(w.out, i * 0x9e3779b97f4a7c15ull + 1) << i;
    ASSERT_EQ(w.runs, i + 1) << "a job ran twice or not at all";
    on_helper += helped;
    if (helped) {
      EXPECT_NE(w.ran_on, std::this_thread::get_id());
    }
  }
  h.stop();
  helper.join();
  EXPECT_EQ(on_helper + h.takenBack(), n);
  EXPECT_EQ(h.served(), on_helper);
  EXPECT_GT(on_helper, n / 2) << "the helper served almost nothing";
}

// No helper thread at all (it died, or was never started): each job is taken back after the
// pickup time and run on the caller; nothing hangs.
TEST(Helper, WithoutAHelperTheCallerRunsTheJob) {
  Helper h;
  Work w;
  for (uint64_t i = 0; i < 5; ++i) {
    w.in = i;
    h.post(&Work::run, &w);
    EXPECT_FALSE(h.finish(1'000'000));
    EXPECT_EQ(w.out, i * 0x9e3779b97f4a7c15ull + 1);
    EXPECT_EQ(w.ran_on, std::this_thread::get_id());
  }
  EXPECT_EQ(h.takenBack(), 5u);
  EXPECT_EQ(w.runs, 5u);
  // finish() with nothing posted returns at once, and runs nothing.
  EXPECT_FALSE(h.finish(1'000'000'000));
  EXPECT_EQ(w.runs, 5u);
}

// A zero pickup time races the take-back against the helper's pickup on every job: whichever
// wins, the job runs once.
TEST(Helper, TakeBackRacingThePickupRunsEachJobOnce) {
  Helper h;
  std::thread helper([&] { h.serve(); });
  Work w;
  const uint64_t n = 20'000 * stress::kScale;
  for (uint64_t i = 0; i < n; ++i) {
    w.in = i;
    h.post(&Work::run, &w);
    h.finish(0);
    ASSERT_EQ(w.runs, i + 1);
    ASSERT_EQ(w.out, i * 0x9e3779b97f4a7c15ull + 1);
  }
  h.stop();
  helper.join();
  EXPECT_EQ(h.served() + h.takenBack(), n);
}

// prewake() before some posts, none before others, and some never followed by a post (the
// helper spins, gives up after kWarmSpinNs and sleeps): every job still runs exactly once,
// raced against a zero pickup time.
TEST(Helper, PrewakeBeforeAPostOrWithoutOneRunsEachJobOnce) {
  Helper h;
  std::thread helper([&] { h.serve(); });
  Work w;
  const uint64_t n = 20'000 * stress::kScale;
  for (uint64_t i = 0; i < n; ++i) {
    if (i % 3 != 0) h.prewake();
    if (i % 1000 == 7) {  // a prewake that no post follows in time
      std::this_thread::sleep_for(std::chrono::milliseconds(2));
      EXPECT_FALSE(h.finish(0)) << "nothing was posted";
      h.prewake();
    }
    w.in = i;
    h.post(&Work::run, &w);
    h.finish(0);
    ASSERT_EQ(w.runs, i + 1);
    ASSERT_EQ(w.out, i * 0x9e3779b97f4a7c15ull + 1);
  }
  h.prewake();  // and one left pending at the stop
  h.stop();
  helper.join();
  EXPECT_EQ(h.served() + h.takenBack(), n);
}

// Without a helper thread a prewake changes nothing: the job is taken back and run here.
TEST(Helper, PrewakeWithoutAHelperTakesTheJobBack) {
  Helper h;
  Work w;
  h.prewake();
  EXPECT_FALSE(h.finish(1'000'000'000)) << "a prewake is not a job";
  EXPECT_EQ(w.runs, 0u);
  h.prewake();
  h.post(&Work::run, &w);
  EXPECT_FALSE(h.finish(1'000'000));
  EXPECT_EQ(w.runs, 1u);
  EXPECT_EQ(w.ran_on, std::this_thread::get_id());
  EXPECT_EQ(h.takenBack(), 1u);
}

TEST(Helper, StopEndsServeWithNothingPosted) {
  Helper h;
  std::atomic<bool> returned{false};
  std::thread helper([&] {
    h.serve();
    returned = true;
  });
  h.stop();
  helper.join();
  EXPECT_TRUE(returned);
  EXPECT_EQ(h.served(), 0u);
}

}  // namespace
}  // namespace trocar
