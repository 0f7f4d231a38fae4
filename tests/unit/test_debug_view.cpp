// The debug view (the paper's Fig. 3): the odometry's inspection of each frame accounts for
// every landmark and agrees with its estimate; a frame of another scene is rejected and the
// view shows why; `trocar view` / `trocar replay --debug-view` write PNGs and videos, and
// refuse what they cannot write.
#include <gtest/gtest.h>

#include <filesystem>
#include <fstream>
#include <functional>
#include <iterator>
#include <opencv2/imgcodecs.hpp>
#include <opencv2/videoio.hpp>
#include <set>

#include "core/eval/debug_view.h"
#include "core/odometry/odometry.h"
#include "core/sim/export.h"
#include "core/sim/simulator.h"
#include "tests/support/feed_simulator.h"
#include "tests/unit/run_command.h"
#include "tests/unit/temp_dirs.h"

using namespace trocar;
namespace fs = std::filesystem;

namespace {

bool live(PointFate f) {
  return f == PointFate::kTracked || f == PointFate::kInlier || f == PointFate::kNew;
}

std::set<uint32_t> ids(const FrameInspection& in, bool live_only) {
  std::set<uint32_t> s;
  for (const auto& p : in.points)
    if (!live_only || live(p.fate)) s.insert(p.id);
  return s;
}

// A sweep at 640x360 through the odometry with an inspection attached; frame `tamper_at` is
// changed by `tamper` (with the simulator, to render another frame) and kept in `images`.
struct Inspected {
  std::vector<FrameInspection> frames;
  std::vector<OdometryEstimate> estimates;
  std::vector<StereoFrame> images;  ///< of the frames kept (keep)
  SequenceCalibration calib;
};

using Tamper = std::function<void(Simulator&, StereoFrame*)>;
Inspected inspectSweep(double seconds, int64_t tamper_at = -1, const Tamper& tamper = nullptr) {
  Simulator sim(loadScenario(
      "sweep", {"camera.width=640", "camera.height=360", "duration_s=" + std::to_string(seconds)}));
  Inspected r;
  r.calib = calibrationOf(sim);
  Odometry odo(r.calib, OdometryOptions{});
  odo.expectIr(true);
  FrameInspection in;
  odo.inspect(&in);
  StereoFrame frame;
  testing_support::feedSimulator(sim, odo, [&](int64_t k) {
    sim.renderFrame(k, frame);
    if (k == tamper_at) tamper(sim, &frame);
    r.estimates.push_back(odo.process(frame));
    r.frames.push_back(in);
    // Shared, so the next frame is rendered into new storage (ImageU8::allocate).
    if (k == tamper_at) r.images.push_back(frame);
  });
  return r;
}

// Frame 100 of the sweep as the view sees it after `tamper`.
struct Tampered {
  Inspected run;
  const FrameInspection* in = nullptr;
};
Tampered tamperedFrame(const Tamper& tamper) {
  Tampered t{inspectSweep(2.0, 100, tamper)};
  for (const auto& f : t.run.frames)
    if (f.t_ns == t.run.images.at(0).t_ns) t.in = &f;
  return t;
}

// The points of `fates` are drawn in their colours where they were (the left image): the
// fraction found so, of those checked.
double drawnInTheirColours(const Inspected& r, const FrameInspection& in,
                           std::initializer_list<PointFate> fates, int* checked) {
  DebugView view(r.calib, DebugViewOptions{.width = 1280}), plain(r.calib, {.width = 1280});
  FrameInspection bare = in;
  bare.points.clear();
  const cv::Mat with = view.render(r.images[0], in), without = plain.render(r.images[0], bare);
  int drawn = 0;
  *checked = 0;
  for (const auto& p : in.points) {
    if (std::find(fates.begin(), fates.end(), p.fate) == fates.end()) continue;
    const cv::Point2f q = view.toPicture(0, p.u[0]);
    const cv::Rect box = cv::Rect(static_cast<int>(q.x) - 3, static_cast<int>(q.y) - 3, 7, 7) &
                         cv::Rect(0, 0, with.cols / 2, with.rows);
    if (box.area() < 49) continue;
    ++*checked;
    const cv::Scalar c = DebugView::colour(p.fate);
    bool found = false;
    for (int y = box.y; y < box.y + box.height && !found; ++y)
      for (int x = box.x; x < box.x + box.width && !found; ++x) {
        // Near the colour, and not the image's own pixel (grey, unlike every colour).
        const cv::Vec3b a = with.at<cv::Vec3b>(y, x), b = without.at<cv::Vec3b>(y, x);
        const cv::Vec3d ad(a[0], a[1], a[2]), bd(b[0], b[1], b[2]);
        found = cv::norm(ad - cv::Vec3d(c[0], c[1], c[2])) < 40 && cv::norm(ad - bd) > 40;
      }
    drawn += found;
  }
  return *checked ? static_cast<double>(drawn) / *checked : 0;
}

CommandResult cli(const std::string& args) {
  return runCommand(std::string(TROCAR_BIN_DIR) + "/trocar " + args);
}

}  // namespace

