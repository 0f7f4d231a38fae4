// The real-time plumbing: SPSC ring push/pop (one thread, and a producer thread racing the
// consumer), the latest-wins mailbox, and publishing / reading a pose in shared memory.
#include <benchmark/benchmark.h>
#include <unistd.h>

#include <atomic>
#include <cstdint>
#include <string>
#include <thread>

#include "core/publish/pose_shm.h"
#include "core/publish/pose_shm_writer.h"
#include "core/rt/latest.h"
#include "core/rt/spsc_ring.h"

namespace {

using trocar::Overflow;
using trocar::SpscRing;

struct Item {  // the size of a small message (an index plus a time stamp and a sequence)
  uint64_t seq, t_ns, index;
};

template <Overflow kPolicy>
void BM_SpscRing_PushPop_OneThread(benchmark::State& state) {
  SpscRing<Item, kPolicy> ring(1024);
  Item in{0, 0, 0}, out{};
  for (auto _ : state) {
    ++in.seq;
    ring.try_push(in);
    ring.try_pop(out);
    benchmark::DoNotOptimize(out);
  }
  state.SetItemsProcessed(state.iterations());
}

// The consumer is the benchmark loop; a producer thread keeps the ring fed. Items per second is
// what crosses between the threads (on a 2-core machine shared with others: an indication).
template <Overflow kPolicy>
void BM_SpscRing_Transfer_TwoThreads(benchmark::State& state) {
  SpscRing<Item, kPolicy> ring(1024);
  std::atomic<bool> stop{false};
  std::thread producer([&] {
    Item in{0, 0, 0};
    while (!stop.load(std::memory_order_relaxed)) {
      ++in.seq;
      if (!ring.try_push(in)) std::this_thread::yield();
    }
  });
  Item out{};
  uint64_t got = 0;
  for (auto _ : state) {
    while (!ring.try_pop(out)) std::this_thread::yield();  // the cores may be shared
    ++got;
    benchmark::DoNotOptimize(out);
  }
  stop.store(true);
  producer.join();
  state.SetItemsProcessed(static_cast<int64_t>(got));
  state.counters["dropped_per_item"] =
      static_cast<double>(ring.dropped()) / static_cast<double>(got ? got : 1);
}

void BM_Latest_PublishTake(benchmark::State& state) {
  struct Window {
    double poses[16][7];
  };
  trocar::Latest<Window> box;
  Window w{};
  for (auto _ : state) {
    w.poses[0][0] += 1;
    box.publish(w);
    benchmark::DoNotOptimize(box.take());
  }
}

std::string benchSegment() { return "/trocar-bench-" + std::to_string(getpid()); }

void BM_PoseShm_Publish(benchmark::State& state) {
  trocar::PoseShmOptions o;
  o.name = benchSegment();
  trocar::PoseShmWriter w(o);
  trocar_pose p{};
  p.q_w_c[3] = 1;
  for (auto _ : state) {
    ++p.t_ns;
    benchmark::DoNotOptimize(w.publish(p));
  }
  state.SetItemsProcessed(state.iterations());
}

void BM_PoseShm_ReadLatest(benchmark::State& state) {
  trocar::PoseShmOptions o;
  o.name = benchSegment();
  trocar::PoseShmWriter w(o);
  trocar_pose p{};
  w.publish(p);
  trocar_pose_reader r;
  if (trocar_pose_reader_open(&r, o.name.c_str()) != TROCAR_SHM_OK) {
    state.SkipWithError("cannot open the segment");
    return;
  }
  for (auto _ : state) {
    benchmark::DoNotOptimize(trocar_pose_read_latest(&r, &p));
  }
  trocar_pose_reader_close(&r);
}

BENCHMARK(BM_SpscRing_PushPop_OneThread<Overflow::kDropNewest>);
BENCHMARK(BM_SpscRing_PushPop_OneThread<Overflow::kDropOldest>);
BENCHMARK(BM_SpscRing_Transfer_TwoThreads<Overflow::kDropNewest>)->UseRealTime();
BENCHMARK(BM_SpscRing_Transfer_TwoThreads<Overflow::kDropOldest>)->UseRealTime();
BENCHMARK(BM_Latest_PublishTake);
BENCHMARK(BM_PoseShm_Publish);
BENCHMARK(BM_PoseShm_ReadLatest);

}  // namespace
