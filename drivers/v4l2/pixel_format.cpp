#include "drivers/v4l2/pixel_format.h"

#include <jpeglib.h>
#include <linux/videodev2.h>

#include <algorithm>
#include <cctype>
#include <csetjmp>
#include <cstdio>
#include <cstring>
#include <opencv2/core.hpp>
#include <opencv2/imgcodecs.hpp>
#include <opencv2/imgproc.hpp>
#include <vector>
#if defined(__SSE2__)
#include <emmintrin.h>
#endif

namespace trocar {

uint32_t fourcc(PixelFormat f) {
  switch (f) {
    case PixelFormat::kYuyv:
      return V4L2_PIX_FMT_YUYV;
    case PixelFormat::kUyvy:
      return V4L2_PIX_FMT_UYVY;
    case PixelFormat::kNv12:
      return V4L2_PIX_FMT_NV12;
    case PixelFormat::kGrey:
      return V4L2_PIX_FMT_GREY;
    case PixelFormat::kMjpeg:
      return V4L2_PIX_FMT_MJPEG;
  }
  return 0;
}

bool fromFourcc(uint32_t code, PixelFormat* f) {
  for (int i = 0; i < kPixelFormatCount; ++i) {
    if (fourcc(static_cast<PixelFormat>(i)) == code) {
      *f = static_cast<PixelFormat>(i);
      return true;
    }
  }
  if (code == V4L2_PIX_FMT_JPEG) {  // some grabbers name their MJPEG this way
    *f = PixelFormat::kMjpeg;
    return true;
  }
  return false;
}

const char* toString(PixelFormat f) {
  static const char* names[] = {"yuyv", "uyvy", "nv12", "grey", "mjpeg"};
  return names[static_cast<int>(f)];
}

bool parsePixelFormat(const std::string& s, PixelFormat* f) {
  std::string l = s;
  std::transform(l.begin(), l.end(), l.begin(), [](unsigned char c) { return std::tolower(c); });
  if (l == "yuv422") l = "yuyv";
  if (l == "gray") l = "grey";
  if (l == "mjpg") l = "mjpeg";
  for (int i = 0; i < kPixelFormatCount; ++i) {
    if (l == toString(static_cast<PixelFormat>(i))) {
      *f = static_cast<PixelFormat>(i);
      return true;
    }
  }
  return false;
}

std::string fourccString(uint32_t code) {
  std::string s(4, '.');
  for (int i = 0; i < 4; ++i) {
    const char c = static_cast<char>((code >> (8 * i)) & 0xff);
    if (std::isprint(static_cast<unsigned char>(c))) s[static_cast<size_t>(i)] = c;
  }
  return s;
}

uint32_t bytesPerLine(PixelFormat f, int width) {
  const uint32_t w = static_cast<uint32_t>(width);
  switch (f) {
    case PixelFormat::kYuyv:
    case PixelFormat::kUyvy:
      return 2 * w;
    case PixelFormat::kNv12:
    case PixelFormat::kGrey:
      return w;
    case PixelFormat::kMjpeg:
      return 0;
  }
  return 0;
}

uint32_t imageBytes(PixelFormat f, int width, int height) {
  const uint32_t w = static_cast<uint32_t>(width), h = static_cast<uint32_t>(height);
  switch (f) {
    case PixelFormat::kYuyv:
    case PixelFormat::kUyvy:
      return 2 * w * h;
    case PixelFormat::kNv12:
      return w * h + 2 * ((w + 1) / 2) * ((h + 1) / 2);
    case PixelFormat::kGrey:
      return w * h;
    case PixelFormat::kMjpeg:
      return 2 * w * h;  // worst case, as uvcvideo's dwMaxVideoFrameSize
  }
  return 0;
}

namespace {

// Every other byte, starting at `first` (0: YUYV's Y0 U Y1 V; 1: UYVY's U Y0 V Y1).
void packedLuma(const uint8_t* src, uint8_t* dst, int w, int first) {
  int x = 0;
#if defined(__SSE2__)
  const __m128i low = _mm_set1_epi16(0x00ff);
  for (; x + 16 <= w; x += 16) {
    __m128i a = _mm_loadu_si128(reinterpret_cast<const __m128i*>(src + 2 * x));
    __m128i b = _mm_loadu_si128(reinterpret_cast<const __m128i*>(src + 2 * x + 16));
    if (first == 0) {
      a = _mm_and_si128(a, low);
      b = _mm_and_si128(b, low);
    } else {
      a = _mm_srli_epi16(a, 8);
      b = _mm_srli_epi16(b, 8);
    }
    _mm_storeu_si128(reinterpret_cast<__m128i*>(dst + x), _mm_packus_epi16(a, b));
  }
#endif
  for (; x < w; ++x) dst[x] = src[2 * x + first];
}

}  // namespace

bool lumaToGrey(PixelFormat f, const uint8_t* frame, size_t bytes, uint32_t bpl, int frame_height,
                const EyeRegion& r, ImageU8& dst) {
  if (f == PixelFormat::kMjpeg || dst.empty() || r.row_step < 1) return false;
  const size_t bpp = (f == PixelFormat::kYuyv || f == PixelFormat::kUyvy) ? 2 : 1;
  const int last_row = r.row0 + (dst.height - 1) * r.row_step;
  const size_t row_bytes = (static_cast<size_t>(r.col0) + static_cast<size_t>(dst.width)) * bpp;
  if (r.col0 < 0 || r.row0 < 0 || last_row >= frame_height || row_bytes > bpl ||
      static_cast<size_t>(last_row) * bpl + row_bytes > bytes)
    return false;
  for (int y = 0; y < dst.height; ++y) {
    const uint8_t* src = frame + static_cast<size_t>(r.row0 + y * r.row_step) * bpl +
                         static_cast<size_t>(r.col0) * bpp;
    if (bpp == 1) {
      std::memcpy(dst.row(y), src, static_cast<size_t>(dst.width));
    } else {
      packedLuma(src, dst.row(y), dst.width, f == PixelFormat::kYuyv ? 0 : 1);
    }
  }
  return true;
}

// ---- MJPEG -------------------------------------------------------------------------------

struct MjpegDecoder::Impl {
  // libjpeg reports errors through error_exit, which must not return: jump back to the
  // decoder instead of the default exit(). Nothing with a destructor lives between the two.
  struct Err {
    jpeg_error_mgr mgr;  // first, so libjpeg's pointer to it is a pointer to Err
    std::jmp_buf jump;
  };
  jpeg_decompress_struct cinfo{};
  Err err{};
  char message[JMSG_LENGTH_MAX] = "";