// Every landmark live after a frame is, in the next, live again or reported lost or dropped
// with its reason; the inliers are the estimate's count and reproject onto their pixels; the
// keyframes' stereo matches join as new points.
TEST(DebugView, TheInspectionAccountsForEveryLandmarkAndAgreesWithTheEstimate) {
  const Inspected r = inspectSweep(3.0);
  ASSERT_GT(r.frames.size(), 150u);
  int merges = 0, judged = 0, refreshed = 0;
  std::vector<double> reproj;
  for (size_t k = 0; k < r.frames.size(); ++k) {
    const FrameInspection& in = r.frames[k];
    const OdometryEstimate& e = r.estimates[k];
    ASSERT_EQ(in.t_ns, e.t_ns);
    EXPECT_EQ(in.status, e.status);
    EXPECT_EQ(in.rejection, e.rejection);
    EXPECT_EQ(in.keyframe, e.keyframe);
    EXPECT_EQ(ids(in, false).size(), in.points.size()) << "a landmark twice in frame " << k;
    if (in.keyframe_t_ns != 0) {
      ++merges;
      EXPECT_GE(in.keyframe_matches, in.count(PointFate::kNew));
    }
    if (in.map_refreshed) ++refreshed;
    if (e.status == TrackingStatus::kTracking && in.refined) {
      ++judged;
      // The left eye's live points all supported the pose (those that joined this frame too).
      int left = 0;
      for (const auto& p : in.points) left += live(p.fate) && p.seen[0];
      EXPECT_EQ(left, e.tracked) << "frame " << k;
      for (const auto& p : in.points)
        EXPECT_FALSE(p.fate == PointFate::kTracked && p.seen[0]) << "frame " << k;
      for (const auto& p : in.points) {
        if (p.fate != PointFate::kInlier) continue;
        Eigen::Vector2d u;
        if (r.calib.rig.cam0.project(e.T_w_c.inverse() * p.p_w, &u, nullptr))
          reproj.push_back((u - p.u[0].cast<double>()).norm());
      }
    }
    if (k == 0) continue;
    const std::set<uint32_t> before = ids(r.frames[k - 1], true), now = ids(in, false);
    for (uint32_t id : before)
      EXPECT_TRUE(now.count(id) || in.map_refreshed)
          << "landmark " << id << " vanished, frame " << k;
  }
  std::sort(reproj.begin(), reproj.end());
  ASSERT_FALSE(reproj.empty());
  const double median = reproj[reproj.size() / 2];
  std::printf(
      "%d judged frames, %d keyframe merges, %d map refreshes; inliers reproject within "
      "%.3f px (median of %zu)\n",
      judged, merges, refreshed, median, reproj.size());
  EXPECT_GT(judged, 100);
  EXPECT_GE(merges, 3);
  EXPECT_LT(median, 1.0);
}

