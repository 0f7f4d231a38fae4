#include "core/calib/chessboard.h"

#include <algorithm>
#include <cmath>
#include <opencv2/calib3d.hpp>
#include <opencv2/imgproc.hpp>

namespace trocar {

bool detectChessboard(const ImageU8& img, const ChessboardSpec& spec,
                      std::vector<Eigen::Vector2d>* corners) {
  corners->clear();
  if (!img.data || img.width < 16 || img.height < 16) return false;
  const cv::Mat full(img.height, img.width, CV_8UC1, img.data, static_cast<size_t>(img.stride));
  // Found on a quarter-size image (4x4 fewer pixels: the detector's cost), refined on the full.
  cv::Mat half, small;
  cv::pyrDown(full, half);
  cv::pyrDown(half, small);
  const cv::Size pattern(spec.cornersX(), spec.cornersY());
  std::vector<cv::Point2f> found;
  // The sector-based detector: its corners are good to a fraction of the quarter image's
  // pixel even on steep views, where the classic one's were off by half a square.
  if (!cv::findChessboardCornersSB(small, pattern, found, cv::CALIB_CB_NORMALIZE_IMAGE))
    return false;
  // A window of a quarter of the smallest square side seen (along either axis), 2 to 15 px:
  // wider, on a steep view, and the refinement slides onto the next corner.
  auto window = [&]() {
    double side = 1e9;
    const int nx = spec.cornersX();
    for (int k = 0; k < spec.corners(); ++k) {
      if (k % nx + 1 < nx)
        side = std::min(side, static_cast<double>(cv::norm(found[k + 1] - found[k])));
      if (k + nx < spec.corners())
        side = std::min(side, static_cast<double>(cv::norm(found[k + nx] - found[k])));
    }
    const int w = std::clamp(static_cast<int>(side / 4), 2, 15);
    return cv::Size(w, w);
  };
  // Refined on the half image, then on the full: from the quarter's corners alone the full
  // image's window can start a few pixels off, and slide along an edge on a steep view.
  // pyrDown keeps every second pixel (its kernel centred on 2u): u maps to 2u.
  const cv::TermCriteria stop(cv::TermCriteria::EPS + cv::TermCriteria::COUNT, 50, 1e-3);
  for (cv::Point2f& p : found) p *= 2.0f;
  cv::cornerSubPix(half, found, window(), cv::Size(-1, -1), stop);
  for (cv::Point2f& p : found) p *= 2.0f;
  cv::cornerSubPix(full, found, window(), cv::Size(-1, -1), stop);
  for (const cv::Point2f& p : found) corners->emplace_back(p.x, p.y);
  return true;
}

}  // namespace trocar
