#include "core/calib/stereo_calibration.h"

#include <algorithm>
#include <opencv2/calib3d.hpp>
#include <string>

#include "core/util/error.h"

namespace trocar {
namespace {

constexpr int kMinViews = 6;

using Points2 = std::vector<cv::Point2f>;

std::vector<cv::Point3f> boardPoints(const ChessboardSpec& spec) {
  std::vector<cv::Point3f> p;
  for (int k = 0; k < spec.corners(); ++k) {
    const Eigen::Vector3d c = spec.corner(k);
    p.emplace_back(static_cast<float>(c.x()), static_cast<float>(c.y()), 0.0f);
  }
  return p;
}

Points2 toCv(const std::vector<Eigen::Vector2d>& v) {
  Points2 p;
  for (const Eigen::Vector2d& x : v)
    p.emplace_back(static_cast<float>(x.x()), static_cast<float>(x.y()));
  return p;
}

const cv::TermCriteria kCriteria(cv::TermCriteria::COUNT + cv::TermCriteria::EPS, 100, 1e-12);

struct EyeFit {
  cv::Mat K, D;
  double rms = 0;
  std::vector<int> used;                        ///< indices into the views
  std::vector<double> view_rms;                 ///< per used view
  std::vector<std::pair<int, double>> dropped;  ///< view and its RMS when it was dropped
  cv::Mat sigma;
};

EyeFit fitEye(const std::vector<Points2>& corners, std::vector<int> ids, const ChessboardSpec& spec,
              cv::Size size, const StereoCalibrationOptions& o, const char* eye) {
  if (static_cast<int>(ids.size()) < kMinViews)
    throw InputError(std::string("the ") + eye + " eye saw the whole board in " +
                     std::to_string(ids.size()) + " views (" + std::to_string(kMinViews) +
                     " at least): hold it in view, whole, at different angles and places");
  const int flags = o.k3 ? 0 : cv::CALIB_FIX_K3;
  EyeFit f;
  for (int pass = 0; pass < 2; ++pass) {
    std::vector<std::vector<cv::Point3f>> obj(ids.size(), boardPoints(spec));
    std::vector<Points2> img;
    for (int i : ids) img.push_back(corners[static_cast<size_t>(i)]);
    std::vector<cv::Mat> rvecs, tvecs;
    cv::Mat sigma_extr, per_view;
    f.K = cv::Mat(), f.D = cv::Mat();
    f.rms = cv::calibrateCamera(obj, img, size, f.K, f.D, rvecs, tvecs, f.sigma, sigma_extr,
                                per_view, flags, kCriteria);
    f.used = ids;
    f.view_rms.assign(per_view.begin<double>(), per_view.end<double>());
    // Views far above the median did not see the board as the others did (blur, a bad corner).
    std::vector<double> sorted = f.view_rms;
    std::nth_element(sorted.begin(), sorted.begin() + sorted.size() / 2, sorted.end());
    const double limit = std::max(0.5, o.outlier_ratio * sorted[sorted.size() / 2]);
    std::vector<int> kept;
    std::vector<std::pair<int, double>> dropped;
    for (size_t k = 0; k < ids.size(); ++k)
      if (f.view_rms[k] <= limit)
        kept.push_back(ids[k]);
      else
        dropped.emplace_back(ids[k], f.view_rms[k]);
    if (kept.size() == ids.size() || static_cast<int>(kept.size()) < kMinViews) break;
    ids = kept;
    f.dropped = dropped;
  }
  return f;
}

PinholeRadtan toCamera(const cv::Mat& K, const cv::Mat& D, cv::Size size) {
  PinholeRadtan c;
  c.width = size.width, c.height = size.height;
  c.fx = K.at<double>(0, 0), c.fy = K.at<double>(1, 1);
  c.cx = K.at<double>(0, 2), c.cy = K.at<double>(1, 2);
  c.k1 = D.at<double>(0), c.k2 = D.at<double>(1), c.p1 = D.at<double>(2), c.p2 = D.at<double>(3);
  c.k3 = D.total() > 4 ? D.at<double>(4) : 0.0;
  c.finalize();
  return c;
}

Eigen::Matrix<double, 9, 1> firstNine(const cv::Mat& sigma) {
  Eigen::Matrix<double, 9, 1> s = Eigen::Matrix<double, 9, 1>::Zero();
  for (int i = 0; i < 9 && i < static_cast<int>(sigma.total()); ++i) s(i) = sigma.at<double>(i);
  return s;
}

}  // namespace

StereoCalibrationResult calibrateStereo(const std::vector<BoardView>& views,
                                        const ChessboardSpec& spec, int width, int height,
                                        const StereoCalibrationOptions& o) {
  const cv::Size size(width, height);
  std::vector<Points2> left(views.size()), right(views.size());
  std::vector<int> seen_left, seen_right;
  for (size_t k = 0; k < views.size(); ++k) {
    const int n = spec.corners();
    if (static_cast<int>(views[k].left.size()) == n)
      left[k] = toCv(views[k].left), seen_left.push_back(static_cast<int>(k));
    if (static_cast<int>(views[k].right.size()) == n)
      right[k] = toCv(views[k].right), seen_right.push_back(static_cast<int>(k));
  }
  const EyeFit l = fitEye(left, seen_left, spec, size, o, "left");
  const EyeFit r = fitEye(right, seen_right, spec, size, o, "right");
  StereoCalibrationResult res;
  res.views.resize(views.size());
  for (size_t k = 0; k < views.size(); ++k) res.views[k].t_ns = views[k].t_ns;
  for (size_t k = 0; k < l.used.size(); ++k)
    res.views[static_cast<size_t>(l.used[k])].left_px = l.view_rms[k];
  for (size_t k = 0; k < r.used.size(); ++k)
    res.views[static_cast<size_t>(r.used[k])].right_px = r.view_rms[k];
  for (const auto& [k, rms] : l.dropped)
    res.views[static_cast<size_t>(k)].left_px = rms,
    res.views[static_cast<size_t>(k)].dropped = true;
  for (const auto& [k, rms] : r.dropped)
    res.views[static_cast<size_t>(k)].right_px = rms,
    res.views[static_cast<size_t>(k)].dropped = true;
  // Both eyes together, over the views both kept.
  std::vector<Points2> both_l, both_r;
  for (size_t k = 0; k < views.size(); ++k) {
    const ViewResidual& v = res.views[k];
    if (!v.dropped && v.left_px >= 0 && v.right_px >= 0)
      both_l.push_back(left[k]), both_r.push_back(right[k]);
  }
  if (static_cast<int>(both_l.size()) < kMinViews)
    throw InputError("both eyes saw the whole board together in " + std::to_string(both_l.size()) +
                     " views (" + std::to_string(kMinViews) +
                     " at least): hold it where both see it");
  std::vector<std::vector<cv::Point3f>> obj(both_l.size(), boardPoints(spec));
  cv::Mat K0 = l.K.clone(), D0 = l.D.clone(), K1 = r.K.clone(), D1 = r.D.clone(), R, T, E, F;
  const int flags = cv::CALIB_USE_INTRINSIC_GUESS | (o.k3 ? 0 : cv::CALIB_FIX_K3);
  res.rms_stereo_px =
      cv::stereoCalibrate(obj, both_l, both_r, K0, D0, K1, D1, size, R, T, E, F, flags, kCriteria);
  res.rig.cam0 = toCamera(K0, D0, size);
  res.rig.cam1 = toCamera(K1, D1, size);
  Eigen::Matrix3d R_c1_c0;
  for (int i = 0; i < 3; ++i)
    for (int j = 0; j < 3; ++j) R_c1_c0(i, j) = R.at<double>(i, j);
  const Eigen::Vector3d t_c1_c0(T.at<double>(0), T.at<double>(1), T.at<double>(2));
  res.rig.T_c0_c1 = SE3d(SO3d::fromMatrix(R_c1_c0), t_c1_c0).inverse();
  res.rms_left_px = l.rms, res.rms_right_px = r.rms;
  res.sigma_left = firstNine(l.sigma), res.sigma_right = firstNine(r.sigma);
  res.views_left = static_cast<int>(l.used.size()),
  res.views_right = static_cast<int>(r.used.size());
  res.views_stereo = static_cast<int>(both_l.size());
  return res;
}

}  // namespace trocar
