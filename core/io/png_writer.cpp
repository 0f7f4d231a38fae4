#include "core/io/png_writer.h"

#include <filesystem>
#include <opencv2/imgcodecs.hpp>

#include "core/util/error.h"

namespace trocar {

PngWriter::PngWriter(int threads, size_t max_pending)
    : max_pending_(std::max<size_t>(1, max_pending)) {
  for (int i = 0; i < threads; ++i) workers_.emplace_back([this] { work(); });
}

PngWriter::~PngWriter() {
  {
    std::lock_guard<std::mutex> lock(mutex_);
    stop_ = true;
  }
  work_cv_.notify_all();
  for (std::thread& t : workers_) t.join();
}

// Compression 1 with Huffman coding alone: on the simulator's textured tissue the smallest
// files and the fastest encode of zlib's strategies (1080p: 0.96 MB in ~36 ms against the
// default strategy's 1.14 MB in ~55 ms); the pixels are the same, PNG being lossless.
uint64_t PngWriter::encode(const Job& j) {
  const cv::Mat m(j.image.height, j.image.width, CV_8UC1, const_cast<uint8_t*>(j.image.data),
                  static_cast<size_t>(j.image.stride));
  bool ok = false;
  try {
    ok = cv::imwrite(j.path, m,
                     {cv::IMWRITE_PNG_COMPRESSION, 1, cv::IMWRITE_PNG_STRATEGY,
                      cv::IMWRITE_PNG_STRATEGY_HUFFMAN_ONLY});
  } catch (const cv::Exception& e) {
    throw InputError(j.path + ": cannot write image (" + e.what() + ")");
  }
  if (!ok) throw InputError(j.path + ": cannot write image");
  std::error_code ec;
  const auto size = std::filesystem::file_size(j.path, ec);
  if (ec) throw InputError(j.path + ": cannot write image (" + ec.message() + ")");
  return static_cast<uint64_t>(size);
}

void PngWriter::rethrow() {
  if (error_) std::rethrow_exception(error_);
}

void PngWriter::write(const ImageU8& image, const std::string& path) {
  if (workers_.empty()) {
    {
      std::lock_guard<std::mutex> lock(mutex_);
      rethrow();
    }
    const uint64_t n = encode({image, path});
    std::lock_guard<std::mutex> lock(mutex_);
    bytes_ += n;
    return;
  }
  std::unique_lock<std::mutex> lock(mutex_);
  room_cv_.wait(lock, [&] { return jobs_.size() < max_pending_ || error_; });
  rethrow();
  jobs_.push_back({image, path});
  lock.unlock();
  work_cv_.notify_one();
}

uint64_t PngWriter::finish() {
  std::unique_lock<std::mutex> lock(mutex_);
  room_cv_.wait(lock, [&] { return (jobs_.empty() && running_ == 0) || error_; });
  rethrow();
  return bytes_;
}

void PngWriter::work() {
  std::unique_lock<std::mutex> lock(mutex_);
  for (;;) {
    work_cv_.wait(lock, [&] { return stop_ || (!jobs_.empty() && !error_); });
    if (stop_) return;
    Job job = std::move(jobs_.front());
    jobs_.pop_front();
    ++running_;
    lock.unlock();
    uint64_t n = 0;
    std::exception_ptr failed;
    try {
      n = encode(job);
    } catch (...) {
      failed = std::current_exception();
    }
    job = Job{};  // the image's storage back to its owner before anyone waits on room
    lock.lock();
    --running_;
    bytes_ += n;
    if (failed && !error_) error_ = failed;
    room_cv_.notify_all();
  }
}

}  // namespace trocar
