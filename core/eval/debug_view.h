#pragma once
// The paper's debug view (Fig. 3): the left and right images with what the odometry did with
// each landmark, the frame's status and why vision said no, and a 3-D inset of the keyframes'
// shaft lines, which should meet at the estimated trocar, with the map points. One frame in,
// one picture out (render); writing it to PNGs or a video is the caller's (tools/trocar).
//
// Colours (BGR on the grey images): LK tracks of inliers teal with their tails, as the paper;
// ORB stereo matches joining from a keyframe green, joined across the two images; points
// tracked but not judged (vision said no first, or right eye only) yellow; PnP-RANSAC outliers
// red ×, refinement outliers orange ×, LK losses light blue ×.
// Included by the tools that write the view and its tests only (it includes OpenCV's core).
#include <cstdint>
#include <deque>
#include <map>
#include <opencv2/core.hpp>

#include "core/io/calibration.h"
#include "core/odometry/frame_inspection.h"

namespace trocar {

struct DebugViewOptions {
  int width = 1920;        ///< of the picture: the two images side by side, scaled to fit
  int tail = 12;           ///< frames of an LK track drawn behind each point
  int keyframes = 40;      ///< shaft lines drawn in the inset
  int panel_height = 320;  ///< the strip below the images: status, legend and the inset
};

class DebugView {
 public:
  explicit DebugView(const SequenceCalibration& calib, const DebugViewOptions& o = {});

  /// Draws frame f with its inspection. `T_w_c_other`: a second estimate of the same frame
  /// (trocar view --est) drawn in the inset beside the odometry's; `note`: a line of text
  /// under the status (e.g. how far that estimate is). The picture stays valid until the next
  /// call.
  const cv::Mat& render(const StereoFrame& f, const FrameInspection& in,
                        const SE3d* T_w_c_other = nullptr, const std::string& note = "");

  /// A frame not drawn: the tails, the keyframes' lines and the clock go on as if it were.
  void skip(const FrameInspection& in);

  /// Where a full-resolution pixel of eye k lands in the picture.
  cv::Point2f toPicture(int eye, const Eigen::Vector2f& u) const;
  /// The colour a point of this fate is drawn in.
  static cv::Scalar colour(PointFate f);

 private:
  void drawImages(const StereoFrame& f);
  void drawPoints(const FrameInspection& in);
  void drawStatus(const FrameInspection& in, const std::string& note);
  void drawInset(const FrameInspection& in, const SE3d* T_w_c_other);
  void remember(const FrameInspection& in);

  SequenceCalibration calib_;
  DebugViewOptions opt_;
  double scale_ = 1;  ///< picture pixels per image pixel
  int eye_w_ = 0, eye_h_ = 0;
  cv::Mat picture_, grey_;
  /// The last positions of each live landmark, per eye (newest last).
  std::map<uint32_t, std::deque<Eigen::Vector2f>> tail_[2];
  std::deque<SE3d> keyframes_;  ///< the last keyframes' T_w_c
  int64_t t0_ns_ = -1;
  int frame_ = 0;
};

}  // namespace trocar
