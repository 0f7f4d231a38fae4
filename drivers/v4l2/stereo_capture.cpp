#include "drivers/v4l2/stereo_capture.h"

#include <cerrno>
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <cstring>

#include "core/rt/clock.h"

namespace trocar {

const char* toString(StereoLayout l) {
  static const char* names[] = {"two-devices", "side-by-side", "top-bottom", "line-interleaved"};
  return names[static_cast<int>(l)];
}

bool parseStereoLayout(const std::string& s, StereoLayout* l) {
  for (int i = 0; i < 4; ++i) {
    if (s == toString(static_cast<StereoLayout>(i))) {
      *l = static_cast<StereoLayout>(i);
      return true;
    }
  }
  return false;
}

int eyeWidth(const StereoCaptureConfig& c) {
  return c.layout == StereoLayout::kSideBySide ? c.width / 2 : c.width;
}

int eyeHeight(const StereoCaptureConfig& c) {
  return c.layout == StereoLayout::kTopBottom || c.layout == StereoLayout::kLineInterleaved
             ? c.height / 2
             : c.height;
}

StereoCapture::StereoCapture(V4l2Sys& sys, const StereoCaptureConfig& c) : sys_(sys), config_(c) {
  dev_[0] = std::make_unique<V4l2Device>(sys);
  dev_[1] = std::make_unique<V4l2Device>(sys);
  if (c.format == PixelFormat::kMjpeg) {
    jpeg_ = std::make_unique<MjpegDecoder>();
    if (devices() == 1) composite_.allocate(c.width, c.height);
  }
}

StereoCapture::~StereoCapture() { close(); }

void StereoCapture::open() {
  close();
  fault_ = V4l2Fault::kNone;
  fault_message_[0] = '\0';
  try {
    for (int i = 0; i < devices(); ++i) {
      V4l2Request r;
      r.path = i == 0 ? config_.left : config_.right;
      r.format = config_.format;
      r.width = config_.width;
      r.height = config_.height;
      r.fps = config_.fps;
      r.buffers = config_.buffers;
      r.exposure_ns = config_.exposure_ns;
      dev_[i]->open(r);
      gaps_seen_[i] = damaged_seen_[i] = 0;
    }
    for (int i = 0; i < devices(); ++i) dev_[i]->start();
  } catch (const V4l2Error& e) {
    close();
    fault_ = e.fault();
    std::snprintf(fault_message_, sizeof(fault_message_), "%s", e.what());
    throw;
  } catch (const std::exception& e) {  // bad_alloc, system_error: a fault like any other
    close();
    fault_ = V4l2Fault::kIo;
    std::snprintf(fault_message_, sizeof(fault_message_), "%s: %s", config_.left.c_str(), e.what());
    throw V4l2Error(fault_, fault_message_);
  }
}

void StereoCapture::close() {
  has_[0] = has_[1] = false;
  dev_[0]->close();
  dev_[1]->close();
}

bool StereoCapture::stampedAtDequeue() const {
  return dev_[0]->stampedAtDequeue() || dev_[1]->stampedAtDequeue();
}

StereoCapture::Next StereoCapture::faulted(int i, const char* what, int e) {
  // POLLERR/POLLHUP (e == 0) and ENODEV/EIO: the device went away or stopped streaming.
  fault_ = (e == ENODEV || e == EIO || e == 0) ? V4l2Fault::kUnplugged : V4l2Fault::kIo;
  std::snprintf(fault_message_, sizeof(fault_message_), "%s: %s%s%s%s", dev_[i]->path().c_str(),
                what, e ? " (" : "", e ? std::strerror(e) : "", e ? ")" : "");
  return Next::kFault;
}

void StereoCapture::drop(int i) {
  dev_[i]->requeue(held_[i].index);
  has_[i] = false;
  counters_.unpaired.fetch_add(1, std::memory_order_relaxed);
}

void StereoCapture::syncCounters() {
  for (int i = 0; i < devices(); ++i) {
    const uint64_t g = dev_[i]->sequenceGaps(), d = dev_[i]->damaged();
    counters_.sequence_gaps.fetch_add(g - gaps_seen_[i], std::memory_order_relaxed);
    counters_.damaged.fetch_add(d - damaged_seen_[i], std::memory_order_relaxed);
    gaps_seen_[i] = g;
    damaged_seen_[i] = d;
  }
}

StereoCapture::Next StereoCapture::wait(int timeout_ms) {
  if (!isOpen()) return Next::kFault;
  const int n = devices();
  const int64_t deadline = monotonicNs() + static_cast<int64_t>(timeout_ms) * 1'000'000;
  for (;;) {
    if (n == 1 && has_[0]) {
      counters_.pairs.fetch_add(1, std::memory_order_relaxed);
      return Next::kPair;
    }
    if (n == 2 && has_[0] && has_[1]) {
      const int64_t dt = held_[0].t_ns - held_[1].t_ns;
      if (std::llabs(dt) <= config_.pair_tolerance_ns) {
        counters_.pairs.fetch_add(1, std::memory_order_relaxed);
        return Next::kPair;
      }
      drop(dt < 0 ? 0 : 1);  // the older one can no longer find a partner
      continue;
    }
    const int64_t left = deadline - monotonicNs();
    if (left <= 0) return Next::kTimeout;
    pollfd fds[2];
    for (int i = 0; i < n; ++i) fds[i] = pollfd{dev_[i]->fd(), POLLIN, 0};
    int r = sys_.poll(fds, static_cast<nfds_t>(n), static_cast<int>((left + 999'999) / 1'000'000));
    if (r < 0 && errno != EINTR) return faulted(0, "poll failed", errno);
    // An eye without a held frame first: its frame may be the held one's partner, which a
    // newer frame of the held eye would otherwise make us drop.
    const int order[2] = {n == 2 && has_[0] && !has_[1] ? 1 : 0,
                          n == 2 && has_[0] && !has_[1] ? 0 : 1};
    for (int o = 0; r > 0 && o < n; ++o) {
      const int i = order[o];
      if (fds[i].revents & POLLIN) {
        V4l2Buffer b;
        switch (dev_[i]->dequeue(&b)) {
          case V4l2Device::Dq::kFrame:
            if (has_[i]) drop(i);  // a newer frame from the same eye: the older had no partner
            held_[i] = b;
            has_[i] = true;
            if (n == 2 && has_[0] && has_[1]) r = 0;  // pair (or drop) before taking more
            break;
          case V4l2Device::Dq::kNone:
          case V4l2Device::Dq::kDamaged:
            break;
          case V4l2Device::Dq::kFault:
            syncCounters();
            return faulted(i, "VIDIOC_DQBUF failed", dev_[i]->lastErrno());
        }
      } else if (fds[i].revents & (POLLERR | POLLHUP | POLLNVAL)) {
        syncCounters();
        return faulted(i, "the device stopped streaming (poll: POLLERR)", 0);
      }
    }
    syncCounters();
  }
}

bool StereoCapture::convertEye(int i, ImageU8& dst) {
  const V4l2Buffer& b = held_[i];
  const V4l2Negotiated& neg = dev_[i]->negotiated();
  if (config_.format == PixelFormat::kMjpeg) return jpeg_->decodeGrey(b.data, b.bytes, dst);
  return lumaToGrey(config_.format, b.data, b.bytes, neg.bytes_per_line, neg.height, EyeRegion{},
                    dst);
}

bool StereoCapture::convert(ImageU8& left, ImageU8& right) {
  bool ok = false;
  if (devices() == 2) {
    ok = convertEye(0, left) && convertEye(1, right);
  } else {
    // One frame holding both eyes: split it by the layout (an MJPEG frame is decoded whole
    // first, then split like a grey one).
    const V4l2Buffer& b = held_[0];
    const V4l2Negotiated& neg = dev_[0]->negotiated();
    PixelFormat f = config_.format;
    const uint8_t* data = b.data;
    size_t bytes = b.bytes;
    uint32_t bpl = neg.bytes_per_line;
    ok = true;
    if (f == PixelFormat::kMjpeg) {
      ok = jpeg_->decodeGrey(b.data, b.bytes, composite_);
      f = PixelFormat::kGrey;
      data = composite_.data;
      bytes = static_cast<size_t>(composite_.stride) * static_cast<size_t>(composite_.height);
      bpl = static_cast<uint32_t>(composite_.stride);
    }
    EyeRegion l, r;
    switch (config_.layout) {
      case StereoLayout::kSideBySide:
        r.col0 = eyeWidth(config_);
        break;
      case StereoLayout::kTopBottom:
        r.row0 = eyeHeight(config_);
        break;
      case StereoLayout::kLineInterleaved:
        l.row_step = r.row_step = 2;
        r.row0 = 1;
        break;
      case StereoLayout::kTwoDevices:
        break;
    }
    ok = ok && lumaToGrey(f, data, bytes, bpl, neg.height, l, left) &&
         lumaToGrey(f, data, bytes, bpl, neg.height, r, right);
  }
  if (!ok) counters_.damaged.fetch_add(1, std::memory_order_relaxed);
  return ok;
}

void StereoCapture::release() {
  for (int i = 0; i < devices(); ++i) {
    if (has_[i]) dev_[i]->requeue(held_[i].index);
    has_[i] = false;
  }
}

}  // namespace trocar
