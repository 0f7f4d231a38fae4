#pragma once
// The pixel formats trocar captures, and their conversion to the odometry's grey image.
// The odometry needs luma only: for YUYV/UYVY it is every other byte, for NV12 and GREY the
// first plane, so those are one pass from the mmapped buffer into the frame pool (no further
// copies). MJPEG is decoded with libjpeg-turbo straight to grey: the chroma planes are
// entropy-decoded (they are interleaved with luma in the stream) but never transformed or
// colour-converted. Colour stays available through toBgr() (recording, the debug view).
#include <cstddef>
#include <cstdint>
#include <memory>
#include <string>

#include "core/types/image.h"

namespace cv {
class Mat;
}

namespace trocar {

enum class PixelFormat { kYuyv, kUyvy, kNv12, kGrey, kMjpeg };
constexpr int kPixelFormatCount = 5;

/// V4L2's fourcc of a format (V4L2_PIX_FMT_*).
uint32_t fourcc(PixelFormat f);
/// The format of a fourcc; false for one we do not convert.
bool fromFourcc(uint32_t code, PixelFormat* f);
/// "yuyv", "uyvy", "nv12", "grey", "mjpeg".
const char* toString(PixelFormat f);
/// Case-insensitive name (also "yuv422", "gray", "mjpg"); false if unknown.
bool parsePixelFormat(const std::string& s, PixelFormat* f);
/// "YUYV" from a fourcc (unprintable bytes as '.').
std::string fourccString(uint32_t code);
/// Bytes per line and image size V4L2 drivers report for an uncompressed format; MJPEG's
/// bytes per line is 0 and its size the worst case the emulator allows.
uint32_t bytesPerLine(PixelFormat f, int width);
uint32_t imageBytes(PixelFormat f, int width, int height);

/// A region of a raw frame that is one eye: `rows` rows of `dst` width starting at row `row0`,
/// column `col0`, taking every `row_step`-th row (2 for line-interleaved stereo).
struct EyeRegion {
  int col0 = 0, row0 = 0, row_step = 1;
};

/// Copies the luma of an uncompressed frame's region into dst (dst's size is the region's).
/// Returns false when the buffer is too small for the region (a short or damaged buffer).
bool lumaToGrey(PixelFormat f, const uint8_t* frame, size_t bytes, uint32_t bytes_per_line,
                int frame_height, const EyeRegion& region, ImageU8& dst);

/// Decodes MJPEG (a JPEG per frame, Huffman tables optional as UVC cameras send them) to
/// grey. One per capture thread: it keeps libjpeg's decompressor between frames.
class MjpegDecoder {
 public:
  MjpegDecoder();
  ~MjpegDecoder();
  MjpegDecoder(const MjpegDecoder&) = delete;
  MjpegDecoder& operator=(const MjpegDecoder&) = delete;
  /// Decodes into dst, whose size must be the JPEG's. False (and why in error()) for corrupt
  /// data or a size mismatch; never throws, never exits.
  bool decodeGrey(const uint8_t* data, size_t bytes, ImageU8& dst);
  /// Size of a JPEG from its header (false when it is not a JPEG).
  bool peekSize(const uint8_t* data, size_t bytes, int* width, int* height);
  const char* error() const;

 private:
  bool decode(const uint8_t* data, size_t bytes, ImageU8* dst, int* width, int* height);
  struct Impl;
  std::unique_ptr<Impl> impl_;
};

/// The whole frame in colour (8-bit BGR), for recording and viewing; false on bad data.
bool toBgr(PixelFormat f, const uint8_t* frame, size_t bytes, uint32_t bytes_per_line, int width,
           int height, cv::Mat* bgr);

/// The inverse, for the emulator and tests: a grey image as a frame of format f (chroma
/// neutral). MJPEG is encoded as a colour (YCbCr 4:2:0) JPEG, as UVC cameras send; returns the
/// bytes used (0 when `capacity` is too small).
size_t greyToFormat(PixelFormat f, const ImageU8& grey, uint8_t* out, size_t capacity,
                    int jpeg_quality = 90);

}  // namespace trocar
