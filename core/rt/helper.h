#pragma once
// One job at a time handed from a real-time thread to a helper thread, then waited for: the
// odometry tracks the right eye on its helper while it tracks the left itself. No allocation
// and no lock: one atomic state word, and a futex on it for either side to sleep on.
//
// A helper that does not take a job in time (gone, starved by the scheduler, never started) is
// not waited for: the caller takes the job back and runs it itself, so the step is slower but
// its result the same, never lost and never hung. A job the helper has started is waited for
// to its end: from then on it is only the job's own time.
//
// A helper asleep between frames may take milliseconds to wake on a VM (an idle vCPU is
// halted); prewake() lets the caller start that early, and the helper then waits spinning,
// for at most kWarmSpinNs, for the job to come.
#include <linux/futex.h>
#include <sys/syscall.h>
#include <time.h>
#include <unistd.h>

#include <atomic>
#include <cstdint>

#include "core/rt/clock.h"

namespace trocar {

class Helper {
 public:
  using Job = void (*)(void* arg);

  Helper() = default;
  Helper(const Helper&) = delete;
  Helper& operator=(const Helper&) = delete;

  // ---- the caller (one thread) ----

  /// A job will be posted soon: wakes a sleeping helper, which then spins for it (at most
  /// kWarmSpinNs). Nothing happens if a job is in flight.
  void prewake() {
    uint32_t s = kIdle;
    if (state_.compare_exchange_strong(s, kWarm, std::memory_order_acq_rel)) wake();
  }

  /// Hands job(arg) to the helper. One job at a time: finish() it before the next post().
  void post(Job job, void* arg) {  // from kIdle or kWarm
    job_ = job;
    arg_ = arg;
    state_.store(kPosted, std::memory_order_release);
    wake();
  }

  /// Returns once the posted job has run: on the helper (true), or here (false) when the
  /// helper had not taken it within pickup_timeout_ns of this call.
  bool finish(int64_t pickup_timeout_ns) {
    const int64_t deadline = monotonicNs() + pickup_timeout_ns;
    for (;;) {
      uint32_t s = state_.load(std::memory_order_acquire);
      if (s == kDone) {
        state_.store(kIdle, std::memory_order_relaxed);
        return true;
      }
      if (s == kIdle || s == kWarm) return false;  // nothing posted: nothing to wait for
      const int64_t left = deadline - monotonicNs();
      if (s == kPosted && left <= 0) {
        if (state_.compare_exchange_strong(s, kIdle, std::memory_order_acq_rel)) {
          taken_back_.fetch_add(1, std::memory_order_relaxed);
          job_(arg_);
          return false;
        }
        continue;  // the helper took it meanwhile: wait for it to end
      }
      // Posted: sleep at most until the deadline; running: until it is done (woken by it).
      sleepWhile(s, s == kPosted ? left : kRunningPollNs);
    }
  }

  /// Jobs the caller took back from a helper that was late to take them.
  uint64_t takenBack() const { return taken_back_.load(std::memory_order_relaxed); }

  // ---- the helper thread ----

  /// Runs posted jobs until stop(); sleeps in between.
  void serve() {
    for (;;) {
      uint32_t s = state_.load(std::memory_order_acquire);
      if (stop_.load(std::memory_order_acquire)) return;
      if (s == kPosted && state_.compare_exchange_strong(s, kRunning, std::memory_order_acq_rel)) {
        job_(arg_);
        served_.fetch_add(1, std::memory_order_relaxed);
        state_.store(kDone, std::memory_order_release);
        wake();
        continue;
      }
      if (s == kWarm) {
        spinWhile(kWarm, kWarmSpinNs);
        uint32_t w = kWarm;  // no post came: back to sleep (a post meanwhile is taken above)
        state_.compare_exchange_strong(w, kIdle, std::memory_order_acq_rel);
        continue;
      }
      sleepWhile(s, kIdlePollNs);
    }
  }
  /// Makes serve() return (from any thread); a job it runs is finished first.
  void stop() {
    stop_.store(true, std::memory_order_release);
    wake();  // a helper that went to sleep just before sees it within kIdlePollNs
  }
  uint64_t served() const { return served_.load(std::memory_order_relaxed); }

 private:
  enum : uint32_t { kIdle, kWarm, kPosted, kRunning, kDone };
  static constexpr int64_t kRunningPollNs = 1'000'000;
  static constexpr int64_t kWarmSpinNs = 1'000'000;
  static constexpr int64_t kIdlePollNs = 100'000'000;

  uint32_t* word() { return reinterpret_cast<uint32_t*>(&state_); }
  void wake() { syscall(SYS_futex, word(), FUTEX_WAKE_PRIVATE, INT32_MAX, nullptr, nullptr, 0); }
  /// Sleeps while the state is still `seen`, at most timeout_ns (spurious returns allowed).
  void sleepWhile(uint32_t seen, int64_t timeout_ns) {
    if (timeout_ns <= 0) return;
    const timespec ts{static_cast<time_t>(timeout_ns / 1'000'000'000),
                      static_cast<long>(timeout_ns % 1'000'000'000)};
    syscall(SYS_futex, word(), FUTEX_WAIT_PRIVATE, seen, &ts, nullptr, 0);
  }
  /// Spins while the state is still `seen`, at most timeout_ns.
  void spinWhile(uint32_t seen, int64_t timeout_ns) {
    const int64_t deadline = monotonicNs() + timeout_ns;
    while (state_.load(std::memory_order_acquire) == seen && monotonicNs() < deadline) {
#if defined(__x86_64__) || defined(__i386__)
      __builtin_ia32_pause();
#endif
    }
  }
  static_assert(sizeof(std::atomic<uint32_t>) == sizeof(uint32_t));

  std::atomic<uint32_t> state_{kIdle};
  std::atomic<bool> stop_{false};
  // Written by the caller before the release store of kPosted, read by whoever takes the job
  // after its acquire: never raced.
  Job job_ = nullptr;
  void* arg_ = nullptr;
  std::atomic<uint64_t> taken_back_{0}, served_{0};
};

}  // namespace trocar
