#include "tools/trocar/debug_view_writer.h"

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <filesystem>
#include <opencv2/imgcodecs.hpp>
#include <opencv2/videoio.hpp>

#include "core/eval/debug_view.h"
#include "core/odometry/odometry.h"
#include "core/types/messages.h"
#include "core/util/error.h"

namespace trocar::cli {

namespace fs = std::filesystem;

namespace {
constexpr int64_t kSameStampNs = 100'000;  // a second trajectory's pose of the same frame

bool endsWith(const std::string& s, const std::string& e) {
  return s.size() >= e.size() && s.compare(s.size() - e.size(), e.size(), e) == 0;
}
}  // namespace

struct DebugViewWriter::Impl {
  DebugView view;
  std::string out, partial;
  bool video = false;
  DebugViewRange range;
  const Trajectory* other = nullptr;
  cv::VideoWriter writer;
  cv::Mat first;  // a video opens at the second frame, when the rate is known
  int64_t t_first = -1, t_prev = -1, t0 = -1;
  int written = 0;
  double max_mm = 0, max_deg = 0;
  int64_t max_at = 0;
  int compared = 0;

  Impl(const SequenceCalibration& c, const std::string& o, const DebugViewRange& r,
       const Trajectory* t)
      : view(c, DebugViewOptions{.width = r.width}), out(o), range(r), other(t) {}

  void openVideo(double fps) {
    const bool mp4 = endsWith(out, ".mp4");
    const int fourcc = mp4 ? cv::VideoWriter::fourcc('m', 'p', '4', 'v')
                           : cv::VideoWriter::fourcc('M', 'J', 'P', 'G');
    const cv::Size size(first.cols, first.rows);
    writer.open(partial, mp4 ? cv::CAP_FFMPEG : cv::CAP_OPENCV_MJPEG, fourcc, fps, size);
    if (!writer.isOpened())
      throw InputError(out + ": OpenCV could not open a video writer for it" +
                       (mp4 ? " (no FFmpeg backend?); write an .avi or PNG frames into a "
                              "directory instead"
                            : ""));
  }

  void write(const cv::Mat& picture, int64_t t_ns) {
    if (!video) {
      char name[32];
      std::snprintf(name, sizeof name, "frame_%06d.png", written);
      const std::string path = (fs::path(out) / name).string();
      if (!cv::imwrite(path, picture)) throw InputError(path + ": cannot write");
    } else if (first.empty() && !writer.isOpened()) {
      picture.copyTo(first);
      t_first = t_ns;
    } else {
      if (!writer.isOpened()) {
        openVideo(t_ns > t_first ? 1e9 / static_cast<double>(t_ns - t_first) : 60.0);
        writer.write(first);
        first.release();
      }
      writer.write(picture);
    }
    ++written;
  }

  // The second trajectory's pose at this frame, and how far it is from the replay's.
  const SE3d* otherPose(const FrameInspection& in, std::string* note) {
    if (!other || other->empty()) return nullptr;
    const auto it =
        std::lower_bound(other->t_ns.begin(), other->t_ns.end(), in.t_ns - kSameStampNs);
    if (it == other->t_ns.end() || std::llabs(*it - in.t_ns) > kSameStampNs) {
      *note = "the --est trajectory has no pose at this frame";
      return nullptr;
    }
    const SE3d& T = other->T_w_c[static_cast<size_t>(it - other->t_ns.begin())];
    if (in.status == TrackingStatus::kInitialising) return &T;
    const double mm = 1e3 * (T.translation() - in.T_w_c.translation()).norm();
    const double deg = (T.so3() * in.T_w_c.so3().inverse()).log().norm() * 180 / M_PI;
    ++compared;
    if (mm > max_mm) max_mm = mm, max_at = in.t_ns;
    max_deg = std::max(max_deg, deg);
    char buf[160];
    std::snprintf(buf, sizeof buf, "--est (magenta): %.3f mm, %.3f deg from this replay", mm, deg);
    *note = buf;
    return &T;
  }
};

DebugViewWriter::DebugViewWriter(const SequenceCalibration& calib, const std::string& out,
                                 const DebugViewRange& range, const Trajectory* other) {
  const bool video = endsWith(out, ".mp4") || endsWith(out, ".avi");
  if (!video) {
    if (fs::exists(out) && !fs::is_directory(out))
      throw InputError(out + ": neither a directory nor an .mp4 or .avi file name");
    if (fs::is_directory(out) && !fs::is_empty(out))
      throw InputError(out +
                       ": not empty (the view writes frame_NNNNNN.png into an empty "
                       "or new directory)");
    std::error_code ec;
    fs::create_directories(out, ec);
    if (ec) throw InputError(out + ": cannot create the directory (" + ec.message() + ")");
  } else if (fs::is_directory(out)) {
    throw InputError(out + ": is a directory");
  }
  impl_ = std::make_unique<Impl>(calib, out, range, other);
  impl_->video = video;
  // The container is told by the extension: x.partial.mp4, renamed when complete.
  const fs::path p(out);
  impl_->partial =
      (p.parent_path() / (p.stem().string() + ".partial" + p.extension().string())).string();
}

DebugViewWriter::~DebugViewWriter() {
  if (!impl_->video || !impl_->writer.isOpened()) return;
  impl_->writer.release();  // not finished: a failed run leaves no video behind
  std::error_code ec;
  fs::remove(impl_->partial, ec);
}

void DebugViewWriter::frame(const StereoFrame& f, const FrameInspection& in) {
  Impl& m = *impl_;
  if (m.t0 < 0) m.t0 = f.t_ns;
  const double t = 1e-9 * static_cast<double>(f.t_ns - m.t0);
  std::string note;
  const SE3d* T_other = m.otherPose(in, &note);
  if (t < m.range.from_s || t > m.range.to_s) return m.view.skip(in);
  m.write(m.view.render(f, in, T_other, note), f.t_ns);
}

int DebugViewWriter::finish() {
  Impl& m = *impl_;
  if (m.video) {
    if (!m.first.empty()) {  // one frame only
      m.openVideo(60.0);
      m.writer.write(m.first);
    }
    if (!m.writer.isOpened()) throw InputError(m.out + ": no frame in the range to write");
    m.writer.release();
    std::error_code ec;
    fs::rename(m.partial, m.out, ec);
    if (ec)
      throw InputError(m.out + ": cannot move " + m.partial + " into place (" + ec.message() + ")");
  }
  return m.written;
}

double DebugViewWriter::otherMaxMm() const { return impl_->max_mm; }
double DebugViewWriter::otherMaxDeg() const { return impl_->max_deg; }
int64_t DebugViewWriter::otherMaxAtNs() const { return impl_->max_at; }
int DebugViewWriter::otherCompared() const { return impl_->compared; }

}  // namespace trocar::cli
