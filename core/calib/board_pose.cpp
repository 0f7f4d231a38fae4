#include "core/calib/board_pose.h"

#include <cmath>
#include <opencv2/calib3d.hpp>

namespace trocar {

namespace {
// Board corner of detected corner c when the detector's order runs reversed along x (flip & 1)
// and/or y (flip & 2).
int boardCorner(const ChessboardSpec& spec, int c, int flip) {
  const int nx = spec.cornersX(), ny = spec.cornersY();
  const int i = flip & 1 ? nx - 1 - c % nx : c % nx, j = flip & 2 ? ny - 1 - c / nx : c / nx;
  return j * nx + i;
}

bool solveOrder(const std::vector<cv::Point2d>& xn, const std::vector<Eigen::Vector2d>& corners,
                const PinholeRadtan& cam, const ChessboardSpec& spec, int flip, BoardPose* out) {
  std::vector<cv::Point3d> obj;
  for (int c = 0; c < spec.corners(); ++c) {
    const Eigen::Vector3d p = spec.corner(boardCorner(spec, c, flip));
    obj.emplace_back(p.x(), p.y(), p.z());
  }
  cv::Mat rvec, tvec;
  const cv::Mat K = cv::Mat::eye(3, 3, CV_64F);
  if (!cv::solvePnP(obj, xn, K, cv::noArray(), rvec, tvec, false, cv::SOLVEPNP_IPPE)) return false;
  cv::solvePnPRefineLM(obj, xn, K, cv::noArray(), rvec, tvec);
  const SE3d T(SO3d::exp({rvec.at<double>(0), rvec.at<double>(1), rvec.at<double>(2)}),
               {tvec.at<double>(0), tvec.at<double>(1), tvec.at<double>(2)});
  // The camera on the board's face side (+z): the other side is the board seen from behind.
  if ((T.inverse().translation()).z() <= 0) return false;
  double s2 = 0;
  for (int c = 0; c < spec.corners(); ++c) {
    Eigen::Vector2d u;
    if (!cam.project(Eigen::Vector3d(T * Eigen::Vector3d(obj[c].x, obj[c].y, obj[c].z)), &u,
                     nullptr))
      return false;
    s2 += (u - corners[static_cast<size_t>(c)]).squaredNorm();
  }
  out->T_c_b = T;
  out->rms_px = std::sqrt(s2 / spec.corners());
  return true;
}
}  // namespace

bool boardPose(const std::vector<Eigen::Vector2d>& corners, const PinholeRadtan& cam,
               const ChessboardSpec& spec, const SO3d* near, BoardPose* out) {
  if (static_cast<int>(corners.size()) != spec.corners() || spec.corners() < 4) return false;
  std::vector<cv::Point2d> xn;
  for (const Eigen::Vector2d& u : corners) {
    Eigen::Vector2d x;
    if (!cam.undistort(u, &x)) return false;
    xn.emplace_back(x.x(), x.y());
  }
  bool found = false;
  double best = 1e300;
  for (int flip = 0; flip < 4; ++flip) {
    BoardPose p;
    if (!solveOrder(xn, corners, cam, spec, flip, &p)) continue;
    // Nearest the given rotation; without one, the detector's order first.
    const double d = near ? (p.T_c_b.so3() * near->inverse()).log().norm() : flip;
    if (d < best) best = d, *out = p, found = true;
  }
  return found;
}

bool boardPose(const ImageU8& img, const PinholeRadtan& cam, const ChessboardSpec& spec,
               const SO3d* near, BoardPose* out) {
  std::vector<Eigen::Vector2d> corners;
  return detectChessboard(img, spec, &corners) && boardPose(corners, cam, spec, near, out);
}

}  // namespace trocar