// Frame 100 shows the scene of frame 20: vision must say no, and the view must show why (the
// rejection in the status line, the points lost where they were, in grey).
TEST(DebugView, AFrameOfAnotherSceneIsRejectedAndTheViewShowsItsPointsLost) {
  const Tampered t = tamperedFrame([](Simulator& sim, StereoFrame* f) {
    StereoFrame other;
    sim.renderFrame(20, other);
    f->left = other.left, f->right = other.right;
  });
  ASSERT_NE(t.in, nullptr);
  const FrameInspection& in = *t.in;
  std::printf("another scene: %s (%s); lost %d, RANSAC outliers %d, refinement outliers %d\n",
              toString(in.status), toString(in.rejection), in.count(PointFate::kLost),
              in.count(PointFate::kRansacOutlier), in.count(PointFate::kRefineOutlier));
  EXPECT_NE(in.status, TrackingStatus::kTracking);
  EXPECT_NE(in.rejection, Rejection::kNone);
  EXPECT_GT(in.count(PointFate::kLost) + in.count(PointFate::kRansacOutlier) +
                in.count(PointFate::kRefineOutlier),
            100);
  int checked = 0;
  const double drawn = drawnInTheirColours(
      t.run, in, {PointFate::kLost, PointFate::kRansacOutlier, PointFate::kRefineOutlier},
      &checked);
  std::printf("%.0f %% of %d found in their colour\n", 100 * drawn, checked);
  EXPECT_GT(checked, 50);
  EXPECT_GE(drawn, 0.9);
}

// The right half of frame 100 moved by 8 px: its points track, consistently but wrong, and
// PnP-RANSAC throws them out while the left half carries the pose; the view shows them red.
TEST(DebugView, AHalfOfTheImageMovedIsThrownOutByRansacAndDrawnSo) {
  const Tampered t = tamperedFrame([](Simulator&, StereoFrame* f) {
    for (ImageU8* im : {&f->left, &f->right}) {
      ImageU8 moved;
      moved.allocate(im->width, im->height);
      for (int y = 0; y < im->height; ++y) {
        std::copy(im->row(y), im->row(y) + im->width, moved.row(y));
        for (int x = im->width / 2; x < im->width; ++x) moved.row(y)[x] = im->row(y)[x - 8];
      }
      *im = moved;
    }
  });
  ASSERT_NE(t.in, nullptr);
  const FrameInspection& in = *t.in;
  int right_half_thrown = 0, right_half = 0;
  for (const auto& p : in.points) {
    if (p.u[0].x() < 330 || !(p.seen[0] || p.fate == PointFate::kLost)) continue;
    ++right_half;
    right_half_thrown += !live(p.fate);
  }
  std::printf(
      "half moved: %s (%s); inliers %d, RANSAC outliers %d, refinement outliers %d, "
      "lost %d; right half: %d of %d thrown out\n",
      toString(in.status), toString(in.rejection), in.count(PointFate::kInlier),
      in.count(PointFate::kRansacOutlier), in.count(PointFate::kRefineOutlier),
      in.count(PointFate::kLost), right_half_thrown, right_half);
  EXPECT_GT(in.count(PointFate::kRansacOutlier), 30);
  EXPECT_GT(right_half, 30);
  EXPECT_GE(right_half_thrown, right_half * 8 / 10);
  int checked = 0;
  const double drawn = drawnInTheirColours(
      t.run, in, {PointFate::kRansacOutlier, PointFate::kRefineOutlier, PointFate::kInlier},
      &checked);
  std::printf("%.0f %% of %d found in their colour\n", 100 * drawn, checked);
  EXPECT_GE(drawn, 0.9);
}

