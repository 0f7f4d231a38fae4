// The V4L2 driver against the in-process emulator (the kernel's rules), and the emulator's own
// contract. OpenCV is the oracle for colour conversion and JPEG decoding.
#include <fcntl.h>
#include <gtest/gtest.h>
#include <linux/videodev2.h>
#include <sys/mman.h>

#include <algorithm>
#include <cerrno>
#include <cmath>
#include <cstring>
#include <filesystem>
#include <memory>
#include <opencv2/core.hpp>
#include <opencv2/imgcodecs.hpp>
#include <opencv2/imgproc.hpp>

#include "core/rt/clock.h"
#include "drivers/v4l2/device_list.h"
#include "drivers/v4l2/emulator_feed.h"
#include "drivers/v4l2/pixel_format.h"
#include "drivers/v4l2/stereo_capture.h"
#include "drivers/v4l2/v4l2_device.h"
#include "drivers/v4l2/v4l2_emulator.h"

namespace trocar {
namespace {

constexpr int kW = 320, kH = 180;

std::shared_ptr<const EmulatorFeed> feed() {
  static std::shared_ptr<const EmulatorFeed> f = [] {
    ClipSpec s;
    s.scenario = "sweep";
    s.width = kW;
    s.height = kH;
    s.seed = 3;
    s.seconds = 0.5;
    return std::shared_ptr<const EmulatorFeed>(simulatorFeed(s));
  }();
  return f;
}

ImageU8 image(int w, int h) {
  ImageU8 i;
  i.allocate(w, h);
  return i;
}

cv::Mat mat(const ImageU8& i) {
  return cv::Mat(i.height, i.width, CV_8UC1, i.data, static_cast<size_t>(i.stride));
}

double meanAbsDiff(const ImageU8& a, const ImageU8& b) {
  cv::Mat d;
  cv::absdiff(mat(a), mat(b), d);
  return cv::mean(d)[0];
}

bool same(const ImageU8& a, const ImageU8& b) { return meanAbsDiff(a, b) == 0.0; }

int64_t indexOfTruth(const SE3d& T) {
  for (int64_t i = 0; i < feed()->frames(); ++i) {
    SE3d t;
    if (feed()->truth(i, &t) && (t.translation() - T.translation()).norm() < 1e-12) return i;
  }
  return -1;
}

/// The feed frame whose left eye is exactly `img` (raw formats are lossless), or -1.
int64_t whichFrame(const ImageU8& img, bool right = false) {
  for (int64_t i = 0; i < feed()->frames(); ++i)
    if (same(right ? feed()->frame(i).right : feed()->frame(i).left, img)) return i;
  return -1;
}

// ---- pixel formats ---------------------------------------------------------------------------

TEST(PixelFormat, RawFormatsRoundTripTheLumaExactly) {
  const ImageU8& g = feed()->frame(0).left;
  for (PixelFormat f :
       {PixelFormat::kYuyv, PixelFormat::kUyvy, PixelFormat::kNv12, PixelFormat::kGrey}) {
    std::vector<uint8_t> buf(imageBytes(f, kW, kH));
    ASSERT_EQ(greyToFormat(f, g, buf.data(), buf.size()), buf.size()) << toString(f);
    ImageU8 out = image(kW, kH);
    ASSERT_TRUE(lumaToGrey(f, buf.data(), buf.size(), bytesPerLine(f, kW), kH, {}, out));
    EXPECT_TRUE(same(g, out)) << toString(f);
  }
}

TEST(PixelFormat, ColourMatchesOpenCvAndKeepsTheLuma) {
  const ImageU8& g = feed()->frame(0).left;
  for (PixelFormat f : {PixelFormat::kYuyv, PixelFormat::kUyvy, PixelFormat::kNv12}) {
    std::vector<uint8_t> buf(imageBytes(f, kW, kH));
    greyToFormat(f, g, buf.data(), buf.size());
    cv::Mat bgr, grey;
    ASSERT_TRUE(toBgr(f, buf.data(), buf.size(), bytesPerLine(f, kW), kW, kH, &bgr));
    cv::cvtColor(bgr, grey, cv::COLOR_BGR2GRAY);
    cv::Mat d;
    cv::absdiff(grey, mat(g), d);
    // Neutral chroma: BT.601 video-range luma maps back within its quantisation.
    EXPECT_LT(cv::mean(d)[0], 12.0) << toString(f);
  }
}

TEST(PixelFormat, LumaRefusesABufferTooShortForTheRegion) {
  std::vector<uint8_t> buf(imageBytes(PixelFormat::kYuyv, kW, kH) - 1);
  ImageU8 out = image(kW, kH);
  EXPECT_FALSE(lumaToGrey(PixelFormat::kYuyv, buf.data(), buf.size(), 2 * kW, kH, {}, out));
  EyeRegion r;
  r.row0 = 1;  // one row past the frame
  std::vector<uint8_t> full(imageBytes(PixelFormat::kGrey, kW, kH));
  EXPECT_FALSE(lumaToGrey(PixelFormat::kGrey, full.data(), full.size(), kW, kH, r, out));
}

TEST(PixelFormat, FourccsAndNames) {
  for (int i = 0; i < kPixelFormatCount; ++i) {
    const PixelFormat f = static_cast<PixelFormat>(i);
    PixelFormat g;
    ASSERT_TRUE(fromFourcc(fourcc(f), &g));
    EXPECT_EQ(f, g);
    ASSERT_TRUE(parsePixelFormat(toString(f), &g));
    EXPECT_EQ(f, g);
  }
  PixelFormat g;
  EXPECT_TRUE(parsePixelFormat("MJPG", &g));
  EXPECT_EQ(g, PixelFormat::kMjpeg);
  EXPECT_FALSE(parsePixelFormat("rgb24", &g));
  EXPECT_EQ(fourccString(V4L2_PIX_FMT_YUYV), "YUYV");
}

std::vector<uint8_t> jpeg(const ImageU8& g) {
  std::vector<uint8_t> buf(imageBytes(PixelFormat::kMjpeg, g.width, g.height));
  buf.resize(greyToFormat(PixelFormat::kMjpeg, g, buf.data(), buf.size()));
  return buf;
}

TEST(Mjpeg, DecodesToTheLumaOpenCvDecodes) {
  const ImageU8& g = feed()->frame(0).left;
  const std::vector<uint8_t> j = jpeg(g);
  ASSERT_GT(j.size(), 100u);
  MjpegDecoder dec;
  ImageU8 out = image(kW, kH);
  ASSERT_TRUE(dec.decodeGrey(j.data(), j.size(), out)) << dec.error();
  const cv::Mat oracle = cv::imdecode(j, cv::IMREAD_GRAYSCALE);
  cv::Mat d;
  cv::absdiff(oracle, mat(out), d);
  EXPECT_LE(cv::norm(d, cv::NORM_INF), 2.0);
  EXPECT_LT(meanAbsDiff(g, out), 4.0);  // and close to what was encoded (quality 90)
  int w = 0, h = 0;
  ASSERT_TRUE(dec.peekSize(j.data(), j.size(), &w, &h));
  EXPECT_EQ(w, kW);
  EXPECT_EQ(h, kH);
}

// UVC cameras send MJPEG without Huffman tables (DHT): the decoder uses the standard ones.
TEST(Mjpeg, DecodesFramesWithoutHuffmanTables) {
  const std::vector<uint8_t> j = jpeg(feed()->frame(1).left);
  std::vector<uint8_t> stripped;
  size_t i = 2;
  stripped.assign(j.begin(), j.begin() + 2);
  while (i + 4 <= j.size() && j[i] == 0xff && j[i + 1] != 0xda) {
    const size_t len = (static_cast<size_t>(j[i + 2]) << 8) | j[i + 3];
    if (j[i + 1] != 0xc4) stripped.insert(stripped.end(), j.begin() + i, j.begin() + i + 2 + len);
    i += 2 + len;
  }
  stripped.insert(stripped.end(), j.begin() + i, j.end());
  ASSERT_LT(stripped.size(), j.size());  // tables were there and are gone
  MjpegDecoder dec;
  ImageU8 a = image(kW, kH), b = image(kW, kH);
  ASSERT_TRUE(dec.decodeGrey(j.data(), j.size(), a));
  ASSERT_TRUE(dec.decodeGrey(stripped.data(), stripped.size(), b)) << dec.error();
  EXPECT_TRUE(same(a, b));
}

TEST(Mjpeg, CorruptTruncatedOrMisSizedDataFailsCleanly) {
  const std::vector<uint8_t> j = jpeg(feed()->frame(2).left);
  MjpegDecoder dec;
  ImageU8 out = image(kW, kH);
  std::vector<uint8_t> garbage(5000, 0x5a);
  EXPECT_FALSE(dec.decodeGrey(garbage.data(), garbage.size(), out));
  std::vector<uint8_t> header_only(j.begin(), j.begin() + 200);
  EXPECT_FALSE(dec.decodeGrey(header_only.data(), header_only.size(), out));
  // Cut inside the scan, as a USB transfer error leaves it: libjpeg pads and warns; refused.
  std::vector<uint8_t> half(j.begin(), j.begin() + static_cast<ptrdiff_t>(j.size() / 2));
  EXPECT_FALSE(dec.decodeGrey(half.data(), half.size(), out));
  EXPECT_NE(std::string(dec.error()).find("truncated"), std::string::npos) << dec.error();
  ImageU8 wrong = image(kW / 2, kH);
  EXPECT_FALSE(dec.decodeGrey(j.data(), j.size(), wrong));
  EXPECT_NE(std::string(dec.error()).find("expected"), std::string::npos);
  // Random bit flips after the header: never a crash; and the decoder still works after.
  uint64_t s = 7;
  for (int trial = 0; trial < 50; ++trial) {
    std::vector<uint8_t> bad = j;
    for (int k = 0; k < 20; ++k) {
      s = s * 6364136223846793005ull + 1442695040888963407ull;
      bad[600 + (s >> 33) % (bad.size() - 600)] ^= static_cast<uint8_t>(1u << ((s >> 20) % 8));
    }
    (void)dec.decodeGrey(bad.data(), bad.size(), out);
  }
  EXPECT_TRUE(dec.decodeGrey(j.data(), j.size(), out));
}

// ---- the emulator's contract (the kernel's rules) --------------------------------------------

struct Emu {
  explicit Emu(EmulatedDeviceSpec spec = {}) : emu(feed()) {
    if (spec.path.empty()) spec.path = "/dev/video0";
    emu.addDevice(spec);
  }
  V4l2Emulator emu;
};

int fmtTo(V4l2Sys& s, int fd, uint32_t fourcc_code, int w, int h, v4l2_format* out = nullptr) {
  v4l2_format f{};
  f.type = V4L2_BUF_TYPE_VIDEO_CAPTURE;
  f.fmt.pix.pixelformat = fourcc_code;
  f.fmt.pix.width = static_cast<uint32_t>(w);
  f.fmt.pix.height = static_cast<uint32_t>(h);
  const int r = s.ioctl(fd, VIDIOC_S_FMT, &f);
  if (out) *out = f;
  return r;
}

int reqbufs(V4l2Sys& s, int fd, uint32_t n, uint32_t memory = V4L2_MEMORY_MMAP) {
  v4l2_requestbuffers rb{};
  rb.count = n;
  rb.type = V4L2_BUF_TYPE_VIDEO_CAPTURE;
  rb.memory = memory;
  return s.ioctl(fd, VIDIOC_REQBUFS, &rb);
}

int qbuf(V4l2Sys& s, int fd, uint32_t i, unsigned long req = VIDIOC_QBUF) {
  v4l2_buffer b{};
  b.type = V4L2_BUF_TYPE_VIDEO_CAPTURE;
  b.memory = V4L2_MEMORY_MMAP;
  b.index = i;
  return s.ioctl(fd, req, &b);
}

#define EXPECT_ERRNO(call, e) \
  do {                        \
    errno = 0;                \
    EXPECT_EQ((call), -1);    \
    EXPECT_EQ(errno, (e));    \
  } while (0)

TEST(V4l2Emulator, FormatNegotiationAdjustsRatherThanFails) {
  EmulatedDeviceSpec spec;
  spec.formats = {PixelFormat::kYuyv, PixelFormat::kMjpeg};
  Emu e(spec);
  const int fd = e.emu.open("/dev/video0", O_RDWR);
  ASSERT_GE(fd, 0);
  v4l2_format f;
  ASSERT_EQ(fmtTo(e.emu, fd, V4L2_PIX_FMT_NV12, 1000, 500, &f), 0);  // neither offered
  EXPECT_EQ(f.fmt.pix.pixelformat, V4L2_PIX_FMT_YUYV);
  EXPECT_EQ(f.fmt.pix.width, static_cast<uint32_t>(kW));
  EXPECT_EQ(f.fmt.pix.height, static_cast<uint32_t>(kH));
  EXPECT_EQ(f.fmt.pix.bytesperline, 2u * kW);
  v4l2_fmtdesc d{};
  d.type = V4L2_BUF_TYPE_VIDEO_CAPTURE;
  d.index = 2;
  EXPECT_ERRNO(e.emu.ioctl(fd, VIDIOC_ENUM_FMT, &d), EINVAL);
  EXPECT_ERRNO(e.emu.ioctl(fd, VIDIOC_LOG_STATUS, nullptr), ENOTTY);
  e.emu.close(fd);
}

TEST(V4l2Emulator, BufferStateMachine) {
  Emu e;
  const int fd = e.emu.open("/dev/video0", O_RDWR | O_NONBLOCK);
  ASSERT_EQ(fmtTo(e.emu, fd, V4L2_PIX_FMT_GREY, kW, kH), 0);
  EXPECT_ERRNO(reqbufs(e.emu, fd, 4, V4L2_MEMORY_USERPTR), EINVAL);
  ASSERT_EQ(reqbufs(e.emu, fd, 4), 0);
  EXPECT_ERRNO(fmtTo(e.emu, fd, V4L2_PIX_FMT_GREY, kW, kH), EBUSY);  // buffers allocated
  EXPECT_ERRNO(qbuf(e.emu, fd, 4), EINVAL);                          // no such buffer
  EXPECT_ERRNO(qbuf(e.emu, fd, 0, VIDIOC_DQBUF), EINVAL);            // not streaming
  pollfd p{fd, POLLIN, 0};
  ASSERT_EQ(e.emu.poll(&p, 1, 0), 1);
  EXPECT_TRUE(p.revents & POLLERR);  // before STREAMON
  // A second file cannot touch the queue.
  const int other = e.emu.open("/dev/video0", O_RDWR | O_NONBLOCK);
  EXPECT_ERRNO(reqbufs(e.emu, other, 2), EBUSY);
  EXPECT_ERRNO(qbuf(e.emu, other, 0), EBUSY);
  e.emu.close(other);
  // mmap: MAP_SHARED at a buffer's offset only; REQBUFS(0) refused while mapped.
  v4l2_buffer b{};
  b.type = V4L2_BUF_TYPE_VIDEO_CAPTURE;
  b.memory = V4L2_MEMORY_MMAP;
  b.index = 1;
  ASSERT_EQ(e.emu.ioctl(fd, VIDIOC_QUERYBUF, &b), 0);
  EXPECT_EQ(e.emu.mmap(b.length, PROT_READ, MAP_PRIVATE, fd, b.m.offset), MAP_FAILED);
  void* m = e.emu.mmap(b.length, PROT_READ, MAP_SHARED, fd, b.m.offset);
  ASSERT_NE(m, MAP_FAILED);
  EXPECT_ERRNO(reqbufs(e.emu, fd, 0), EBUSY);
  ASSERT_EQ(e.emu.munmap(m, b.length), 0);
  EXPECT_ERRNO(e.emu.munmap(m, b.length), EINVAL);
  ASSERT_EQ(qbuf(e.emu, fd, 0), 0);
  EXPECT_ERRNO(qbuf(e.emu, fd, 0), EINVAL);  // already queued
  int type = V4L2_BUF_TYPE_VIDEO_CAPTURE;
  ASSERT_EQ(e.emu.ioctl(fd, VIDIOC_STREAMON, &type), 0);
  EXPECT_ERRNO(qbuf(e.emu, fd, 0, VIDIOC_DQBUF), EAGAIN);  // nothing done yet
  ASSERT_EQ(e.emu.poll(&p, 1, 200), 1);
  EXPECT_TRUE(p.revents & POLLIN);
  b = {};
  b.type = V4L2_BUF_TYPE_VIDEO_CAPTURE;
  b.memory = V4L2_MEMORY_MMAP;
  ASSERT_EQ(e.emu.ioctl(fd, VIDIOC_DQBUF, &b), 0);
  EXPECT_EQ(b.index, 0u);
  EXPECT_EQ(b.bytesused, static_cast<uint32_t>(kW * kH));
  EXPECT_EQ(b.flags & V4L2_BUF_FLAG_TIMESTAMP_MASK, V4L2_BUF_FLAG_TIMESTAMP_MONOTONIC);
  // Nothing queued any more: vb2 reports no error once a buffer was queued, the poll waits.
  EXPECT_EQ(e.emu.poll(&p, 1, 50), 0);
  ASSERT_EQ(e.emu.ioctl(fd, VIDIOC_STREAMOFF, &type), 0);
  EXPECT_ERRNO(qbuf(e.emu, fd, 0, VIDIOC_DQBUF), EINVAL);
  EXPECT_EQ(e.emu.close(fd), 0);
  EXPECT_ERRNO(e.emu.close(fd), EBADF);
}

TEST(V4l2Emulator, UnpluggedFilesFailWithEnodevAndTheNodeIsGone) {
  Emu e;
  const int fd = e.emu.open("/dev/video0", O_RDWR | O_NONBLOCK);
  ASSERT_GE(fd, 0);
  e.emu.unplug("/dev/video0");
  v4l2_capability cap{};
  EXPECT_ERRNO(e.emu.ioctl(fd, VIDIOC_QUERYCAP, &cap), ENODEV);
  pollfd p{fd, POLLIN, 0};
  ASSERT_EQ(e.emu.poll(&p, 1, 0), 1);
  EXPECT_TRUE((p.revents & POLLERR) && (p.revents & POLLHUP));
  EXPECT_ERRNO(e.emu.open("/dev/video0", O_RDWR), ENOENT);
  e.emu.replug("/dev/video0");
  EXPECT_ERRNO(e.emu.ioctl(fd, VIDIOC_QUERYCAP, &cap), ENODEV);  // the old file stays dead
  const int again = e.emu.open("/dev/video0", O_RDWR);
  ASSERT_GE(again, 0);
  EXPECT_EQ(e.emu.ioctl(again, VIDIOC_QUERYCAP, &cap), 0);
  e.emu.close(again);
  e.emu.close(fd);
}

// ---- the driver ----------------------------------------------------------------------------

V4l2Request request(PixelFormat f = PixelFormat::kYuyv, int w = kW, int h = kH) {
  V4l2Request r;
  r.path = "/dev/video0";
  r.format = f;
  r.width = w;
  r.height = h;
  r.fps = 60;
  return r;
}

V4l2Fault openFault(V4l2Sys& sys, const V4l2Request& r, std::string* what = nullptr) {
  V4l2Device d(sys);
  try {
    d.open(r);
    d.start();
  } catch (const V4l2Error& e) {
    if (what) *what = e.what();
    return e.fault();
  }
  return V4l2Fault::kNone;
}

TEST(V4l2Device, NegotiatesAndRefusesWithReasons) {
  EmulatedDeviceSpec spec;
  spec.formats = {PixelFormat::kYuyv, PixelFormat::kMjpeg};
  spec.extra_sizes = {{kW / 2, kH / 2}};
  Emu e(spec);
  {
    V4l2Device d(e.emu);
    d.open(request());
    EXPECT_EQ(d.negotiated().width, kW);
    EXPECT_EQ(d.negotiated().bytes_per_line, 2u * kW);
    EXPECT_EQ(d.negotiated().fps, 60.0);
    EXPECT_EQ(d.negotiated().buffers, 4);
    EXPECT_EQ(d.negotiated().driver, "trocar-emu");
  }
  std::string what;
  EXPECT_EQ(openFault(e.emu, request(PixelFormat::kNv12), &what), V4l2Fault::kFormat);
  EXPECT_NE(what.find("offers: YUYV, MJPG"), std::string::npos) << what;
  // The driver adjusts 1280x720 to the nearest size it has: refused, naming both.
  EXPECT_EQ(openFault(e.emu, request(PixelFormat::kYuyv, 1280, 720), &what), V4l2Fault::kFormat);
  EXPECT_NE(what.find("asked for 1280x720 yuyv, the device gives 320x180 YUYV"), std::string::npos)
      << what;
  V4l2Request missing = request();
  missing.path = "/dev/video9";
  EXPECT_EQ(openFault(e.emu, missing, &what), V4l2Fault::kMissing);
  EXPECT_NE(what.find("/dev/video9"), std::string::npos);
  e.emu.setBusy("/dev/video0", true);
  EXPECT_EQ(openFault(e.emu, request(), &what), V4l2Fault::kBusy);
  e.emu.setBusy("/dev/video0", false);
  e.emu.unplugAtStreamOn("/dev/video0");
  EXPECT_EQ(openFault(e.emu, request(), &what), V4l2Fault::kUnplugged);
  e.emu.replug("/dev/video0");
  EXPECT_EQ(openFault(e.emu, request()), V4l2Fault::kNone);
}

TEST(V4l2Device, RefusesNodesThatCannotStream) {
  EmulatedDeviceSpec meta;
  meta.path = "/dev/video1";
  meta.capabilities = V4L2_CAP_META_CAPTURE | V4L2_CAP_STREAMING;
  EmulatedDeviceSpec readonly;
  readonly.path = "/dev/video2";
  readonly.capabilities = V4L2_CAP_VIDEO_CAPTURE | V4L2_CAP_READWRITE;
  Emu e;
  e.emu.addDevice(meta);
  e.emu.addDevice(readonly);
  std::string what;
  V4l2Request r = request();
  r.path = meta.path;
  EXPECT_EQ(openFault(e.emu, r, &what), V4l2Fault::kNotCapture);
  EXPECT_NE(what.find("not a video capture device"), std::string::npos) << what;
  r.path = readonly.path;
  EXPECT_EQ(openFault(e.emu, r, &what), V4l2Fault::kNotCapture);
  EXPECT_NE(what.find("no streaming I/O"), std::string::npos) << what;
}

// ---- stereo capture --------------------------------------------------------------------------

struct Rig {
  Rig(StereoLayout layout, PixelFormat f, double right_rate = 0) : emu(feed()) {
    cfg.layout = layout;
    cfg.format = f;
    cfg.fps = 60;
    EmulatedDeviceSpec a;
    switch (layout) {
      case StereoLayout::kTwoDevices: {
        a.path = cfg.left = "emulator:left";
        a.view = EmulatedView::kLeft;
        a.stamp_jitter_ns = 100'000;
        EmulatedDeviceSpec b = a;
        b.path = cfg.right = "emulator:right";
        b.view = EmulatedView::kRight;
        b.stamp_offset_ns = 300'000;
        b.rate_hz = right_rate;
        b.rate_control = right_rate == 0;  // a grabber that follows its input's rate
        emu.addDevice(b);
        cfg.width = kW;
        cfg.height = kH;
        break;
      }
      case StereoLayout::kSideBySide:
        a.view = EmulatedView::kSideBySide;
        cfg.width = 2 * kW;
        cfg.height = kH;
        break;
      case StereoLayout::kTopBottom:
        a.view = EmulatedView::kTopBottom;
        cfg.width = kW;
        cfg.height = 2 * kH;
        break;
      case StereoLayout::kLineInterleaved:
        a.view = EmulatedView::kLineInterleaved;
        cfg.width = kW;
        cfg.height = 2 * kH;
        break;
    }
    if (layout != StereoLayout::kTwoDevices) a.path = cfg.left = "emulator:stereo";
    emu.addDevice(a);
    cap = std::make_unique<StereoCapture>(emu, cfg);
  }
  V4l2Emulator emu;
  StereoCaptureConfig cfg;
  std::unique_ptr<StereoCapture> cap;
};

class Layouts : public ::testing::TestWithParam<std::tuple<StereoLayout, PixelFormat>> {};

TEST_P(Layouts, EachEyeIsTheFeedsEye) {
  const auto [layout, format] = GetParam();
  Rig rig(layout, format);
  ASSERT_EQ(eyeWidth(rig.cfg), kW);
  ASSERT_EQ(eyeHeight(rig.cfg), kH);
  rig.cap->open();
  ImageU8 l = image(kW, kH), r = image(kW, kH);
  int64_t t_prev = 0;
  for (int n = 0; n < 6; ++n) {
    ASSERT_EQ(rig.cap->wait(500), StereoCapture::Next::kPair);
    // Fresh when it is handed out, before the (MJPEG: slow, and under a loaded machine's
    // scheduling slower) conversion: a CI run beside two busy tests failed here on the decode.
    const int64_t t = rig.cap->pairTime();
    // A fresh frame: not three periods behind (the oldest of four buffers would be), whatever
    // a loaded machine's scheduling adds to the newest.
    EXPECT_LT(std::llabs(monotonicNs() - t), 45'000'000);
    ASSERT_TRUE(rig.cap->convert(l, r));
    EXPECT_GT(t, t_prev);
    t_prev = t;
    rig.cap->release();
    SE3d truth;
    ASSERT_TRUE(rig.emu.groundTruth(rig.cfg.left, t, &truth));
    if (format == PixelFormat::kMjpeg) {  // lossy: the frame the truth names, within JPEG's error
      const int64_t i = indexOfTruth(truth);
      ASSERT_GE(i, 0);
      EXPECT_LT(meanAbsDiff(l, feed()->frame(i).left), 4.0);
      EXPECT_LT(meanAbsDiff(r, feed()->frame(i).right), 4.0);
      continue;
    }
    const int64_t i = whichFrame(l);
    ASSERT_GE(i, 0) << "the left image is no frame of the feed";
    EXPECT_TRUE(same(r, feed()->frame(i).right)) << "right is not the left's partner";
    SE3d exact;
    ASSERT_TRUE(feed()->truth(i, &exact));
    EXPECT_LT((truth.translation() - exact.translation()).norm(), 1e-12)
        << "truth of another frame";
  }
  EXPECT_EQ(rig.cap->counters().damaged.load(), 0u);
}

INSTANTIATE_TEST_SUITE_P(
    All, Layouts,
    ::testing::Combine(::testing::Values(StereoLayout::kTwoDevices, StereoLayout::kSideBySide,
                                         StereoLayout::kTopBottom, StereoLayout::kLineInterleaved),
                       ::testing::Values(PixelFormat::kYuyv, PixelFormat::kUyvy, PixelFormat::kNv12,
                                         PixelFormat::kGrey, PixelFormat::kMjpeg)),
    [](const ::testing::TestParamInfo<Layouts::ParamType>& p) {
      std::string n =
          std::string(toString(std::get<0>(p.param))) + "_" + toString(std::get<1>(p.param));
      std::replace(n.begin(), n.end(), '-', '_');
      return n;
    });

// ---- faults --------------------------------------------------------------------------------

TEST(StereoCapture, DamagedBuffersAndSequenceGapsAreCountedAndSkipped) {
  Rig rig(StereoLayout::kTwoDevices, PixelFormat::kYuyv);
  rig.cap->open();
  ImageU8 l = image(kW, kH), r = image(kW, kH);
  ASSERT_EQ(rig.cap->wait(500), StereoCapture::Next::kPair);
  rig.cap->release();
  rig.emu.damageNext("emulator:left", 2);
  rig.emu.skipNext("emulator:right", 5);
  for (int n = 0; n < 8; ++n) {
    ASSERT_EQ(rig.cap->wait(500), StereoCapture::Next::kPair);
    ASSERT_TRUE(rig.cap->convert(l, r));
    const int64_t i = whichFrame(l);
    ASSERT_GE(i, 0);
    EXPECT_TRUE(same(r, feed()->frame(i).right));  // a damaged left never pairs a wrong right
    rig.cap->release();
  }
  const CaptureCounters& c = rig.cap->counters();
  EXPECT_EQ(c.damaged.load(), 2u);
  EXPECT_EQ(c.sequence_gaps.load(), 5u);
  EXPECT_EQ(c.unpaired.load(), 2u);  // the right frames whose left was damaged
}

TEST(StereoCapture, EyesAtDifferentRatesPairOnlyWithinTheTolerance) {
  Rig rig(StereoLayout::kTwoDevices, PixelFormat::kGrey, /*right_rate=*/30);
  rig.cfg.fps = 60;
  rig.cap->open();
  ImageU8 l = image(kW, kH), r = image(kW, kH);
  int pairs = 0;
  const int64_t until = monotonicNs() + 600'000'000;
  while (monotonicNs() < until) {
    const auto n = rig.cap->wait(200);
    ASSERT_NE(n, StereoCapture::Next::kFault);
    if (n != StereoCapture::Next::kPair) continue;
    ++pairs;
    ASSERT_TRUE(rig.cap->convert(l, r));
    const int64_t i = whichFrame(l);
    ASSERT_GE(i, 0);
    EXPECT_TRUE(same(r, feed()->frame(i).right));
    rig.cap->release();
  }
  // The right eye runs at 30 Hz: every other left frame finds no partner.
  EXPECT_GT(pairs, 10);
  EXPECT_LT(pairs, 24);
  EXPECT_GE(rig.cap->counters().unpaired.load(), static_cast<uint64_t>(pairs) - 2);
}

TEST(StereoCapture, ADeviceThatCannotGiveTheRateIsRefused) {
  EmulatedDeviceSpec spec;
  spec.rate_hz = 30;  // offers 30 and 15 Hz
  Emu e(spec);
  std::string what;
  EXPECT_EQ(openFault(e.emu, request(), &what), V4l2Fault::kFormat);
  EXPECT_NE(what.find("asked for 60"), std::string::npos) << what;
}

TEST(StereoCapture, UnplugMidStreamIsAFaultAndAReopenStreamsAgain) {
  Rig rig(StereoLayout::kTwoDevices, PixelFormat::kYuyv);
  rig.cap->open();
  ASSERT_EQ(rig.cap->wait(500), StereoCapture::Next::kPair);
  rig.cap->release();
  rig.emu.unplug("emulator:right");
  StereoCapture::Next n = StereoCapture::Next::kTimeout;
  for (int k = 0; k < 5 && n != StereoCapture::Next::kFault; ++k) {
    n = rig.cap->wait(200);
    if (n == StereoCapture::Next::kPair) rig.cap->release();
  }
  ASSERT_EQ(n, StereoCapture::Next::kFault);
  EXPECT_EQ(rig.cap->fault(), V4l2Fault::kUnplugged);
  EXPECT_NE(std::string(rig.cap->faultMessage()).find("emulator:right"), std::string::npos);
  rig.cap->close();
  EXPECT_THROW(rig.cap->open(), V4l2Error);  // still gone
  EXPECT_FALSE(rig.cap->isOpen());
  EXPECT_EQ(rig.cap->fault(), V4l2Fault::kMissing);
  rig.emu.replug("emulator:right");
  rig.cap->open();
  EXPECT_EQ(rig.cap->wait(500), StereoCapture::Next::kPair);
  rig.cap->release();
  EXPECT_FALSE(rig.emu.stats("emulator:left").streaming && !rig.cap->isOpen());
}

TEST(StereoCapture, AStalledStreamTimesOutWithoutBlocking) {
  Rig rig(StereoLayout::kSideBySide, PixelFormat::kNv12);
  rig.cap->open();
  ASSERT_EQ(rig.cap->wait(500), StereoCapture::Next::kPair);
  rig.cap->release();
  rig.emu.setStalled("emulator:stereo", true);
  // A frame the emulated DMA had finished before the stall is still delivered (a loaded
  // machine saw one 6 ms later): take it, then time the silence.
  while (rig.cap->wait(50) == StereoCapture::Next::kPair) rig.cap->release();
  const int64_t t0 = monotonicNs();
  EXPECT_EQ(rig.cap->wait(100), StereoCapture::Next::kTimeout);
  const int64_t waited = monotonicNs() - t0;
  EXPECT_GE(waited, 95'000'000);
  EXPECT_LT(waited, 400'000'000);
  rig.emu.setStalled("emulator:stereo", false);
  EXPECT_EQ(rig.cap->wait(500), StereoCapture::Next::kPair);
  rig.cap->release();
}

TEST(StereoCapture, DriversWithoutMonotonicStampsAreStampedAtDequeue) {
  V4l2Emulator emu(feed());
  EmulatedDeviceSpec s;
  s.path = "emulator:stereo";
  s.view = EmulatedView::kTopBottom;
  s.monotonic_stamps = false;
  emu.addDevice(s);
  StereoCaptureConfig c;
  c.layout = StereoLayout::kTopBottom;
  c.left = s.path;
  c.format = PixelFormat::kGrey;
  c.width = kW;
  c.height = 2 * kH;
  StereoCapture cap(emu, c);
  cap.open();
  ASSERT_EQ(cap.wait(500), StereoCapture::Next::kPair);
  EXPECT_TRUE(cap.stampedAtDequeue());
  EXPECT_LT(std::llabs(monotonicNs() - cap.pairTime()), 5'000'000);
  cap.release();
}

TEST(StereoCapture, ASlowConsumerMakesTheDriverDropFramesNotTheCapture) {
  Rig rig(StereoLayout::kTwoDevices, PixelFormat::kGrey);
  rig.cfg.buffers = 2;
  rig.cap = std::make_unique<StereoCapture>(rig.emu, rig.cfg);
  rig.cap->open();
  ASSERT_EQ(rig.cap->wait(500), StereoCapture::Next::kPair);
  sleepUntil(monotonicNs() + 150'000'000);  // hold the pair: ~9 frames due, 1 buffer free
  rig.cap->release();
  for (int n = 0; n < 3; ++n) {
    ASSERT_EQ(rig.cap->wait(500), StereoCapture::Next::kPair);
    rig.cap->release();
  }
  EXPECT_GT(rig.emu.stats("emulator:left").dropped_no_buffer, 4u);
  EXPECT_GT(rig.cap->counters().sequence_gaps.load(), 4u);
}

// ---- listing ---------------------------------------------------------------------------------

TEST(DeviceList, ProbesFormatsSizesAndRates) {
  EmulatedDeviceSpec spec;
  spec.formats = {PixelFormat::kMjpeg, PixelFormat::kYuyv};
  spec.extra_sizes = {{160, 90}};
  Emu e(spec);
  const DeviceListing d = probeDevice(e.emu, "/dev/video0");
  ASSERT_TRUE(d.error.empty()) << d.error;
  EXPECT_TRUE(d.usable());
  EXPECT_EQ(d.card, "trocar emulated camera");
  ASSERT_EQ(d.formats.size(), 2u);
  EXPECT_EQ(fourccString(d.formats[0].fourcc), "MJPG");
  ASSERT_EQ(d.formats[1].sizes.size(), 2u);
  EXPECT_EQ(d.formats[1].sizes[1].width, 160);
  ASSERT_EQ(d.formats[1].sizes[0].fps.size(), 2u);
  EXPECT_DOUBLE_EQ(d.formats[1].sizes[0].fps[0], 60.0);
  EXPECT_DOUBLE_EQ(d.formats[1].sizes[0].fps[1], 30.0);
  const std::string text = describe(d);
  EXPECT_NE(text.find("320x180 @ 60, 30 Hz"), std::string::npos) << text;
  EXPECT_NE(toJson(d).find("\"usable\":true"), std::string::npos);
  const DeviceListing gone = probeDevice(e.emu, "/dev/video7");
  EXPECT_FALSE(gone.usable());
  EXPECT_NE(gone.error.find("cannot open"), std::string::npos);
}

// On a machine with a camera: the real kernel path, read-only (probing sets no format).
TEST(RealV4l2, ProbesTheFirstVideoNode) {
  const std::vector<std::string> nodes = videoNodes();
  if (nodes.empty()) GTEST_SKIP() << "no /dev/video* on this machine";
  const DeviceListing d = probeDevice(kernelV4l2(), nodes.front());
  std::printf("%s", describe(d).c_str());
  if (d.error.empty()) {
    EXPECT_FALSE(d.driver.empty());
  }
}

}  // namespace
}  // namespace trocar
