// The odometry's per-frame path allocates nothing once warmed up. Checked by interposing the C
// allocator in this test binary: every malloc/calloc/realloc/memalign/posix_memalign/
// aligned_alloc of any library (OpenCV included; operator new goes through malloc) is counted
// while the counter is armed, i.e. across Odometry::process() of non-keyframe frames.
#include <execinfo.h>
#include <gtest/gtest.h>
#include <unistd.h>

#include <atomic>
#include <cerrno>
#include <cstdlib>
#include <deque>
#include <opencv2/core/utility.hpp>
#include <thread>

#include "core/odometry/odometry.h"
#include "core/rt/helper.h"
#include "core/sim/export.h"
#include "core/sim/simulator.h"

extern "C" {
void* __libc_malloc(size_t);
void* __libc_calloc(size_t, size_t);
void* __libc_realloc(void*, size_t);
void* __libc_memalign(size_t, size_t);
void __libc_free(void*);
}

namespace {
std::atomic<bool> g_armed{false};
std::atomic<long> g_count{0};
std::atomic<int> g_traces{0};
int g_max_traces = 0;

// With TROCAR_ALLOC_TRACES=N the first allocations of an armed call are kept as backtraces
// (without allocating) and printed if the call turns out to be under test.
constexpr int kTraceSlots = 8, kTraceDepth = 24;
void* g_trace[kTraceSlots][kTraceDepth];
int g_trace_len[kTraceSlots];
bool g_tracing = false;

void note() {
  if (!g_armed.load(std::memory_order_relaxed)) return;
  const long k = g_count.fetch_add(1, std::memory_order_relaxed);
  if (g_tracing && k < kTraceSlots) g_trace_len[k] = backtrace(g_trace[k], kTraceDepth);
}

void printTraces() {
  if (!g_tracing || g_traces.fetch_add(1) >= g_max_traces) return;
  for (long k = 0; k < std::min<long>(g_count.load(), kTraceSlots); ++k) {
    static const char sep[] = "---- allocation in a step under test:\n";
    (void)!write(2, sep, sizeof(sep) - 1);
    backtrace_symbols_fd(g_trace[k], g_trace_len[k], 2);
  }
}
}  // namespace

extern "C" {
void* malloc(size_t n) {
  note();
  return __libc_malloc(n);
}
void* calloc(size_t a, size_t b) {
  note();
  return __libc_calloc(a, b);
}
void* realloc(void* p, size_t n) {
  note();
  return __libc_realloc(p, n);
}
void free(void* p) { __libc_free(p); }
void* memalign(size_t a, size_t n) {
  note();
  return __libc_memalign(a, n);
}
void* aligned_alloc(size_t a, size_t n) {
  note();
  return __libc_memalign(a, n);
}
int posix_memalign(void** out, size_t a, size_t n) {
  note();
  void* p = __libc_memalign(a, n);
  if (!p) return ENOMEM;
  *out = p;
  return 0;
}
}

using namespace trocar;

namespace {

// The interposer itself must see allocations, or the test below could never fail.
TEST(NoAlloc, CounterSeesAllocations) {
  g_count = 0;
  g_armed = true;
  std::vector<int>* v = new std::vector<int>(1000);
  cv::Mat m(100, 100, CV_8UC1);
  g_armed = false;
  delete v;
  EXPECT_GE(g_count.load(), 3);
}

void runAndCount(const char* width, const char* height, bool eye_helper = false) {
  cv::setNumThreads(1);  // as in the daemon's odometry thread
  Simulator sim(loadScenario("sweep", {std::string("camera.width=") + width,
                                       std::string("camera.height=") + height, "duration_s=2.5"}));
  Odometry odo(calibrationOf(sim), OdometryOptions{});
  odo.expectIr(true);
  // The helper's thread counts too (the counter is global): its eye must not allocate either.
  Helper helper;
  std::thread helper_thread;
  if (eye_helper) {
    helper_thread = std::thread([&] { helper.serve(); });
    odo.useHelper(&helper);
  }
  std::deque<int64_t> queue;
  StereoFrame frame;
  int frames = 0, counted = 0, tracking = 0;
  long allocations = 0;
  auto process = [&](int64_t k) {
    sim.renderFrame(k, frame);
    const bool warm = ++frames > 60;
    g_count = 0;
    g_armed = warm;
    const OdometryEstimate e = odo.process(frame);
    g_armed = false;
    if (warm && !e.keyframe) {
      if (g_count.load() > 0) printTraces();
      allocations += g_count.load();
      ++counted;
      tracking += e.status == TrackingStatus::kTracking;
    }
  };
  long sample_allocations = 0;
  SimEvent ev;
  while (sim.next(ev)) {
    // Samples go in on the odometry thread too: they must not allocate either.
    g_count = 0;
    g_armed = frames > 60;
    if (ev.kind == SimEvent::Kind::kImu) odo.addImu(ev.imu);
    if (ev.kind == SimEvent::Kind::kMag) odo.addMag(ev.mag);
    if (ev.kind == SimEvent::Kind::kIr) odo.addIr(ev.ir);
    g_armed = false;
    if (g_count.load() > 0) printTraces();
    sample_allocations += g_count.load();
    if (ev.kind == SimEvent::Kind::kFrame) queue.push_back(ev.index);
    while (!queue.empty() && odo.ready(sim.frameTime(queue.front())))
      process(queue.front()), queue.pop_front();
  }
  for (int64_t k : queue) process(k);
  if (eye_helper) {
    helper.stop();
    helper_thread.join();
    EXPECT_GT(helper.served(), 0u);
  }
  ASSERT_GE(counted, 40);
  EXPECT_GE(tracking, counted * 9 / 10) << "the path under test must be the tracking one";
  EXPECT_EQ(allocations, 0) << "allocations in " << counted << " warmed-up tracking steps";
  EXPECT_EQ(sample_allocations, 0) << "allocations adding IMU, magnetometer and IR samples";
}

TEST(NoAlloc, TrackingStepAllocatesNothing) {
  const char* env = std::getenv("TROCAR_ALLOC_TRACES");
  g_max_traces = env ? std::atoi(env) : 0;
  g_tracing = g_max_traces > 0;
  void* warm[1];
  backtrace(warm, 1);  // loads libgcc's unwinder before anything is armed
  runAndCount("640", "360");
}

TEST(NoAlloc, TrackingStepAllocatesNothingWhenDownsampling) { runAndCount("1280", "720"); }

TEST(NoAlloc, TrackingStepAllocatesNothingWithTheEyeHelper) { runAndCount("640", "360", true); }

}  // namespace
