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

// Huffman coding alone, and no compression level: OpenCV's encoder then filters every row with
// Sub and deflates at level 1 (grfmt_png.cpp; a level given switches on libpng's adaptive
// filters, mostly Paeth here). On the simulator's tissue at 1080p: 1.08 MB in 15 ms and 12.2 ms
// to decode, against 1.00 MB in 35 ms and 13.5 ms with level 1 and adaptive filters, and
// 1.18 MB in 42 ms with zlib's default strategy. The pixels are the same, PNG being lossless.
uint64_t PngWriter::encode(const Job& j) {
  const cv::Mat m(j.image.height, j.image.width, CV_8UC1, const_cast<uint8_t*>(j.image.data),
                  static_cast<size_t>(j.image.stride));
  bool ok = false;
  try {
    ok = cv::imwrite(j.path, m, {cv::IMWRITE_PNG_STRATEGY, cv::IMWRITE_PNG_STRATEGY_HUFFMAN_ONLY});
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
