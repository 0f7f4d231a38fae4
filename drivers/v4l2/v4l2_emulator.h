#pragma once
// An in-process V4L2 capture device emulator behind the driver's syscall seam: the real
// driver code (V4l2Device, StereoCapture) runs against it in the tests and in the emulated
// live source, where no camera exists. It honours the kernel's rules as
// Documentation/userspace-api/media/v4l describes them and vb2 implements them:
//   - QUERYCAP with the spec's capabilities; ENUM_FMT / ENUM_FRAMESIZES / ENUM_FRAMEINTERVALS
//     (discrete); S_FMT and TRY_FMT never fail for a format or size they do not offer but
//     adjust the request to the nearest offered one; S_PARM picks the nearest offered rate.
//   - One owner per device: the file that called REQBUFS; any other gets EBUSY, as does S_FMT
//     while buffers are allocated or streaming, and REQBUFS(0) while buffers are mapped.
//   - MMAP buffers only (USERPTR/DMABUF: EINVAL); the buffer state machine: QBUF of a buffer
//     that is queued or not dequeued, or a bad index: EINVAL; DQBUF before STREAMON: EINVAL,
//     with nothing done on a non-blocking file: EAGAIN; STREAMOFF returns every buffer.
//   - poll(): POLLIN when a buffer is done; POLLERR before STREAMON or before the first QBUF
//     after STREAMON/REQBUFS (vb2's waiting_for_buffers; an empty queue later just waits);
//     POLLERR|POLLHUP|POLLPRI after an unplug, when every ioctl fails with ENODEV and the
//     node is gone for open() (ENOENT) until replugged.
//   - Frames come at the device's rate on a clock the whole rig shares (genlocked eyes), each
//     device with its own stamp offset and jitter; a frame due while no buffer is queued is
//     dropped and its sequence number skipped, as drivers do. Stamps are
//     V4L2_BUF_FLAG_TIMESTAMP_MONOTONIC | V4L2_BUF_FLAG_TSTAMP_SRC_EOF (or UNKNOWN).
// Faults are injected per device: unplug, replug, stall (no signal), busy (another process
// owns it), damaged buffers (V4L2_BUF_FLAG_ERROR), sequence gaps, unplug during STREAMON.
// The fds it returns are eventfds, so a poll() mixing them with real fds is never needed.
#include <linux/videodev2.h>

#include <atomic>
#include <condition_variable>
#include <cstdint>
#include <map>
#include <memory>
#include <mutex>
#include <string>
#include <utility>
#include <vector>

#include "drivers/v4l2/emulator_feed.h"
#include "drivers/v4l2/pixel_format.h"
#include "drivers/v4l2/v4l2_sys.h"

namespace trocar {

/// What one emulated device's frames show.
enum class EmulatedView { kLeft, kRight, kSideBySide, kTopBottom, kLineInterleaved };

struct EmulatedDeviceSpec {
  std::string path;  ///< e.g. "/dev/video0" or "emulator:left"
  EmulatedView view = EmulatedView::kLeft;
  std::vector<PixelFormat> formats = {PixelFormat::kYuyv, PixelFormat::kUyvy, PixelFormat::kNv12,
                                      PixelFormat::kGrey, PixelFormat::kMjpeg};
  /// Sizes offered besides the view's own (their content is resized).
  std::vector<std::pair<int, int>> extra_sizes;
  double rate_hz = 0;  ///< 0: the feed's rate. Offered: this rate and half of it.
  /// V4L2_CAP_TIMEPERFRAME: the rate can be set (false: an HDMI grabber following its input).
  bool rate_control = true;
  std::string driver = "trocar-emu", card = "trocar emulated camera", bus = "emulator";
  uint32_t capabilities = V4L2_CAP_VIDEO_CAPTURE | V4L2_CAP_STREAMING;
  int64_t stamp_offset_ns = 0;   ///< this device's end of frame against the rig's frame clock
  int64_t stamp_jitter_ns = 0;   ///< uniform ± on each stamp
  bool monotonic_stamps = true;  ///< false: V4L2_BUF_FLAG_TIMESTAMP_UNKNOWN
  /// The stamp is the end of the frame; the scene is shown as at mid-exposure, exposure/2
  /// before it.
  int64_t exposure_ns = 0;
  int jpeg_quality = 90;
};

class V4l2Emulator final : public V4l2Sys {
 public:
  explicit V4l2Emulator(std::shared_ptr<const EmulatorFeed> feed);
  ~V4l2Emulator() override;
  V4l2Emulator(const V4l2Emulator&) = delete;
  V4l2Emulator& operator=(const V4l2Emulator&) = delete;

