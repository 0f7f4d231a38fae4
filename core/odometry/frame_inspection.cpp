#include "core/odometry/frame_inspection.h"

#include <algorithm>

namespace trocar {

const char* toString(PointFate f) {
  switch (f) {
    case PointFate::kTracked:
      return "tracked";
    case PointFate::kInlier:
      return "inlier";
    case PointFate::kNew:
      return "new";
    case PointFate::kLost:
      return "lost";
    case PointFate::kRansacOutlier:
      return "ransac-outlier";
    case PointFate::kRefineOutlier:
      return "refine-outlier";
  }
  return "?";
}

void FrameInspection::clear() {
  std::vector<Point> keep;
  keep.swap(points);
  *this = FrameInspection{};
  keep.clear();
  points.swap(keep);  // the capacity stays
}

int FrameInspection::count(PointFate f) const {
  return static_cast<int>(
      std::count_if(points.begin(), points.end(), [f](const Point& p) { return p.fate == f; }));
}

}  // namespace trocar
