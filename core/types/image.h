#pragma once
// A grey 8-bit image that owns or borrows its pixels. Kept free of OpenCV so that
// message types stay cheap to include; wrap it in a cv::Mat header where OpenCV is used.
#include <cstdint>
#include <memory>
#include <vector>

namespace trocar {

struct ImageU8 {
  int width = 0;
  int height = 0;
  int stride = 0;  ///< bytes per row
  uint8_t* data = nullptr;
  std::shared_ptr<std::vector<uint8_t>> storage;  ///< null when borrowing

  /// Allocates width*height pixels (contiguous rows); reuses storage of the same size.
  void allocate(int w, int h) {
    if (storage && storage.use_count() == 1 && w == width && h == height) return;
    storage = std::make_shared<std::vector<uint8_t>>(static_cast<size_t>(w) * h);
    width = w;
    height = h;
    stride = w;
    data = storage->data();
  }
  uint8_t* row(int y) { return data + static_cast<ptrdiff_t>(y) * stride; }
  const uint8_t* row(int y) const { return data + static_cast<ptrdiff_t>(y) * stride; }
  bool empty() const { return data == nullptr || width <= 0 || height <= 0; }
};

}  // namespace trocar
