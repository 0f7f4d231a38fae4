#pragma once
// One V4L2 capture device with streaming MMAP I/O, as the kernel's V4L2 API defines it:
//   open -> QUERYCAP (VIDEO_CAPTURE + STREAMING, else refused saying why) -> ENUM_FMT ->
//   S_FMT (the driver may adjust the request: what it returns is used, and a size or format
//   other than the one asked for is refused) -> S_PARM (frame rate) -> REQBUFS (MMAP; the
//   count may change) -> QUERYBUF + mmap -> QBUF all -> STREAMON; then, after poll says the fd
//   is readable, DQBUF / QBUF; close() undoes it all (STREAMOFF, munmap, REQBUFS 0, close).
// Every syscall goes through a V4l2Sys (the kernel, or the emulator in tests). open() and
// start() are set-up and throw V4l2Error; dequeue()/requeue() are the capture loop's and never
// throw or allocate.
#include <linux/videodev2.h>

#include <atomic>
#include <cstdint>
#include <stdexcept>
#include <string>
#include <vector>

#include "drivers/v4l2/pixel_format.h"
#include "drivers/v4l2/v4l2_sys.h"

namespace trocar {

/// What went wrong with a device, for the status line and the back-off decision.
enum class V4l2Fault {
  kNone,
  kMissing,     ///< no such device node (not plugged in, wrong path)
  kPermission,  ///< EACCES: the user is not in the device's group (video)
  kBusy,        ///< EBUSY: another process streams from it
  kNotCapture,  ///< not a V4L2 capture device with streaming I/O
  kFormat,      ///< the format, size or rate asked for is not offered
  kUnplugged,   ///< ENODEV/EIO while streaming
  kStall,       ///< no frame within the timeout
  kIo,          ///< any other failure
};
const char* toString(V4l2Fault f);

class V4l2Error : public std::runtime_error {
 public:
  V4l2Error(V4l2Fault fault, const std::string& what) : std::runtime_error(what), fault_(fault) {}
  V4l2Fault fault() const { return fault_; }

 private:
  V4l2Fault fault_;
};

struct V4l2Request {
  std::string path;
  PixelFormat format = PixelFormat::kYuyv;
  int width = 1920, height = 1080;
  double fps = 60;
  int buffers = 4;
  /// Exposure time, to move the driver's end- or start-of-frame stamp to mid-exposure (0:
  /// unknown, stamps are used as the driver gives them).
  int64_t exposure_ns = 0;
};

/// What the device agreed to.
struct V4l2Negotiated {
  std::string driver, card, bus;
  PixelFormat format = PixelFormat::kYuyv;
  int width = 0, height = 0;
  uint32_t bytes_per_line = 0, image_bytes = 0;
  double fps = 0;  ///< 0 when the driver does not say (no TIMEPERFRAME capability)
  int buffers = 0;
};

/// A filled buffer, valid until requeue(index).
struct V4l2Buffer {
  int index = -1;
  const uint8_t* data = nullptr;
  size_t bytes = 0;
  int64_t t_ns = 0;       ///< CLOCK_MONOTONIC, mid-exposure when the exposure is known
  uint32_t sequence = 0;  ///< the driver's frame counter
};

class V4l2Device {
 public:
  explicit V4l2Device(V4l2Sys& sys) : sys_(sys) {}
  ~V4l2Device() { close(); }
  V4l2Device(const V4l2Device&) = delete;
  V4l2Device& operator=(const V4l2Device&) = delete;

  /// Opens and configures the device (not yet streaming). Throws V4l2Error naming the path
  /// and what to do; everything opened so far is closed again.
  void open(const V4l2Request& request);
  /// Queues every buffer and starts streaming. Throws V4l2Error.
  void start();
  enum class Dq { kFrame, kNone, kDamaged, kFault };
  /// Non-blocking DQBUF. kNone: nothing ready (EAGAIN). kDamaged: the buffer carried
  /// V4L2_BUF_FLAG_ERROR or no data; it is requeued and counted. kFault: the device failed
  /// (errno in lastErrno(): ENODEV when unplugged).
  Dq dequeue(V4l2Buffer* out);
  /// QBUF of a buffer dequeue() returned. False if the device failed.
  bool requeue(int index);
  /// STREAMOFF, munmap, REQBUFS 0, close; safe in any state, never throws.
  void close();

  bool isOpen() const { return fd_ >= 0; }
  int fd() const { return fd_; }
  const V4l2Negotiated& negotiated() const { return neg_; }
  const std::string& path() const { return req_.path; }
  int lastErrno() const { return errno_; }
  /// Frames the driver skipped (gaps in `sequence`) and damaged buffers, since open().
  uint64_t sequenceGaps() const { return gaps_; }
  uint64_t damaged() const { return damaged_; }
  /// The driver's stamps are not CLOCK_MONOTONIC: buffers are stamped at DQBUF instead.
  bool stampedAtDequeue() const { return stamped_at_dequeue_.load(std::memory_order_relaxed); }

 private:
  [[noreturn]] void fail(V4l2Fault f, const std::string& what, int err);
  void queryCapabilities();
  void checkFormatOffered();
  void setFormat();
  void setFrameRate();
  void mapBuffers();
  int64_t stamp(const v4l2_buffer& b) const;

  V4l2Sys& sys_;
  V4l2Request req_;
  V4l2Negotiated neg_;
  int fd_ = -1;
  bool streaming_ = false;
  struct Mapped {
    void* addr = nullptr;
    size_t length = 0;
  };
  std::vector<Mapped> maps_;
  int errno_ = 0;
  uint32_t fourcc_ = 0;  ///< the requested format's fourcc as the device lists it
  bool have_sequence_ = false;
  std::atomic<bool> stamped_at_dequeue_{false};  ///< read by other threads (the summary)
  uint32_t last_sequence_ = 0;
  uint64_t gaps_ = 0, damaged_ = 0;
};

}  // namespace trocar