  void addDevice(const EmulatedDeviceSpec& spec);
  std::vector<std::string> paths() const;
  /// Once *flag is set, a REQBUFS encoding the feed for MJPEG (seconds at 1080p) gives up at
  /// the next frame and fails with ECANCELED, its buffers freed: a source being stopped does
  /// not wait for it. Set before any device is opened.
  void setCancel(const std::atomic<bool>* flag) { cancel_ = flag; }
  const EmulatorFeed& feed() const { return *feed_; }

  // ---- faults ----
  void unplug(const std::string& path);
  void replug(const std::string& path);
  void setStalled(const std::string& path, bool stalled);
  void setBusy(const std::string& path, bool busy);
  void damageNext(const std::string& path, int frames);
  void skipNext(const std::string& path, int frames);
  void unplugAtStreamOn(const std::string& path);

  struct DeviceStats {
    uint64_t served = 0, dropped_no_buffer = 0;
    int opens = 0;
    bool streaming = false;
  };
  DeviceStats stats(const std::string& path) const;

  /// The exact pose of the frame device `path` stamped t_ns (the driver's stamp, moved to
  /// mid-exposure or not: the frame is found by rounding to the device's frame clock).
  bool groundTruth(const std::string& path, int64_t t_ns, SE3d* T_w_c) const;
  /// CLOCK_MONOTONIC of the rig's start (the first STREAMON), 0 before it: the emulated IMU
  /// boards run their world on the same clock.
  int64_t rigStartNs() const;

  // ---- V4l2Sys ----
  int open(const char* path, int flags) override;
  int close(int fd) override;
  int ioctl(int fd, unsigned long request, void* arg) override;
  void* mmap(size_t length, int prot, int flags, int fd, off_t offset) override;
  int munmap(void* addr, size_t length) override;
  int poll(pollfd* fds, nfds_t n, int timeout_ms) override;

 private:
  struct Buffer;
  struct Device;
  struct File {
    Device* dev = nullptr;
    int generation = 0;
    bool nonblocking = false;
  };
  using Lock = std::unique_lock<std::mutex>;

  Device& device(const std::string& path) const;
  int dispatch(Lock& lk, int fd, File& f, unsigned long request, void* arg);
  int describe(const Device& d, unsigned long request, void* arg) const;
  int setFormat(Device& d, int fd, v4l2_format* fmt, bool apply);
  int setParm(Device& d, bool apply, v4l2_streamparm* p);
  int requestBuffers(Lock& lk, Device& d, int fd, v4l2_requestbuffers* rb);
  int queue(Device& d, int fd, v4l2_buffer* b);
  int dequeue(Lock& lk, Device& d, const File& f, int fd, v4l2_buffer* b);
  int streamOn(Lock& lk, Device& d, int fd);
  void streamOff(Lock& lk, Device& d);
  void unplugLocked(Lock& lk, Device& d);
  void freeBuffers(Device& d);
  short revents(int fd) const;
  int64_t feedIndex(int64_t tau_ns) const;
  void dmaLoop(Device* d);
  uint32_t fill(Device& d, int64_t index, Buffer& b);
  const ImageU8& view(Device& d, int64_t index);
  bool encodeJpegs(Device& d);
  void signal(Device& d, int fd);

  std::shared_ptr<const EmulatorFeed> feed_;
  const std::atomic<bool>* cancel_ = nullptr;
  int64_t t0_ = 0;  ///< the rig's frame clock (from the first STREAMON): frame k ends at t0_ + (k +
                    ///< 1) * period
  mutable std::mutex mu_;
  std::condition_variable cv_;
  std::map<std::string, std::unique_ptr<Device>> devices_;
  std::map<int, File> files_;
};

}  // namespace trocar
