#pragma once
// A chessboard's inner corners in an image (`trocar calibrate camera`): OpenCV's detector on
// the image halved (quick to refuse a frame without the whole board), then each corner refined
// on the full image to sub-pixel (cv::cornerSubPix over a window of a quarter square).
#include <Eigen/Core>
#include <vector>

#include "core/types/image.h"

namespace trocar {

struct ChessboardSpec {
  int squares_x = 9, squares_y = 6;  ///< squares; the inner corners are one fewer each way
  double square_m = 0.005;
  int cornersX() const { return squares_x - 1; }
  int cornersY() const { return squares_y - 1; }
  int corners() const { return cornersX() * cornersY(); }
  /// Inner corner k (OpenCV's order: x fastest) on the board, z = 0.
  Eigen::Vector3d corner(int k) const {
    return {square_m * (k % cornersX() + 1), square_m * (k / cornersX() + 1), 0.0};
  }
};

/// The board's inner corners in `img` (pixels, OpenCV's order), or false when the whole board
/// is not seen.
bool detectChessboard(const ImageU8& img, const ChessboardSpec& spec,
                      std::vector<Eigen::Vector2d>* corners);

}  // namespace trocar
