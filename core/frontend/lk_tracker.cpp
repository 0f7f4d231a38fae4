#include "core/frontend/lk_tracker.h"

#include <opencv2/core.hpp>
#include <opencv2/imgproc.hpp>
#include <opencv2/video/tracking.hpp>
#include <utility>

namespace trocar {

// Eigen::Vector2f and cv::Point2f are both two packed floats: point vectors are handed to
// OpenCV as CV_32FC2 headers, without copies.
static_assert(sizeof(Eigen::Vector2f) == sizeof(cv::Point2f));

struct LkTracker::State {
  std::vector<cv::Mat> pyr_prev, pyr_cur;  // images and derivatives, interleaved (OpenCV layout)
  cv::Ptr<cv::CLAHE> clahe;
  cv::Mat equalized;
  int count = 0;
  int width = 0, height = 0;
  std::vector<Eigen::Vector2f> pred;  // predicted flow (input pts_cur - pts_prev)
  std::vector<cv::Point2f> back;      // backward-tracked positions
  std::vector<uint8_t> back_status;
};

namespace {
cv::Mat header(const std::vector<Eigen::Vector2f>& v) {
  return cv::Mat(static_cast<int>(v.size()), 1, CV_32FC2, const_cast<Eigen::Vector2f*>(v.data()));
}
}  // namespace

LkTracker::LkTracker(const LkOptions& o) : opt_(o), s_(std::make_unique<State>()) {
  if (opt_.clahe_clip > 0) s_->clahe = cv::createCLAHE(opt_.clahe_clip, cv::Size(8, 8));
}
LkTracker::~LkTracker() = default;

int LkTracker::imageCount() const { return s_->count; }

void LkTracker::reset() { s_->count = 0; }

bool LkTracker::push(const ImageU8& image) {
  if (image.empty()) return false;
  const cv::Mat m(image.height, image.width, CV_8UC1, image.data,
                  static_cast<size_t>(image.stride));
  // The old previous pyramid's buffers become the new current's: no allocation once sizes settle.
  std::swap(s_->pyr_prev, s_->pyr_cur);
  // Derivatives are stored with the pyramid: each image is the "previous" of LK once forward
  // (next frame) and once backward (this frame), so its Scharr gradients are computed only here.
  const cv::Mat* base = &m;
  if (s_->clahe) {
    s_->clahe->apply(m, s_->equalized);
    base = &s_->equalized;
  }
  cv::buildOpticalFlowPyramid(*base, s_->pyr_cur, cv::Size(opt_.window, opt_.window), opt_.levels,
                              /*withDerivatives=*/true);
  const bool same_size = image.width == s_->width && image.height == s_->height;
  s_->width = image.width;
  s_->height = image.height;
  s_->count = (s_->count >= 1 && same_size) ? 2 : 1;
  return true;
}

void LkTracker::track(const std::vector<Eigen::Vector2f>& pts_prev,
                      std::vector<Eigen::Vector2f>* pts_cur, std::vector<uint8_t>* status) {
  const size_t n = pts_prev.size();
  if (pts_cur->size() != n) *pts_cur = pts_prev;
  status->assign(n, 0);
  if (n == 0 || s_->count < 2) return;

  const cv::Size win(opt_.window, opt_.window);
  const cv::TermCriteria term(cv::TermCriteria::COUNT | cv::TermCriteria::EPS, opt_.max_iterations,
                              opt_.epsilon);
  // The predicted flow, kept for the backward pass (the forward pass overwrites pts_cur).
  s_->pred.resize(n);
  for (size_t i = 0; i < n; ++i) s_->pred[i] = (*pts_cur)[i] - pts_prev[i];
  const cv::Mat prev = header(pts_prev);
  cv::Mat cur = header(*pts_cur);
  cv::Mat st(static_cast<int>(n), 1, CV_8UC1, status->data());
  cv::calcOpticalFlowPyrLK(s_->pyr_prev, s_->pyr_cur, prev, cur, st, cv::noArray(), win,
                           opt_.levels, term, cv::OPTFLOW_USE_INITIAL_FLOW, opt_.min_eig);

  // Backward, started at the tracked position minus the *predicted* flow, so that it faces the
  // same prediction error as the forward pass. Started at pts_prev (tracked minus tracked flow)
  // it would begin at the answer, and a forward pass caught in a wrong minimum would pass.
  s_->back.resize(n);
  for (size_t i = 0; i < n; ++i) {
    const Eigen::Vector2f b = (*pts_cur)[i] - s_->pred[i];
    s_->back[i] = cv::Point2f(b.x(), b.y());
  }
  s_->back_status.resize(n);
  cv::calcOpticalFlowPyrLK(s_->pyr_cur, s_->pyr_prev, cur, s_->back, s_->back_status, cv::noArray(),
                           win, opt_.levels, term, cv::OPTFLOW_USE_INITIAL_FLOW, opt_.min_eig);

  const float fb2 = static_cast<float>(opt_.fb_max_px * opt_.fb_max_px);
  const float xmax = static_cast<float>(s_->width) - 0.5f,
              ymax = static_cast<float>(s_->height) - 0.5f;
  for (size_t i = 0; i < n; ++i) {
    if (!(*status)[i] || !s_->back_status[i]) {
      (*status)[i] = 0;
      continue;
    }
    const Eigen::Vector2f& u = (*pts_cur)[i];
    const float dx = s_->back[i].x - pts_prev[i].x(), dy = s_->back[i].y - pts_prev[i].y();
    const bool inside = u.x() >= -0.5f && u.y() >= -0.5f && u.x() < xmax && u.y() < ymax;
    (*status)[i] = (inside && dx * dx + dy * dy < fb2) ? 1 : 0;
  }
}

}  // namespace trocar
