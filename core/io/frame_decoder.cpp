#include "core/io/frame_decoder.h"

#include <sys/resource.h>
#include <unistd.h>

#include <stdexcept>
#include <utility>

namespace trocar {

namespace {
constexpr int kWorkerNice = 5;
}  // namespace

FrameDecoder::FrameDecoder(const EurocReader& reader, int threads) : reader_(reader) {
  for (int i = 0; i < threads; ++i) workers_.emplace_back([this] { work(); });
}

FrameDecoder::~FrameDecoder() {
  {
    std::lock_guard<std::mutex> lock(mutex_);
    stop_ = true;
  }
  work_cv_.notify_all();
  for (std::thread& t : workers_) t.join();
}

void FrameDecoder::request(const SequenceEvent& frame) {
  auto job = std::make_unique<Job>();
  job->event = frame;
  {
    std::lock_guard<std::mutex> lock(mutex_);
    jobs_.push_back(std::move(job));
  }
  work_cv_.notify_one();
}

void FrameDecoder::take(StereoFrame* frame) {
  std::unique_ptr<Job> job;
  {
    std::unique_lock<std::mutex> lock(mutex_);
    if (jobs_.empty()) throw std::logic_error("FrameDecoder::take: no frame requested");
    if (workers_.empty()) {
      job = std::move(jobs_.front());
      jobs_.pop_front();
      lock.unlock();
      reader_.loadFrame(job->event, frame);  // no workers: on the caller's thread
      return;
    }
    done_cv_.wait(lock, [&] { return jobs_.front()->done; });
    job = std::move(jobs_.front());
    jobs_.pop_front();
  }
  if (job->error) std::rethrow_exception(job->error);
  *frame = std::move(job->frame);
}

size_t FrameDecoder::pending() const {
  std::lock_guard<std::mutex> lock(mutex_);
  return jobs_.size();
}

// Each worker takes the oldest job nobody has started, so frames finish roughly in order and
// the one the tracker waits for is always being worked on.
void FrameDecoder::work() {
  // Below the tracker: it then runs when it has a frame, and its timings stay its own.
  setpriority(PRIO_PROCESS, static_cast<id_t>(gettid()), kWorkerNice);
  std::unique_lock<std::mutex> lock(mutex_);
  for (;;) {
    Job* job = nullptr;
    work_cv_.wait(lock, [&] {
      if (stop_) return true;
      for (auto& j : jobs_)
        if (!j->started) return (job = j.get()) != nullptr;
      return false;
    });
    if (stop_) return;
    job->started = true;
    lock.unlock();
    try {
      reader_.loadFrame(job->event, &job->frame);
    } catch (...) {
      job->error = std::current_exception();
    }
    lock.lock();
    job->done = true;
    done_cv_.notify_all();
  }
}

}  // namespace trocar