// The commands: PNGs for the range asked, videos that OpenCV reads back with every frame, the
// estimate compared, and clear errors for what cannot be written.
TEST(DebugView, TheCommandsWriteFramesAndVideosAndRefuseWhatTheyCannot) {
  const fs::path d = test::TempDirs::make("debug_view");
  const std::string seq = (d / "seq").string();
  ASSERT_EQ(
      cli("simulate --scenario sweep --seconds 1 --resolution 320x180 --seed 4 --out " + seq).code,
      0);
  const std::string tum = (d / "v4.tum").string(), avi = (d / "v4.avi").string();
  const CommandResult rep =
      cli("replay " + seq + " --out " + tum + " --variant V4 --quiet" + " --debug-view " + avi);
  ASSERT_EQ(rep.code, 0) << rep.out;
  // The view watches and changes nothing: the same trajectory without it, byte for byte.
  const std::string plain = (d / "plain.tum").string();
  ASSERT_EQ(cli("replay " + seq + " --out " + plain + " --variant V4 --quiet").code, 0);
  std::ifstream a(tum), b(plain);
  EXPECT_EQ(std::string(std::istreambuf_iterator<char>(a), {}),
            std::string(std::istreambuf_iterator<char>(b), {}));
  cv::VideoCapture cap(avi, cv::CAP_OPENCV_MJPEG);
  ASSERT_TRUE(cap.isOpened());
  EXPECT_EQ(static_cast<int>(cap.get(cv::CAP_PROP_FRAME_COUNT)), 60);
  EXPECT_FALSE(fs::exists(d / "v4.partial.avi"));
  // .mp4 through OpenCV's FFmpeg backend (Debian's OpenCV has it).
  const std::string mp4 = (d / "v4.mp4").string();
  ASSERT_EQ(cli("replay " + seq + " --out " + (d / "again.tum").string() +
                " --variant V4 --quiet --debug-view " + mp4)
                .code,
            0);
  cv::VideoCapture cap4(mp4, cv::CAP_FFMPEG);
  ASSERT_TRUE(cap4.isOpened());
  int read = 0;
  for (cv::Mat m; cap4.read(m);) ++read;
  EXPECT_EQ(read, 60);

  const std::string png = (d / "png").string();
  const CommandResult view =
      cli("view " + seq + " --est " + tum + " --out " + png + " --from 0.5 --to 0.75 --width 800");
  ASSERT_EQ(view.code, 0) << view.out;
  EXPECT_EQ(view.out.find("warning"), std::string::npos) << view.out;
  int pngs = 0;
  for (const auto& f : fs::directory_iterator(png)) {
    const cv::Mat m = cv::imread(f.path().string());
    EXPECT_EQ(m.cols, 800);
    ++pngs;
  }
  EXPECT_EQ(pngs, 16);  // 0.50 .. 0.75 s at 60 Hz

  // Another variant's estimate: told, and drawn beside.
  const std::string v1 = (d / "v1.tum").string();
  ASSERT_EQ(cli("replay " + seq + " --out " + v1 + " --variant V1 --quiet").code, 0);
  const CommandResult other =
      cli("view " + seq + " --est " + v1 + " --out " + (d / "other").string() + " --to 0.1");
  EXPECT_EQ(other.code, 0) << other.out;
  EXPECT_NE(other.out.find("is not this replay's estimate"), std::string::npos) << other.out;

  // Refusals, each naming what is wrong and leaving the files alone.
  const CommandResult full = cli("view " + seq + " --est " + tum + " --out " + png);
  EXPECT_EQ(full.code, 2);
  EXPECT_NE(full.out.find(png + ": not empty"), std::string::npos) << full.out;
  EXPECT_EQ(std::distance(fs::directory_iterator(png), fs::directory_iterator()), 16);
  const std::string txt = (d / "notes.txt").string();
  std::ofstream(txt) << "keep me\n";
  const CommandResult file = cli("view " + seq + " --est " + tum + " --out " + txt);
  EXPECT_EQ(file.code, 2);
  EXPECT_NE(file.out.find("neither a directory nor an .mp4 or .avi"), std::string::npos);
  EXPECT_EQ(fs::file_size(txt), 8u);
  const CommandResult no_est = cli("view " + seq + " --est " + (d / "missing.tum").string() +
                                   " --out " + (d / "x.avi").string());
  EXPECT_EQ(no_est.code, 2);
  EXPECT_NE(no_est.out.find("missing.tum"), std::string::npos) << no_est.out;
  const CommandResult range =
      cli("view " + seq + " --est " + tum + " --out " + (d / "late.avi").string() + " --from 5");
  EXPECT_EQ(range.code, 2);
  EXPECT_NE(range.out.find("no frame in the range"), std::string::npos) << range.out;
  EXPECT_FALSE(fs::exists(d / "late.avi"));
}
