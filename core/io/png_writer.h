#pragma once
// Writes grey PNGs on worker threads while the caller goes on (the simulator renders the next
// frame meanwhile): encoding a 1080p image takes ~40-55 ms, longer than rendering the pair.
// Offline only: it allocates and blocks.
#include <condition_variable>
#include <cstdint>
#include <deque>
#include <exception>
#include <mutex>
#include <string>
#include <thread>
#include <vector>

#include "core/types/image.h"

namespace trocar {

class PngWriter {
 public:
  /// `threads` workers (0: write() encodes on the caller's thread); write() waits while
  /// `max_pending` images are queued.
  PngWriter(int threads, size_t max_pending);
  /// Stops the workers; images still queued are not written (finish() first to keep them).
  ~PngWriter();
  PngWriter(const PngWriter&) = delete;
  PngWriter& operator=(const PngWriter&) = delete;

  /// Queues `image` for `path`. It shares the image's storage, so the caller must not write
  /// into it again (ImageU8::allocate gives a new buffer while this one is shared). Throws the
  /// InputError of an earlier write that failed, naming its file.
  void write(const ImageU8& image, const std::string& path);
  /// Waits for every queued image; throws the first failure. The bytes of all files written.
  uint64_t finish();

 private:
  struct Job {
    ImageU8 image;
    std::string path;
  };
  static uint64_t encode(const Job& job);  ///< throws InputError
  void work();
  void rethrow();  ///< with mutex_ held

  size_t max_pending_;
  std::mutex mutex_;
  std::condition_variable work_cv_, room_cv_;
  std::deque<Job> jobs_;
  int running_ = 0;
  bool stop_ = false;
  uint64_t bytes_ = 0;
  std::exception_ptr error_;
  std::vector<std::thread> workers_;
};

}  // namespace trocar
