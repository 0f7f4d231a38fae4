#include "core/io/frame_decoder.h"

#include <sys/resource.h>
#include <unistd.h>

#include <atomic>
#include <stdexcept>
#include <utility>

namespace trocar {

namespace {
constexpr int kWorkerNice = 5;
constexpr size_t kSpareBuffers = 16;  ///< kept for reuse; more are freed
}  // namespace

// Buffers whose last user let go, waiting to be handed out again. Each buffer's deleter holds
// the pool, so the pool outlives the decoder while frames it decoded are still in use.
class FrameDecoder::BufferPool : public std::enable_shared_from_this<BufferPool> {
 public:
  std::shared_ptr<std::vector<uint8_t>> get(size_t bytes) {
    std::unique_ptr<std::vector<uint8_t>> v;
    {
      std::lock_guard<std::mutex> lock(mutex_);
      for (size_t i = 0; i < spare_.size() && !v; ++i) {
        if (spare_[i]->size() != bytes) continue;
        v = std::move(spare_[i]);
        spare_.erase(spare_.begin() + static_cast<long>(i));
      }
    }
    if (!v) {
      v = std::make_unique<std::vector<uint8_t>>(bytes);
      ++allocated_;
    }
    std::shared_ptr<BufferPool> self = shared_from_this();
    return {v.release(), [self](std::vector<uint8_t>* b) { self->give(b); }};
  }
  size_t allocated() const { return allocated_.load(); }

 private:
  void give(std::vector<uint8_t>* b) {
    std::unique_ptr<std::vector<uint8_t>> owned(b);
    std::lock_guard<std::mutex> lock(mutex_);
    if (spare_.size() < kSpareBuffers) spare_.push_back(std::move(owned));
  }

  std::mutex mutex_;
  std::vector<std::unique_ptr<std::vector<uint8_t>>> spare_;
  std::atomic<size_t> allocated_{0};
};

FrameDecoder::FrameDecoder(const EurocReader& reader, int threads)
    : reader_(reader), pool_(std::make_shared<BufferPool>()) {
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
      prepare(frame);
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

size_t FrameDecoder::buffersAllocated() const { return pool_->allocated(); }

size_t FrameDecoder::pending() const {
  std::lock_guard<std::mutex> lock(mutex_);
  return jobs_.size();
}

// loadFrame keeps a buffer of the right size that only this frame holds (ImageU8::allocate).
void FrameDecoder::prepare(StereoFrame* frame) {
  const SequenceCalibration& calib = reader_.calibration();
  const PinholeRadtan* cams[2] = {&calib.rig.cam0, &calib.rig.cam1};
  ImageU8* images[2] = {&frame->left, &frame->right};
  for (int c = 0; c < 2; ++c) {
    ImageU8& im = *images[c];
    im = ImageU8();
    im.width = cams[c]->width;
    im.height = cams[c]->height;
    im.stride = im.width;
    im.storage = pool_->get(static_cast<size_t>(im.width) * static_cast<size_t>(im.height));
    im.data = im.storage->data();
  }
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
      prepare(&job->frame);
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
