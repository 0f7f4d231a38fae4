#include "drivers/v4l2/v4l2_device.h"

#include <fcntl.h>
#include <sys/mman.h>

#include <algorithm>
#include <cerrno>
#include <cmath>
#include <cstdio>
#include <cstring>

#include "core/rt/clock.h"

namespace trocar {

const char* toString(V4l2Fault f) {
  static const char* names[] = {"none",   "missing",   "permission", "busy", "not-capture",
                                "format", "unplugged", "stall",      "io"};
  return names[static_cast<int>(f)];
}

namespace {

std::string cstr(const uint8_t* s, size_t n) {
  return std::string(reinterpret_cast<const char*>(s),
                     strnlen(reinterpret_cast<const char*>(s), n));
}

V4l2Fault faultOfOpen(int err) {
  switch (err) {
    case ENOENT:
    case ENXIO:
    case ENODEV:
      return V4l2Fault::kMissing;
    case EACCES:
    case EPERM:
      return V4l2Fault::kPermission;
    case EBUSY:
      return V4l2Fault::kBusy;
    default:
      return V4l2Fault::kIo;
  }
}

std::string sizeName(PixelFormat f, int w, int h) {
  return std::to_string(w) + "x" + std::to_string(h) + " " + toString(f);
}

}  // namespace

void V4l2Device::fail(V4l2Fault f, const std::string& what, int err) {
  close();
  std::string m = req_.path + ": " + what;
  if (err != 0) m += std::string(" (") + std::strerror(err) + ")";
  throw V4l2Error(f, m);
}

void V4l2Device::open(const V4l2Request& r) {
  close();
  req_ = r;
  neg_ = {};
  gaps_ = damaged_ = 0;
  errno_ = 0;
  fourcc_ = fourcc(r.format);
  have_sequence_ = false;
  stamped_at_dequeue_ = false;
  fd_ = sys_.open(r.path.c_str(), O_RDWR | O_NONBLOCK);
  if (fd_ < 0) {
    const int e = errno;
    const V4l2Fault f = faultOfOpen(e);
    fail(f,
         f == V4l2Fault::kMissing
             ? "cannot open: no such device (plugged in? `trocar devices` lists them)"
         : f == V4l2Fault::kPermission
             ? "cannot open: permission denied (add the user to group video)"
         : f == V4l2Fault::kBusy ? "cannot open: busy (another process uses it)"
                                 : "cannot open",
         e);
  }
  queryCapabilities();
  checkFormatOffered();
  setFormat();
  setFrameRate();
  mapBuffers();
}

void V4l2Device::queryCapabilities() {
  v4l2_capability cap{};
  if (xioctl(sys_, fd_, VIDIOC_QUERYCAP, &cap) < 0) {
    const int e = errno;
    fail(e == ENODEV ? V4l2Fault::kUnplugged : V4l2Fault::kNotCapture,
         "not a V4L2 device (VIDIOC_QUERYCAP failed)", e);
  }
  neg_.driver = cstr(cap.driver, sizeof(cap.driver));
  neg_.card = cstr(cap.card, sizeof(cap.card));
  neg_.bus = cstr(cap.bus_info, sizeof(cap.bus_info));
  const uint32_t caps =
      (cap.capabilities & V4L2_CAP_DEVICE_CAPS) ? cap.device_caps : cap.capabilities;
  if (!(caps & V4L2_CAP_VIDEO_CAPTURE)) {
    fail(V4l2Fault::kNotCapture,
         (caps & V4L2_CAP_VIDEO_CAPTURE_MPLANE)
             ? "'" + neg_.card +
                   "' captures multi-planar only (V4L2_CAP_VIDEO_CAPTURE_MPLANE), not supported"
             : "'" + neg_.card +
                   "' is not a video capture device (no V4L2_CAP_VIDEO_CAPTURE; a metadata or "
                   "output node?)",
         0);
  }
  if (!(caps & V4L2_CAP_STREAMING))
    fail(
        V4l2Fault::kNotCapture,
        "'" + neg_.card + "' has no streaming I/O (V4L2_CAP_STREAMING; read() only), not supported",
        0);
}

void V4l2Device::checkFormatOffered() {
  std::string offered;
  for (uint32_t i = 0;; ++i) {
    v4l2_fmtdesc d{};
    d.index = i;
    d.type = V4L2_BUF_TYPE_VIDEO_CAPTURE;
    if (xioctl(sys_, fd_, VIDIOC_ENUM_FMT, &d) < 0) {
      if (errno == EINVAL) break;  // past the last
      const int e = errno;
      fail(e == ENODEV ? V4l2Fault::kUnplugged : V4l2Fault::kIo, "VIDIOC_ENUM_FMT failed", e);
    }
    PixelFormat f;
    if (fromFourcc(d.pixelformat, &f) && f == req_.format) {
      fourcc_ = d.pixelformat;  // as the device names it (MJPG or JPEG)
      return;
    }
    offered += (offered.empty() ? "" : ", ") + fourccString(d.pixelformat);
  }
  fail(V4l2Fault::kFormat,
       std::string("format ") + toString(req_.format) +
           " not offered (offers: " + (offered.empty() ? "none" : offered) + ")",
       0);
}

void V4l2Device::setFormat() {
  v4l2_format fmt{};
  fmt.type = V4L2_BUF_TYPE_VIDEO_CAPTURE;
  fmt.fmt.pix.width = static_cast<uint32_t>(req_.width);
  fmt.fmt.pix.height = static_cast<uint32_t>(req_.height);
  fmt.fmt.pix.pixelformat = fourcc_;
  fmt.fmt.pix.field = V4L2_FIELD_NONE;
  if (xioctl(sys_, fd_, VIDIOC_S_FMT, &fmt) < 0) {
    const int e = errno;
    fail(
        e == EBUSY ? V4l2Fault::kBusy : V4l2Fault::kFormat,
        e == EBUSY ? "VIDIOC_S_FMT: busy (another process streams from it)" : "VIDIOC_S_FMT failed",
        e);
  }
  // The driver may have changed anything: use what it returned, refuse what we cannot.
  const v4l2_pix_format& p = fmt.fmt.pix;
  PixelFormat got;
  if (!fromFourcc(p.pixelformat, &got) || got != req_.format ||
      static_cast<int>(p.width) != req_.width || static_cast<int>(p.height) != req_.height)
    fail(V4l2Fault::kFormat,
         "asked for " + sizeName(req_.format, req_.width, req_.height) + ", the device gives " +
             std::to_string(p.width) + "x" + std::to_string(p.height) + " " +
             fourccString(p.pixelformat) + " (`trocar devices` lists what it offers)",
         0);
  if (p.field != V4L2_FIELD_NONE && p.field != V4L2_FIELD_ANY)
    fail(V4l2Fault::kFormat,
         "the device delivers interlaced fields (field " + std::to_string(p.field) +
             "); progressive frames are needed",
         0);
  neg_.format = got;
  neg_.width = static_cast<int>(p.width);
  neg_.height = static_cast<int>(p.height);
  neg_.bytes_per_line = p.bytesperline;
  neg_.image_bytes = p.sizeimage;
  if (got != PixelFormat::kMjpeg && (p.bytesperline < bytesPerLine(got, neg_.width) ||
                                     p.sizeimage < imageBytes(got, neg_.width, neg_.height)))
    fail(V4l2Fault::kFormat,
         "the driver reports " + std::to_string(p.bytesperline) + " bytes per line and " +
             std::to_string(p.sizeimage) + " bytes per image, too few for " +
             sizeName(got, neg_.width, neg_.height),
         0);
}

void V4l2Device::setFrameRate() {
  v4l2_streamparm parm{};
  parm.type = V4L2_BUF_TYPE_VIDEO_CAPTURE;
  if (xioctl(sys_, fd_, VIDIOC_G_PARM, &parm) < 0 ||
      !(parm.parm.capture.capability & V4L2_CAP_TIMEPERFRAME))
    return;  // the rate is the source's (HDMI grabbers follow their input): neg_.fps stays 0
  v4l2_fract& tpf = parm.parm.capture.timeperframe;
  tpf.numerator = 1000;
  tpf.denominator = static_cast<uint32_t>(std::lround(req_.fps * 1000));
  if (xioctl(sys_, fd_, VIDIOC_S_PARM, &parm) < 0) {
    const int e = errno;
    fail(e == EBUSY ? V4l2Fault::kBusy : V4l2Fault::kFormat, "VIDIOC_S_PARM failed", e);
  }
  if (tpf.numerator > 0) neg_.fps = static_cast<double>(tpf.denominator) / tpf.numerator;
  // The odometry and the calibration assume the configured rate.
  if (neg_.fps > 0 && std::abs(neg_.fps - req_.fps) > 0.01 * req_.fps) {
    char m[128];
    std::snprintf(m, sizeof(m), "asked for %g Hz, the device gives %g Hz at this size and format",
                  req_.fps, neg_.fps);
    fail(V4l2Fault::kFormat, std::string(m) + " (`trocar devices` lists its rates)", 0);
  }
}

void V4l2Device::mapBuffers() {
  v4l2_requestbuffers rb{};
  rb.count = static_cast<uint32_t>(req_.buffers);
  rb.type = V4L2_BUF_TYPE_VIDEO_CAPTURE;
  rb.memory = V4L2_MEMORY_MMAP;
  if (xioctl(sys_, fd_, VIDIOC_REQBUFS, &rb) < 0) {
    const int e = errno;
    fail(e == EBUSY ? V4l2Fault::kBusy : V4l2Fault::kNotCapture,
         e == EBUSY ? "VIDIOC_REQBUFS: busy (another process streams from it)"
                    : "VIDIOC_REQBUFS: no MMAP streaming",
         e);
  }
  if (rb.count < 2)
    fail(V4l2Fault::kIo, "the driver granted " + std::to_string(rb.count) + " buffers (need 2)", 0);
  neg_.buffers = static_cast<int>(rb.count);
  maps_.assign(rb.count, Mapped{});
  for (uint32_t i = 0; i < rb.count; ++i) {
    v4l2_buffer b{};
    b.type = V4L2_BUF_TYPE_VIDEO_CAPTURE;
    b.memory = V4L2_MEMORY_MMAP;
    b.index = i;
    if (xioctl(sys_, fd_, VIDIOC_QUERYBUF, &b) < 0)
      fail(V4l2Fault::kIo, "VIDIOC_QUERYBUF failed", errno);
    void* p = sys_.mmap(b.length, PROT_READ | PROT_WRITE, MAP_SHARED, fd_, b.m.offset);
    if (p == MAP_FAILED)
      fail(V4l2Fault::kIo, "mmap of buffer " + std::to_string(i) + " failed", errno);
    maps_[i] = {p, b.length};
  }
}

void V4l2Device::start() {
  for (size_t i = 0; i < maps_.size(); ++i) {
    v4l2_buffer b{};
    b.type = V4L2_BUF_TYPE_VIDEO_CAPTURE;
    b.memory = V4L2_MEMORY_MMAP;
    b.index = static_cast<uint32_t>(i);
    if (xioctl(sys_, fd_, VIDIOC_QBUF, &b) < 0) {
      const int e = errno;
      fail(e == ENODEV ? V4l2Fault::kUnplugged : V4l2Fault::kIo, "VIDIOC_QBUF failed", e);
    }
  }
  int type = V4L2_BUF_TYPE_VIDEO_CAPTURE;
  if (xioctl(sys_, fd_, VIDIOC_STREAMON, &type) < 0) {
    const int e = errno;
    fail(e == ENODEV || e == EIO ? V4l2Fault::kUnplugged : V4l2Fault::kIo, "VIDIOC_STREAMON failed",
         e);
  }
  streaming_ = true;
}

int64_t V4l2Device::stamp(const v4l2_buffer& b) const {
  if ((b.flags & V4L2_BUF_FLAG_TIMESTAMP_MASK) != V4L2_BUF_FLAG_TIMESTAMP_MONOTONIC)
    return monotonicNs() - req_.exposure_ns / 2;  // stamped now: the frame has just ended
  const int64_t t = static_cast<int64_t>(b.timestamp.tv_sec) * 1'000'000'000 +
                    static_cast<int64_t>(b.timestamp.tv_usec) * 1000;
  const bool start_of_exposure =
      (b.flags & V4L2_BUF_FLAG_TSTAMP_SRC_MASK) == V4L2_BUF_FLAG_TSTAMP_SRC_SOE;
  return start_of_exposure ? t + req_.exposure_ns / 2 : t - req_.exposure_ns / 2;
}

V4l2Device::Dq V4l2Device::dequeue(V4l2Buffer* out) {
  if (fd_ < 0 || !streaming_) return Dq::kFault;
  v4l2_buffer b{};
  b.type = V4L2_BUF_TYPE_VIDEO_CAPTURE;
  b.memory = V4L2_MEMORY_MMAP;
  if (xioctl(sys_, fd_, VIDIOC_DQBUF, &b) < 0) {
    errno_ = errno;
    return errno_ == EAGAIN ? Dq::kNone : Dq::kFault;
  }
  if (b.index >= maps_.size()) {
    errno_ = EINVAL;
    return Dq::kFault;
  }
  // Frames skipped since the last (unsigned arithmetic: right across the 32-bit wrap; a
  // counter that went backwards, a restart, is no gap).
  const uint32_t step = b.sequence - last_sequence_;
  if (have_sequence_ && step - 1 < 0x80000000u) gaps_ += step - 1;
  have_sequence_ = true;
  last_sequence_ = b.sequence;
  const bool raw = neg_.format != PixelFormat::kMjpeg;
  if ((b.flags & V4L2_BUF_FLAG_ERROR) || b.bytesused == 0 ||
      (raw && b.bytesused < imageBytes(neg_.format, neg_.width, neg_.height))) {
    ++damaged_;
    return requeue(static_cast<int>(b.index)) ? Dq::kDamaged : Dq::kFault;
  }
  if ((b.flags & V4L2_BUF_FLAG_TIMESTAMP_MASK) != V4L2_BUF_FLAG_TIMESTAMP_MONOTONIC)
    stamped_at_dequeue_ = true;
  out->index = static_cast<int>(b.index);
  out->data = static_cast<const uint8_t*>(maps_[b.index].addr);
  out->bytes = std::min<size_t>(b.bytesused, maps_[b.index].length);
  out->t_ns = stamp(b);
  out->sequence = b.sequence;
  return Dq::kFrame;
}

bool V4l2Device::requeue(int index) {
  v4l2_buffer b{};
  b.type = V4L2_BUF_TYPE_VIDEO_CAPTURE;
  b.memory = V4L2_MEMORY_MMAP;
  b.index = static_cast<uint32_t>(index);
  if (xioctl(sys_, fd_, VIDIOC_QBUF, &b) < 0) {
    errno_ = errno;
    return false;
  }
  return true;
}

void V4l2Device::close() {
  if (fd_ < 0) return;
  if (streaming_) {
    int type = V4L2_BUF_TYPE_VIDEO_CAPTURE;
    xioctl(sys_, fd_, VIDIOC_STREAMOFF, &type);  // fails with ENODEV after an unplug: fine
    streaming_ = false;
  }
  for (const Mapped& m : maps_)
    if (m.addr) sys_.munmap(m.addr, m.length);
  if (!maps_.empty()) {
    v4l2_requestbuffers rb{};
    rb.count = 0;
    rb.type = V4L2_BUF_TYPE_VIDEO_CAPTURE;
    rb.memory = V4L2_MEMORY_MMAP;
    xioctl(sys_, fd_, VIDIOC_REQBUFS, &rb);
  }
  maps_.clear();
  sys_.close(fd_);
  fd_ = -1;
}

}  // namespace trocar
