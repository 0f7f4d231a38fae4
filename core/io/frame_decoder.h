#pragma once
// Decodes a sequence's stereo frames ahead of their use, on worker threads, and hands them out
// in the order they were asked for. `trocar replay` spent three quarters of its time in PNG
// decoding on the thread that also tracks; with the decode beside it the tracker waits only
// when the workers fall behind. The pixel buffers come back to the decoder when the last frame
// using them is dropped, and are decoded into again: a fresh 2 MB buffer per eye cost a
// page fault per 4 KB (13 % of a 1080p replay's CPU). Offline only: it allocates and blocks.
#include <condition_variable>
#include <cstdint>
#include <deque>
#include <exception>
#include <memory>
#include <mutex>
#include <thread>
#include <vector>

#include "core/io/euroc.h"
#include "core/types/messages.h"

namespace trocar {

class FrameDecoder {
 public:
  /// `reader` loads the images (EurocReader::loadFrame) and must outlive the decoder. With 0
  /// threads take() decodes on the caller's thread, as if there were no decoder.
  FrameDecoder(const EurocReader& reader, int threads);
  /// Stops the workers: a frame being decoded is finished, the ones not started are dropped.
  ~FrameDecoder();
  FrameDecoder(const FrameDecoder&) = delete;
  FrameDecoder& operator=(const FrameDecoder&) = delete;

  /// Queues a kFrame event for decoding; never waits.
  void request(const SequenceEvent& frame);
  /// The oldest requested frame not yet taken, waiting for its decode. Rethrows the error its
  /// decode raised (InputError naming the file); a frame never requested is a logic error.
  void take(StereoFrame* frame);
  /// Requested and not yet taken.
  size_t pending() const;
  /// Pixel buffers allocated so far (the others were buffers of dropped frames, used again).
  size_t buffersAllocated() const;

 private:
  struct Job {
    SequenceEvent event;
    StereoFrame frame;
    std::exception_ptr error;
    bool started = false, done = false;
  };
  class BufferPool;
  void work();
  void prepare(StereoFrame* frame);  ///< pooled buffers of the calibration's sizes

  const EurocReader& reader_;
  std::shared_ptr<BufferPool> pool_;  ///< shared with every buffer handed out
  mutable std::mutex mutex_;
  std::condition_variable work_cv_, done_cv_;
  std::deque<std::unique_ptr<Job>> jobs_;  ///< in request order; the front is taken next
  bool stop_ = false;
  std::vector<std::thread> workers_;
};

}  // namespace trocar
