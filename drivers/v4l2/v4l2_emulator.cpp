#include "drivers/v4l2/v4l2_emulator.h"

#include <fcntl.h>
#include <pthread.h>
#include <sched.h>
#include <sys/eventfd.h>
#include <sys/mman.h>
#include <unistd.h>

#include <algorithm>
#include <cerrno>
#include <chrono>
#include <cmath>
#include <cstring>
#include <deque>
#include <opencv2/core.hpp>
#include <opencv2/imgproc.hpp>
#include <stdexcept>
#include <thread>

#include "core/rt/clock.h"
#include "core/util/error.h"

namespace trocar {

struct V4l2Emulator::Buffer {
  enum State { kDequeued, kQueued, kFilling, kDone };
  std::vector<uint8_t> mem;
  uint32_t offset = 0;
  State state = kDequeued;
  uint32_t bytesused = 0, flags = 0, sequence = 0;
  timeval ts{};
  int maps = 0;
};

struct V4l2Emulator::Device {
  EmulatedDeviceSpec spec;
  bool present = true, stalled = false, busy = false, unplug_at_streamon = false;
  int damage = 0, skip = 0, generation = 0;
  // The format: the first offered at the view's size until S_FMT.
  PixelFormat format = PixelFormat::kYuyv;
  int width = 0, height = 0;
  double fps = 0;
  std::vector<std::pair<int, int>> sizes;  ///< offered; [0] is the view's own
  std::vector<std::unique_ptr<Buffer>> buffers;
  std::vector<std::unique_ptr<Buffer>> orphans;  ///< of an unplugged generation, maybe mapped
  std::deque<int> incoming, done;
  int filling = 0;
  int owner = -1;
  bool streaming = false, dma_stop = false, stopping = false;
  bool queued_since_streamon = false;  ///< vb2's !waiting_for_buffers
  std::thread dma;
  uint32_t sequence = 0;
  uint64_t rng = 0;
  DeviceStats stats;
  ImageU8 composite, resized;
  std::vector<std::vector<uint8_t>> jpegs;  ///< per feed frame, for the current size
  int jpeg_w = 0, jpeg_h = 0;
};

namespace {

int64_t periodNs(double fps) { return std::llround(1e9 / fps); }

std::chrono::steady_clock::time_point at(int64_t t_ns) {
  return std::chrono::steady_clock::time_point(std::chrono::nanoseconds(t_ns));
}

uint64_t splitmix(uint64_t* s) {
  uint64_t z = (*s += 0x9e3779b97f4a7c15ull);
  z = (z ^ (z >> 30)) * 0xbf58476d1ce4e5b9ull;
  z = (z ^ (z >> 27)) * 0x94d049bb133111ebull;
  return z ^ (z >> 31);
}

void copyName(uint8_t* dst, size_t n, const std::string& s) {
  std::memset(dst, 0, n);
  std::memcpy(dst, s.data(), std::min(n - 1, s.size()));
}

}  // namespace

V4l2Emulator::V4l2Emulator(std::shared_ptr<const EmulatorFeed> feed) : feed_(std::move(feed)) {}

V4l2Emulator::~V4l2Emulator() {
  Lock lk(mu_);
  for (auto& [path, d] : devices_)
    if (d->streaming) streamOff(lk, *d);
  for (auto& [fd, f] : files_) ::close(fd);
}

void V4l2Emulator::addDevice(const EmulatedDeviceSpec& spec) {
  if (spec.formats.empty())
    throw std::invalid_argument("emulated device " + spec.path + ": no formats");
  auto d = std::make_unique<Device>();
  d->spec = spec;
  int w = feed_->width(), h = feed_->height();
  if (spec.view == EmulatedView::kSideBySide) w *= 2;
  if (spec.view == EmulatedView::kTopBottom || spec.view == EmulatedView::kLineInterleaved) h *= 2;
  d->sizes.push_back({w, h});
  for (const auto& s : spec.extra_sizes) d->sizes.push_back(s);
  d->format = spec.formats.front();
  d->width = w;
  d->height = h;
  d->fps = spec.rate_hz > 0 ? spec.rate_hz : feed_->rateHz();
  d->rng = std::hash<std::string>{}(spec.path);
  if (spec.view != EmulatedView::kLeft && spec.view != EmulatedView::kRight)
    d->composite.allocate(w, h);
  Lock lk(mu_);
  devices_[spec.path] = std::move(d);
}

std::vector<std::string> V4l2Emulator::paths() const {
  Lock lk(mu_);
  std::vector<std::string> out;
  for (const auto& [p, d] : devices_) out.push_back(p);
  return out;
}

V4l2Emulator::Device& V4l2Emulator::device(const std::string& path) const {
  const auto it = devices_.find(path);
  if (it == devices_.end()) throw std::invalid_argument("no emulated device " + path);
  return *it->second;
}

// ---- faults ------------------------------------------------------------------------------

void V4l2Emulator::unplug(const std::string& path) {
  Lock lk(mu_);
  unplugLocked(lk, device(path));
}

void V4l2Emulator::unplugLocked(Lock& lk, Device& d) {
  if (d.streaming) streamOff(lk, d);
  d.present = false;
  ++d.generation;  // every open file of the device is dead from now on
  freeBuffers(d);  // mapped ones live on as orphans until the user unmaps them
  d.owner = -1;
  for (auto& [fd, f] : files_)
    if (f.dev == &d) signal(d, fd);  // wake pollers: they see POLLERR | POLLHUP
  cv_.notify_all();
}

void V4l2Emulator::replug(const std::string& path) {
  Lock lk(mu_);
  Device& d = device(path);
  if (d.present) return;  // not unplugged: nothing to do (its format stays what it is)
  d.present = true;
  d.format = d.spec.formats.front();
  d.width = d.sizes[0].first;
  d.height = d.sizes[0].second;
}

void V4l2Emulator::setStalled(const std::string& path, bool stalled) {
  Lock lk(mu_);
  device(path).stalled = stalled;
}

void V4l2Emulator::setBusy(const std::string& path, bool busy) {
  Lock lk(mu_);
  device(path).busy = busy;
}

void V4l2Emulator::damageNext(const std::string& path, int frames) {
  Lock lk(mu_);
  device(path).damage += frames;
}

void V4l2Emulator::skipNext(const std::string& path, int frames) {
  Lock lk(mu_);
  device(path).skip += frames;
}

void V4l2Emulator::unplugAtStreamOn(const std::string& path) {
  Lock lk(mu_);
  device(path).unplug_at_streamon = true;
}

V4l2Emulator::DeviceStats V4l2Emulator::stats(const std::string& path) const {
  Lock lk(mu_);
  const Device& d = device(path);
  DeviceStats s = d.stats;
  s.streaming = d.streaming;
  return s;
}

// A frame shows the scene at its mid-exposure, rig time tau = end of frame - exposure/2: the
// feed frame nearest that time (frames of a slower device show every other feed frame).
int64_t V4l2Emulator::feedIndex(int64_t tau_ns) const {
  return feed_->indexAt(std::llround(static_cast<double>(tau_ns) * feed_->rateHz() * 1e-9) - 1);
}

int64_t V4l2Emulator::rigStartNs() const {
  Lock lk(mu_);
  return t0_;
}

bool V4l2Emulator::groundTruth(const std::string& path, int64_t t_ns, SE3d* T_w_c) const {
  Lock lk(mu_);
  const Device& d = device(path);
  // The driver's stamp is the end of the frame or (exposure known) its middle: both round to
  // the same feed frame while exposure / 2 stays under half a frame period.
  const int64_t tau = t_ns - t0_ - d.spec.stamp_offset_ns;
  if (t0_ == 0 || tau <= 0) return false;
  const int64_t index = feedIndex(tau);
  return index >= 0 && feed_->truth(index, T_w_c);
}

// ---- the seam ----------------------------------------------------------------------------

int V4l2Emulator::open(const char* path, int flags) {
  int err = 0, fd = -1;
  {
    Lock lk(mu_);
    const auto it = devices_.find(path);
    if (it == devices_.end() || !it->second->present) {
      err = ENOENT;
    } else {
      fd = eventfd(0, EFD_SEMAPHORE | EFD_NONBLOCK | EFD_CLOEXEC);
      if (fd < 0) {
        err = errno;
      } else {
        files_[fd] = File{it->second.get(), it->second->generation, (flags & O_NONBLOCK) != 0};
        ++it->second->stats.opens;
      }
    }
  }
  if (err) {
    errno = err;
    return -1;
  }
  return fd;
}

int V4l2Emulator::close(int fd) {
  Lock lk(mu_);
  const auto it = files_.find(fd);
  if (it == files_.end()) {
    lk.unlock();
    errno = EBADF;
    return -1;
  }
  Device& d = *it->second.dev;
  if (it->second.generation == d.generation && d.owner == fd) {
    // The owner's close releases the queue (mapped buffers live on until munmap).
    if (d.streaming) streamOff(lk, d);
    freeBuffers(d);
    d.owner = -1;
  }
  files_.erase(fd);
  ::close(fd);
  return 0;
}

void V4l2Emulator::freeBuffers(Device& d) {
  for (auto& b : d.buffers)
    if (b->maps > 0) d.orphans.push_back(std::move(b));
  d.buffers.clear();
  d.incoming.clear();
  d.done.clear();
  d.queued_since_streamon = false;
}

int V4l2Emulator::ioctl(int fd, unsigned long request, void* arg) {
  int r = 0;
  {
    Lock lk(mu_);
    const auto it = files_.find(fd);
    if (it == files_.end()) {
      r = -EBADF;
    } else if (!it->second.dev->present || it->second.generation != it->second.dev->generation) {
      r = -ENODEV;
    } else {
      r = dispatch(lk, fd, it->second, request, arg);
    }
  }
  if (r < 0) {
    errno = -r;
    return -1;
  }
  return 0;
}

int V4l2Emulator::dispatch(Lock& lk, int fd, File& f, unsigned long request, void* arg) {
  Device& d = *f.dev;
  const bool foreign = d.busy || (d.owner != -1 && d.owner != fd);
  switch (request) {
    case VIDIOC_QUERYCAP:
    case VIDIOC_ENUM_FMT:
    case VIDIOC_ENUM_FRAMESIZES:
    case VIDIOC_ENUM_FRAMEINTERVALS:
      return describe(d, request, arg);
    case VIDIOC_G_FMT:
    case VIDIOC_TRY_FMT:
    case VIDIOC_S_FMT: {
      auto* fmt = static_cast<v4l2_format*>(arg);
      if (fmt->type != V4L2_BUF_TYPE_VIDEO_CAPTURE) return -EINVAL;
      if (request == VIDIOC_G_FMT) {
        fmt->fmt.pix.pixelformat = fourcc(d.format);
        fmt->fmt.pix.width = static_cast<uint32_t>(d.width);
        fmt->fmt.pix.height = static_cast<uint32_t>(d.height);
        return setFormat(d, fd, fmt, false);
      }
      if (request == VIDIOC_S_FMT && (foreign || d.streaming || !d.buffers.empty())) return -EBUSY;
      return setFormat(d, fd, fmt, request == VIDIOC_S_FMT);
    }
    case VIDIOC_G_PARM:
    case VIDIOC_S_PARM: {
      auto* p = static_cast<v4l2_streamparm*>(arg);
      if (p->type != V4L2_BUF_TYPE_VIDEO_CAPTURE) return -EINVAL;
      if (request == VIDIOC_S_PARM && (foreign || d.streaming)) return -EBUSY;
      return setParm(d, request == VIDIOC_S_PARM && d.spec.rate_control, p);
    }
    case VIDIOC_REQBUFS:
      if (foreign) return -EBUSY;
      return requestBuffers(lk, d, fd, static_cast<v4l2_requestbuffers*>(arg));
    case VIDIOC_QUERYBUF: {
      auto* b = static_cast<v4l2_buffer*>(arg);
      if (b->type != V4L2_BUF_TYPE_VIDEO_CAPTURE || b->index >= d.buffers.size()) return -EINVAL;
      const Buffer& buf = *d.buffers[b->index];
      b->memory = V4L2_MEMORY_MMAP;
      b->length = static_cast<uint32_t>(buf.mem.size());
      b->m.offset = buf.offset;
      b->flags =
          (buf.maps ? V4L2_BUF_FLAG_MAPPED : 0) |
          (buf.state == Buffer::kQueued || buf.state == Buffer::kFilling ? V4L2_BUF_FLAG_QUEUED
                                                                         : 0) |
          (buf.state == Buffer::kDone ? V4L2_BUF_FLAG_DONE : 0);
      return 0;
    }
    case VIDIOC_QBUF:
      if (foreign) return -EBUSY;
      return queue(d, fd, static_cast<v4l2_buffer*>(arg));
    case VIDIOC_DQBUF:
      if (foreign) return -EBUSY;
      return dequeue(lk, d, f, fd, static_cast<v4l2_buffer*>(arg));
    case VIDIOC_STREAMON:
    case VIDIOC_STREAMOFF: {
      if (*static_cast<int*>(arg) != V4L2_BUF_TYPE_VIDEO_CAPTURE) return -EINVAL;
      if (foreign) return -EBUSY;
      if (request == VIDIOC_STREAMON) return streamOn(lk, d, fd);
      streamOff(lk, d);
      return 0;
    }
    default:
      return -ENOTTY;
  }
}

// What the device is and offers: QUERYCAP and the ENUM_* ioctls (any file may ask).
int V4l2Emulator::describe(const Device& d, unsigned long request, void* arg) const {
  switch (request) {
    case VIDIOC_QUERYCAP: {
      auto* c = static_cast<v4l2_capability*>(arg);
      std::memset(c, 0, sizeof(*c));
      copyName(c->driver, sizeof(c->driver), d.spec.driver);
      copyName(c->card, sizeof(c->card), d.spec.card);
      copyName(c->bus_info, sizeof(c->bus_info), d.spec.bus);
      c->version = (6u << 16) | (1u << 8);
      c->device_caps = d.spec.capabilities;
      c->capabilities = d.spec.capabilities | V4L2_CAP_DEVICE_CAPS;
      return 0;
    }
    case VIDIOC_ENUM_FMT: {
      auto* e = static_cast<v4l2_fmtdesc*>(arg);
      if (e->type != V4L2_BUF_TYPE_VIDEO_CAPTURE || e->index >= d.spec.formats.size())
        return -EINVAL;
      const PixelFormat p = d.spec.formats[e->index];
      e->pixelformat = fourcc(p);
      e->flags = p == PixelFormat::kMjpeg ? V4L2_FMT_FLAG_COMPRESSED : 0;
      copyName(e->description, sizeof(e->description), toString(p));
      return 0;
    }
    case VIDIOC_ENUM_FRAMESIZES: {
      auto* e = static_cast<v4l2_frmsizeenum*>(arg);
      PixelFormat p;
      if (!fromFourcc(e->pixel_format, &p) ||
          std::find(d.spec.formats.begin(), d.spec.formats.end(), p) == d.spec.formats.end() ||
          e->index >= d.sizes.size())
        return -EINVAL;
      e->type = V4L2_FRMSIZE_TYPE_DISCRETE;
      e->discrete.width = static_cast<uint32_t>(d.sizes[e->index].first);
      e->discrete.height = static_cast<uint32_t>(d.sizes[e->index].second);
      return 0;
    }
    case VIDIOC_ENUM_FRAMEINTERVALS: {
      auto* e = static_cast<v4l2_frmivalenum*>(arg);
      PixelFormat p;
      const auto size = std::make_pair(static_cast<int>(e->width), static_cast<int>(e->height));
      if (!fromFourcc(e->pixel_format, &p) ||
          std::find(d.spec.formats.begin(), d.spec.formats.end(), p) == d.spec.formats.end() ||
          std::find(d.sizes.begin(), d.sizes.end(), size) == d.sizes.end() || e->index >= 2)
        return -EINVAL;
      const double rate = d.spec.rate_hz > 0 ? d.spec.rate_hz : feed_->rateHz();
      e->type = V4L2_FRMIVAL_TYPE_DISCRETE;
      e->discrete.numerator = 1000;
      e->discrete.denominator =
          static_cast<uint32_t>(std::lround(rate * (e->index == 0 ? 1000 : 500)));
      return 0;
    }
    default:
      return -ENOTTY;
  }
}

int V4l2Emulator::setFormat(Device& d, int, v4l2_format* fmt, bool apply) {
  v4l2_pix_format& p = fmt->fmt.pix;
  // Never EINVAL for what is not offered: the nearest offered format and size instead.
  PixelFormat f = d.spec.formats.front();
  PixelFormat asked;
  if (fromFourcc(p.pixelformat, &asked) &&
      std::find(d.spec.formats.begin(), d.spec.formats.end(), asked) != d.spec.formats.end())
    f = asked;
  auto best = d.sizes.front();
  for (const auto& s : d.sizes)
    if (std::abs(s.first - static_cast<int>(p.width)) +
            std::abs(s.second - static_cast<int>(p.height)) <
        std::abs(best.first - static_cast<int>(p.width)) +
            std::abs(best.second - static_cast<int>(p.height)))
      best = s;
  std::memset(&p, 0, sizeof(p));
  p.pixelformat = fourcc(f);
  p.width = static_cast<uint32_t>(best.first);
  p.height = static_cast<uint32_t>(best.second);
  p.field = V4L2_FIELD_NONE;
  p.bytesperline = bytesPerLine(f, best.first);
  p.sizeimage = imageBytes(f, best.first, best.second);
  p.colorspace = f == PixelFormat::kMjpeg ? V4L2_COLORSPACE_JPEG : V4L2_COLORSPACE_SRGB;
  if (apply) {
    d.format = f;
    d.width = best.first;
    d.height = best.second;
  }
  return 0;
}

int V4l2Emulator::setParm(Device& d, bool apply, v4l2_streamparm* p) {
  if (apply) {  // the nearest of the two offered rates
    const v4l2_fract& tpf = p->parm.capture.timeperframe;
    const double rate = d.spec.rate_hz > 0 ? d.spec.rate_hz : feed_->rateHz();
    const double want =
        tpf.numerator > 0 ? static_cast<double>(tpf.denominator) / tpf.numerator : rate;
    d.fps = std::abs(want - rate) <= std::abs(want - rate / 2) ? rate : rate / 2;
  }
  std::memset(&p->parm, 0, sizeof(p->parm));
  p->parm.capture.capability = d.spec.rate_control ? V4L2_CAP_TIMEPERFRAME : 0;
  p->parm.capture.timeperframe = {1000, static_cast<uint32_t>(std::lround(d.fps * 1000))};
  return 0;
}

int V4l2Emulator::requestBuffers(Lock&, Device& d, int fd, v4l2_requestbuffers* rb) {
  if (rb->type != V4L2_BUF_TYPE_VIDEO_CAPTURE || rb->memory != V4L2_MEMORY_MMAP) return -EINVAL;
  if (d.streaming) return -EBUSY;
  for (const auto& b : d.buffers)
    if (b->maps > 0) return -EBUSY;  // vb2: memory in use, cannot free
  d.buffers.clear();
  d.incoming.clear();
  d.done.clear();
  d.queued_since_streamon = false;
  if (rb->count == 0) {
    d.owner = -1;
    return 0;
  }
  rb->count = std::clamp<uint32_t>(rb->count, 2, 32);
  const uint32_t size = (imageBytes(d.format, d.width, d.height) + 4095) / 4096 * 4096;
  for (uint32_t i = 0; i < rb->count; ++i) {
    auto b = std::make_unique<Buffer>();
    b->mem.assign(size, 0);
    b->offset = i * size;
    d.buffers.push_back(std::move(b));
  }
  d.owner = fd;
  if (d.format == PixelFormat::kMjpeg && !encodeJpegs(d)) {
    d.buffers.clear();
    d.owner = -1;
    return -ECANCELED;
  }
  return 0;
}

int V4l2Emulator::queue(Device& d, int, v4l2_buffer* b) {
  if (b->type != V4L2_BUF_TYPE_VIDEO_CAPTURE || b->memory != V4L2_MEMORY_MMAP ||
      b->index >= d.buffers.size() || d.buffers[b->index]->state != Buffer::kDequeued)
    return -EINVAL;
  d.buffers[b->index]->state = Buffer::kQueued;
  d.incoming.push_back(static_cast<int>(b->index));
  d.queued_since_streamon = true;
  b->flags = V4L2_BUF_FLAG_MAPPED | V4L2_BUF_FLAG_QUEUED;
  return 0;
}

int V4l2Emulator::dequeue(Lock& lk, Device& d, const File& f, int fd, v4l2_buffer* b) {
  if (b->type != V4L2_BUF_TYPE_VIDEO_CAPTURE || b->memory != V4L2_MEMORY_MMAP) return -EINVAL;
  const int gen = d.generation;
  if (!d.streaming) return -EINVAL;
  if (d.done.empty()) {
    if (f.nonblocking) return -EAGAIN;
    cv_.wait(lk, [&] { return !d.done.empty() || !d.streaming || d.generation != gen; });
    if (d.generation != gen) return -ENODEV;
    if (!d.streaming) return -EINVAL;
  }
  const int i = d.done.front();
  d.done.pop_front();
  uint64_t one;
  (void)!::read(fd, &one, sizeof(one));  // the eventfd counts done buffers
  Buffer& buf = *d.buffers[static_cast<size_t>(i)];
  buf.state = Buffer::kDequeued;
  b->index = static_cast<uint32_t>(i);
  b->bytesused = buf.bytesused;
  b->flags = buf.flags | V4L2_BUF_FLAG_MAPPED;
  b->field = V4L2_FIELD_NONE;
  b->timestamp = buf.ts;
  b->sequence = buf.sequence;
  b->length = static_cast<uint32_t>(buf.mem.size());
  b->m.offset = buf.offset;
  return 0;
}

int V4l2Emulator::streamOn(Lock& lk, Device& d, int fd) {
  if (d.buffers.empty()) return -EINVAL;
  if (d.streaming) return 0;
  if (d.unplug_at_streamon) {
    d.unplug_at_streamon = false;
    unplugLocked(lk, d);
    return -ENODEV;
  }
  // The rig's clock starts with the first stream (a recording plays from its first frame);
  // every later stream, of this device or the other eye's, runs on the same clock.
  if (t0_ == 0) t0_ = monotonicNs();
  uint64_t v;
  while (::read(fd, &v, sizeof(v)) > 0) {  // a wake-up left by an earlier STREAMOFF
  }
  d.owner = fd;
  d.streaming = true;
  d.dma_stop = false;
  d.sequence = 0;
  d.dma = std::thread([this, dev = &d] { dmaLoop(dev); });
  return 0;
}

void V4l2Emulator::streamOff(Lock& lk, Device& d) {
  if (d.stopping) {  // another thread is stopping it (an unplug beside a close): wait for it
    cv_.wait(lk, [&] { return !d.stopping; });
    return;
  }
  if (!d.streaming) return;
  d.stopping = true;
  d.dma_stop = true;
  std::thread dma = std::move(d.dma);
  cv_.notify_all();
  lk.unlock();
  if (dma.joinable()) dma.join();
  lk.lock();
  d.streaming = false;
  d.stopping = false;
  for (auto& b : d.buffers) b->state = Buffer::kDequeued;
  d.incoming.clear();
  d.done.clear();
  d.filling = 0;
  d.queued_since_streamon = false;
  if (d.owner >= 0) {
    uint64_t v;
    while (::read(d.owner, &v, sizeof(v)) > 0) {
    }
    signal(d, d.owner);  // wakes a poll() sleeping on it: it sees POLLERR (not streaming)
  }
  cv_.notify_all();
}

void V4l2Emulator::signal(Device&, int fd) {
  const uint64_t one = 1;
  (void)!::write(fd, &one, sizeof(one));
}

void* V4l2Emulator::mmap(size_t length, int, int flags, int fd, off_t offset) {
  int err = EINVAL;
  void* p = MAP_FAILED;
  {
    Lock lk(mu_);
    const auto it = files_.find(fd);
    if (it == files_.end()) {
      err = EBADF;
    } else if (!it->second.dev->present || it->second.generation != it->second.dev->generation) {
      err = ENODEV;
    } else if (flags & MAP_SHARED) {
      for (auto& b : it->second.dev->buffers) {
        if (static_cast<off_t>(b->offset) == offset && length <= b->mem.size()) {
          ++b->maps;
          p = b->mem.data();
          break;
        }
      }
    }
  }
  if (p == MAP_FAILED) errno = err;
  return p;
}

int V4l2Emulator::munmap(void* addr, size_t) {
  Lock lk(mu_);
  for (auto& [path, d] : devices_) {
    for (auto& b : d->buffers) {
      if (b->mem.data() == addr && b->maps > 0) {
        --b->maps;
        return 0;
      }
    }
    for (auto it = d->orphans.begin(); it != d->orphans.end(); ++it) {
      if ((*it)->mem.data() == addr && (*it)->maps > 0) {
        if (--(*it)->maps == 0)
          d->orphans.erase(it);  // the last mapping: freed, as the kernel does
        return 0;
      }
    }
  }
  lk.unlock();
  errno = EINVAL;
  return -1;
}

short V4l2Emulator::revents(int fd) const {
  const auto it = files_.find(fd);
  if (it == files_.end()) return -1;  // not ours
  const Device& d = *it->second.dev;
  if (!d.present || it->second.generation != d.generation) return POLLERR | POLLHUP | POLLPRI;
  if (d.owner != fd || !d.streaming) return POLLERR;
  if (!d.done.empty()) return POLLIN | POLLRDNORM;
  if (!d.queued_since_streamon) return POLLERR;  // vb2: waiting_for_buffers
  return 0;
}

int V4l2Emulator::poll(pollfd* fds, nfds_t n, int timeout_ms) {
  const auto scan = [&] {
    Lock lk(mu_);
    int ready = 0;
    for (nfds_t i = 0; i < n; ++i) {
      const short r = revents(fds[i].fd);
      fds[i].revents =
          r < 0 ? 0 : static_cast<short>(r & (fds[i].events | POLLERR | POLLHUP | POLLNVAL));
      if (fds[i].revents) ++ready;
    }
    return ready;
  };
  if (const int ready = scan()) return ready;
  // Nothing yet: sleep on the eventfds (each counts its device's done buffers).
  const int r = ::poll(fds, n, timeout_ms);
  if (r < 0) return r;
  return scan();
}

// ---- the device's side: a frame clock and DMA ----------------------------------------------

const ImageU8& V4l2Emulator::view(Device& d, int64_t index) {
  const StereoFrame& f = feed_->frame(index);
  const ImageU8* src = &d.composite;
  const size_t w = static_cast<size_t>(f.left.width);
  switch (d.spec.view) {
    case EmulatedView::kLeft:
      src = &f.left;
      break;
    case EmulatedView::kRight:
      src = &f.right;
      break;
    case EmulatedView::kSideBySide:
      for (int y = 0; y < f.left.height; ++y) {
        std::memcpy(d.composite.row(y), f.left.row(y), w);
        std::memcpy(d.composite.row(y) + w, f.right.row(y), w);
      }
      break;
    case EmulatedView::kTopBottom:
      for (int y = 0; y < f.left.height; ++y) {
        std::memcpy(d.composite.row(y), f.left.row(y), w);
        std::memcpy(d.composite.row(y + f.left.height), f.right.row(y), w);
      }
      break;
    case EmulatedView::kLineInterleaved:
      for (int y = 0; y < f.left.height; ++y) {
        std::memcpy(d.composite.row(2 * y), f.left.row(y), w);
        std::memcpy(d.composite.row(2 * y + 1), f.right.row(y), w);
      }
      break;
  }
  if (src->width == d.width && src->height == d.height) return *src;
  d.resized.allocate(d.width, d.height);
  cv::resize(
      cv::Mat(src->height, src->width, CV_8UC1, src->data, static_cast<size_t>(src->stride)),
      cv::Mat(d.height, d.width, CV_8UC1, d.resized.data, static_cast<size_t>(d.resized.stride)),
      cv::Size(d.width, d.height), 0, 0, cv::INTER_AREA);
  return d.resized;
}

// False: abandoned (cancel_), nothing kept.
bool V4l2Emulator::encodeJpegs(Device& d) {
  // Encoding a 1080p frame takes longer than a frame period on these machines: encode the
  // feed once (at REQBUFS, which may take time on real drivers too), then stream copies.
  if (d.jpeg_w == d.width && d.jpeg_h == d.height && !d.jpegs.empty()) return true;
  d.jpegs.assign(static_cast<size_t>(feed_->frames()), {});
  std::vector<uint8_t> tmp(imageBytes(PixelFormat::kMjpeg, d.width, d.height));
  for (int64_t i = 0; i < feed_->frames(); ++i) {
    if (cancelRequested(cancel_)) {
      d.jpegs.clear();
      d.jpeg_w = d.jpeg_h = 0;
      return false;
    }
    const size_t n =
        greyToFormat(PixelFormat::kMjpeg, view(d, i), tmp.data(), tmp.size(), d.spec.jpeg_quality);
    d.jpegs[static_cast<size_t>(i)].assign(tmp.begin(), tmp.begin() + static_cast<ptrdiff_t>(n));
  }
  d.jpeg_w = d.width;
  d.jpeg_h = d.height;
  return true;
}

uint32_t V4l2Emulator::fill(Device& d, int64_t index, Buffer& b) {
  if (d.format == PixelFormat::kMjpeg) {
    const std::vector<uint8_t>& j = d.jpegs[static_cast<size_t>(index)];
    const size_t n = std::min(j.size(), b.mem.size());
    std::memcpy(b.mem.data(), j.data(), n);
    return static_cast<uint32_t>(n);
  }
  return static_cast<uint32_t>(greyToFormat(d.format, view(d, index), b.mem.data(), b.mem.size()));
}

void V4l2Emulator::dmaLoop(Device* dp) {
  // A grabber's DMA costs the CPU nothing: the emulator's stand-in for it runs at normal
  // priority, not at the real-time priority it would inherit from the capture thread that
  // called STREAMON, so it never delays the real-time path it emulates (it fills ahead).
  const sched_param normal{};
  pthread_setschedparam(pthread_self(), SCHED_OTHER, &normal);
  Device& d = *dp;
  constexpr int64_t kLead = 6'000'000;  // filled this long before the frame ends
  Lock lk(mu_);
  const int64_t period = periodNs(d.fps);
  const int owner = d.owner;
  // Frames run on the rig's clock whether anyone streams or not: streaming starts with the
  // next frame to end.
  int64_t k = std::max<int64_t>(0, (monotonicNs() - t0_) / period);
  const auto stopping = [&] { return d.dma_stop; };
  while (!d.dma_stop) {
    const int64_t eof = t0_ + (k + 1) * period + d.spec.stamp_offset_ns;
    if (cv_.wait_until(lk, at(eof - kLead), stopping)) break;
    const int64_t index = feedIndex((k + 1) * period - d.spec.exposure_ns / 2);
    ++k;
    if (d.stalled || index < 0) continue;  // no signal (or the recording has ended): no frame
    if (d.incoming.empty()) {  // nowhere to put it: dropped, its sequence number skipped
      ++d.sequence;
      ++d.stats.dropped_no_buffer;
      continue;
    }
    const int i = d.incoming.front();
    d.incoming.pop_front();
    Buffer& b = *d.buffers[static_cast<size_t>(i)];
    b.state = Buffer::kFilling;
    ++d.filling;
    lk.unlock();
    const uint32_t used = fill(d, index, b);
    lk.lock();
    const bool stop = cv_.wait_until(lk, at(eof), stopping);
    --d.filling;
    if (stop) break;  // STREAMOFF returns every buffer
    d.sequence += static_cast<uint32_t>(d.skip);
    d.skip = 0;
    b.sequence = d.sequence++;
    b.bytesused = used;
    b.flags = d.spec.monotonic_stamps
                  ? V4L2_BUF_FLAG_TIMESTAMP_MONOTONIC | V4L2_BUF_FLAG_TSTAMP_SRC_EOF
                  : V4L2_BUF_FLAG_TIMESTAMP_UNKNOWN;
    if (d.damage > 0) {
      --d.damage;
      b.flags |= V4L2_BUF_FLAG_ERROR;
    }
    int64_t stamp = eof;
    if (d.spec.stamp_jitter_ns > 0)
      stamp += static_cast<int64_t>(splitmix(&d.rng) %
                                    static_cast<uint64_t>(2 * d.spec.stamp_jitter_ns + 1)) -
               d.spec.stamp_jitter_ns;
    b.ts.tv_sec = static_cast<time_t>(stamp / 1'000'000'000);
    b.ts.tv_usec = static_cast<suseconds_t>((stamp % 1'000'000'000) / 1000);
    b.state = Buffer::kDone;
    d.done.push_back(i);
    ++d.stats.served;
    signal(d, owner);
    cv_.notify_all();
  }
}

}  // namespace trocar