  static void onError(j_common_ptr c) {
    Err* e = reinterpret_cast<Err*>(c->err);
    std::longjmp(e->jump, 1);
  }
  // Warnings (level < 0) are corrupt data: with a memory source libjpeg never suspends on a
  // short frame, it warns (JWRN_JPEG_EOF), pads with an EOI and fills the rest with zero
  // coefficients. Counted here; decode() refuses a frame that had any.
  static void onMessage(j_common_ptr c, int level) {
    if (level < 0) ++c->err->num_warnings;
  }

  void remember() { (*cinfo.err->format_message)(reinterpret_cast<j_common_ptr>(&cinfo), message); }
};

MjpegDecoder::MjpegDecoder() : impl_(std::make_unique<Impl>()) {
  impl_->cinfo.err = jpeg_std_error(&impl_->err.mgr);
  impl_->err.mgr.error_exit = &Impl::onError;
  impl_->err.mgr.emit_message = &Impl::onMessage;
  jpeg_create_decompress(&impl_->cinfo);
}

MjpegDecoder::~MjpegDecoder() { jpeg_destroy_decompress(&impl_->cinfo); }

const char* MjpegDecoder::error() const { return impl_->message; }

bool MjpegDecoder::peekSize(const uint8_t* data, size_t bytes, int* width, int* height) {
  return decode(data, bytes, nullptr, width, height);
}

bool MjpegDecoder::decodeGrey(const uint8_t* data, size_t bytes, ImageU8& dst) {
  int w = 0, h = 0;
  return decode(data, bytes, &dst, &w, &h);
}

// The header, then (dst given) the luma. setjmp lives here, in the frame that stays alive while
// libjpeg may jump back.
bool MjpegDecoder::decode(const uint8_t* data, size_t bytes, ImageU8* dst, int* width,
                          int* height) {
  jpeg_decompress_struct& c = impl_->cinfo;
  if (bytes < 4 || data[0] != 0xff || data[1] != 0xd8) {
    std::snprintf(impl_->message, sizeof(impl_->message), "not a JPEG (no SOI marker)");
    return false;
  }
  if (setjmp(impl_->err.jump)) {
    impl_->remember();
    jpeg_abort_decompress(&c);
    return false;
  }
  jpeg_mem_src(&c, const_cast<unsigned char*>(data), static_cast<unsigned long>(bytes));
  jpeg_read_header(&c, TRUE);
  *width = static_cast<int>(c.image_width);
  *height = static_cast<int>(c.image_height);
  if (!dst) {
    jpeg_abort_decompress(&c);
    return true;
  }
  if (*width != dst->width || *height != dst->height) {
    std::snprintf(impl_->message, sizeof(impl_->message), "JPEG is %dx%d, expected %dx%d", *width,
                  *height, dst->width, dst->height);
    jpeg_abort_decompress(&c);
    return false;
  }
  c.out_color_space = JCS_GRAYSCALE;  // luma only: no chroma IDCT, no colour conversion
  c.dct_method = JDCT_ISLOW;          // (IFAST is no faster here: Huffman decoding dominates)
  jpeg_start_decompress(&c);
  JSAMPROW rows[16];
  while (c.output_scanline < c.output_height) {
    const JDIMENSION n = std::min<JDIMENSION>(16, c.output_height - c.output_scanline);
    for (JDIMENSION i = 0; i < n; ++i) rows[i] = dst->row(static_cast<int>(c.output_scanline + i));
    if (jpeg_read_scanlines(&c, rows, n) == 0) break;  // suspended: truncated data
  }
  bool ok = c.output_scanline == c.output_height;
  if (ok) {
    jpeg_finish_decompress(&c);
    ok = c.err->num_warnings == 0;  // reset by jpeg_read_header for each image
  } else {
    jpeg_abort_decompress(&c);
  }
  if (!ok) std::snprintf(impl_->message, sizeof(impl_->message), "truncated or corrupt JPEG");
  return ok;
}

// ---- colour and the inverse ----------------------------------------------------------------

bool toBgr(PixelFormat f, const uint8_t* frame, size_t bytes, uint32_t bpl, int w, int h,
           cv::Mat* bgr) {
  uint8_t* p = const_cast<uint8_t*>(frame);  // cv::Mat headers over read-only data
  const size_t need = f == PixelFormat::kNv12 ? static_cast<size_t>(bpl) * (h + (h + 1) / 2)
                                              : static_cast<size_t>(bpl) * h;
  if (f != PixelFormat::kMjpeg && (bytes < need || bpl < bytesPerLine(f, w))) return false;
  switch (f) {
    case PixelFormat::kYuyv:
      cv::cvtColor(cv::Mat(h, w, CV_8UC2, p, bpl), *bgr, cv::COLOR_YUV2BGR_YUYV);
      return true;
    case PixelFormat::kUyvy:
      cv::cvtColor(cv::Mat(h, w, CV_8UC2, p, bpl), *bgr, cv::COLOR_YUV2BGR_UYVY);
      return true;
    case PixelFormat::kNv12:
      cv::cvtColor(cv::Mat(h + h / 2, w, CV_8UC1, p, bpl), *bgr, cv::COLOR_YUV2BGR_NV12);
      return true;
    case PixelFormat::kGrey:
      cv::cvtColor(cv::Mat(h, w, CV_8UC1, p, bpl), *bgr, cv::COLOR_GRAY2BGR);
      return true;
    case PixelFormat::kMjpeg:
      *bgr = cv::imdecode(cv::Mat(1, static_cast<int>(bytes), CV_8UC1, p), cv::IMREAD_COLOR);
      return !bgr->empty() && bgr->cols == w && bgr->rows == h;
  }
  return false;
}

size_t greyToFormat(PixelFormat f, const ImageU8& g, uint8_t* out, size_t capacity, int quality) {
  const size_t w = static_cast<size_t>(g.width), h = static_cast<size_t>(g.height);
  if (f == PixelFormat::kMjpeg) {
    cv::Mat bgr;
    cv::cvtColor(cv::Mat(g.height, g.width, CV_8UC1, const_cast<uint8_t*>(g.data),
                         static_cast<size_t>(g.stride)),
                 bgr, cv::COLOR_GRAY2BGR);
    std::vector<uint8_t> jpeg;
    cv::imencode(".jpg", bgr, jpeg, {cv::IMWRITE_JPEG_QUALITY, quality});
    if (jpeg.size() > capacity) return 0;
    std::memcpy(out, jpeg.data(), jpeg.size());
    return jpeg.size();
  }
  const size_t n = imageBytes(f, g.width, g.height);
  if (n > capacity) return 0;
  for (size_t y = 0; y < h; ++y) {
    const uint8_t* src = g.row(static_cast<int>(y));
    switch (f) {
      case PixelFormat::kYuyv:
      case PixelFormat::kUyvy: {
        uint8_t* d = out + y * 2 * w;
        const size_t luma = f == PixelFormat::kYuyv ? 0 : 1;
        for (size_t x = 0; x < w; ++x) {
          d[2 * x + luma] = src[x];
          d[2 * x + 1 - luma] = 128;
        }
        break;
      }
      case PixelFormat::kNv12:
      case PixelFormat::kGrey:
        std::memcpy(out + y * w, src, w);
        break;
      case PixelFormat::kMjpeg:
        break;
    }
  }
  if (f == PixelFormat::kNv12) std::memset(out + w * h, 128, n - w * h);
  return n;
}

}  // namespace trocar
