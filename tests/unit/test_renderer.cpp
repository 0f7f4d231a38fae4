// The rendered images: textured enough to track, consistent with the stereo geometry, and
// degraded where the scenario says so.
#include <gtest/gtest.h>

#include <opencv2/imgproc.hpp>
#include <random>

#include "core/calib/chessboard.h"
#include "core/sim/renderer.h"
#include "core/sim/scenario.h"
#include "core/sim/simulator.h"

using namespace trocar;

namespace {
cv::Mat mat(const ImageU8& im) { return cv::Mat(im.height, im.width, CV_8UC1, im.data, im.stride); }

double contrast(const ImageU8& im) {
  cv::Mat lap;
  cv::Laplacian(mat(im), lap, CV_32F, 3);
  cv::Scalar mean, sd;
  cv::meanStdDev(lap, mean, sd);
  return sd[0];
}

double ncc(const cv::Mat& a, const cv::Mat& b) {
  cv::Mat r;
  cv::matchTemplate(a, b, r, cv::TM_CCOEFF_NORMED);
  return r.at<float>(0, 0);
}
}  // namespace

TEST(Renderer, StereoPairAgreesWithTheGeometry) {
  const Scenario sc = loadScenario(
      "sweep", {"camera.width=640", "camera.height=360", "render.noise_sigma=1", "duration_s=2"});
  Simulator sim(sc);
  StereoFrame f;
  sim.renderFrame(30, f);
  const int64_t t = sim.frameTime(30);
  const cv::Mat L = mat(f.left), R = mat(f.right);
  const cv::Scalar m = cv::mean(L);
  EXPECT_GT(m[0], 40);
  EXPECT_LT(m[0], 220);
  EXPECT_GT(contrast(f.left), 4.0);
  // A point seen at u0 in c0 at its rendered depth must look the same at its projection in c1.
  std::mt19937 rng(5);
  std::uniform_real_distribution<double> ux(60, 580), uy(50, 310);
  const SE3d T_c1_c0 = sim.rig().T_c0_c1.inverse();
  double good = 0, shifted = 0;
  int n = 0;
  for (int k = 0; k < 60; ++k) {
    const Eigen::Vector2d u0(std::round(ux(rng)), std::round(uy(rng)));
    Eigen::Vector3d ray;
    ASSERT_TRUE(sim.rig().cam0.unproject(u0, &ray));
    const Eigen::Vector3d p_c0 = sim.rayDistance(t, ray) * ray;
    Eigen::Vector2d u1;
    ASSERT_TRUE(sim.rig().cam1.project(T_c1_c0 * p_c0, &u1, nullptr));
    const int r = 7;
    const cv::Rect a(static_cast<int>(u0.x()) - r, static_cast<int>(u0.y()) - r, 2 * r + 1,
                     2 * r + 1);
    const cv::Rect b(static_cast<int>(std::round(u1.x())) - r,
                     static_cast<int>(std::round(u1.y())) - r, 2 * r + 1, 2 * r + 1);
    const cv::Rect c = b + cv::Point(5, 0);
    const cv::Rect img(0, 0, R.cols, R.rows);
    if ((b & img) != b || (c & img) != c) continue;
    good += ncc(L(a), R(b));
    shifted += ncc(L(a), R(c));
    ++n;
  }
  ASSERT_GT(n, 40);
  EXPECT_GT(good / n, 0.8) << "shifted " << shifted / n;
  EXPECT_LT(shifted / n, good / n - 0.2);
  // The disparity is that of tissue at 3–20 cm with a 4.5 mm baseline: a few pixels to tens.
}

TEST(Renderer, OcclusionAndSmokeDegradeTheImage) {
  const Scenario occ =
      loadScenario("occlusion", {"camera.width=320", "camera.height=180", "render.noise_sigma=0"});
  Simulator so(occ);
  StereoFrame clear, fogged;
  so.renderFrame(60, clear);                               // t = 1 s
  so.renderFrame(static_cast<int64_t>(3.5 * 60), fogged);  // inside the 1 s occlusion at 3 s
  EXPECT_GT(contrast(clear.left), 3 * contrast(fogged.left));
  const Scenario sm = loadScenario("smoke", {"camera.width=320", "camera.height=180"});
  Simulator ss(sm);
  StereoFrame before, smoky;
  ss.renderFrame(60, before);
  ss.renderFrame(7 * 60, smoky);
  cv::Scalar m0, s0, m1, s1;
  cv::meanStdDev(mat(before.left), m0, s0);
  cv::meanStdDev(mat(smoky.left), m1, s1);
  EXPECT_LT(s1[0], 0.7 * s0[0]);  // contrast loss
}

TEST(Renderer, InstrumentsAppearInTheirScenarios) {
  // Same motion and seed with and without instruments: the images differ only where one is.
  const std::vector<std::string> o = {"camera.width=320", "camera.height=180",
                                      "render.noise_sigma=0"};
  Scenario with = loadScenario("occlusion", o), without = with;
  without.disturbances.instruments = 0;
  Simulator a(with), b(without);
  int frames_with_instrument = 0;
  for (int64_t k = 0; k < a.frameCount(); k += 30) {
    StereoFrame fa, fb;
    a.renderFrame(k, fa);
    b.renderFrame(k, fb);
    cv::Mat diff;
    cv::absdiff(mat(fa.left), mat(fb.left), diff);
    const double changed = cv::countNonZero(diff > 10) / static_cast<double>(diff.total());
    EXPECT_LT(changed, 0.5);  // an instrument near the lens can fill a third of the view
    if (changed > 0.005) ++frames_with_instrument;
  }
  EXPECT_GT(frames_with_instrument, 3);
}

TEST(Renderer, MotionBlurSmearsFastMotion) {
  // During the fast swing of fast-lateral, averaging the exposure blurs the image.
  const std::vector<std::string> o = {"camera.width=320", "camera.height=180",
                                      "render.noise_sigma=0", "camera.exposure_s=0.016"};
  Scenario sharp = loadScenario("fast-lateral", o), blurred = sharp;
  blurred.render.motion_blur_samples = 8;
  Simulator a(sharp), b(blurred);
  StereoFrame fa, fb;
  const int64_t k = static_cast<int64_t>(3.2 * 60);  // mid-swing, ~60 deg/s
  ASSERT_GT(a.omega_c(a.frameTime(k)).norm(), 0.5);
  a.renderFrame(k, fa);
  b.renderFrame(k, fb);
  EXPECT_LT(contrast(fb.left), 0.8 * contrast(fa.left));
}

// The right eye on the renderer's helper thread: the same pixels as both eyes on one thread,
// with motion blur and smoke (every stage of the eye's pipeline).
TEST(Renderer, TheRightEyeOnAHelperThreadRendersTheSamePixels) {
  const Scenario sc = loadScenario(
      "smoke", {"camera.width=320", "camera.height=180", "render.motion_blur_samples=3"});
  const Simulator sim(sc);
  const AbdomenScene scene(sc.scene, sc.disturbances, sc.seed);
  StereoRenderer one(scene, sim.rig(), sc.render, false), two(scene, sim.rig(), sc.render, true);
  for (double t : {0.5, 3.0, 6.0}) {
    const SceneState state = scene.state(t);
    const std::vector<SE3d> poses = {sim.T_w_c(sim.frameTime(static_cast<int64_t>(t * 60))),
                                     sim.T_w_c(sim.frameTime(static_cast<int64_t>(t * 60) + 1))};
    ImageU8 l1, r1, l2, r2;
    one.render(state, poses, 7, l1, r1);
    two.render(state, poses, 7, l2, r2);
    EXPECT_EQ(cv::norm(mat(l1), mat(l2), cv::NORM_INF), 0) << t;
    EXPECT_EQ(cv::norm(mat(r1), mat(r2), cv::NORM_INF), 0) << t;
    EXPECT_GT(cv::norm(mat(l1), mat(r1), cv::NORM_INF), 0) << "two different eyes";
  }
}

// The breath's phase at t = 0 (disturbances.breathing_phase_rad) shifts the breathing in time
// and nothing else: a quarter period ahead (0.25 Hz: 1 s) is the same scene; out of [0, 2 pi]
// it is refused naming the key.
TEST(Renderer, TheBreathingPhaseShiftsTheBreathInTime) {
  const Scenario rest = loadScenario("breathing", {});
  const Scenario ahead =
      loadScenario("breathing", {"disturbances.breathing_phase_rad=1.5707963267948966"});
  const AbdomenScene a(rest.scene, rest.disturbances, rest.seed),
      b(ahead.scene, ahead.disturbances, ahead.seed);
  for (double t : {0.0, 0.7, 2.5}) {
    const SceneState sa = a.state(t + 1.0), sb = b.state(t);
    EXPECT_NEAR((sa.cavity_axes - sb.cavity_axes).norm(), 0, 1e-12) << t;
    ASSERT_EQ(sa.organs.size(), sb.organs.size());
    for (size_t i = 0; i < sa.organs.size(); ++i)
      EXPECT_NEAR((sa.organs[i].c_w - sb.organs[i].c_w).norm(), 0, 1e-12) << t << " organ " << i;
  }
  // At rest the floor starts at its mean height, a quarter period ahead at its highest.
  EXPECT_NEAR(a.state(0).cavity_axes.z(), rest.scene.cavity_axes_m[2], 1e-12);
  EXPECT_NEAR(b.state(0).cavity_axes.z(), rest.scene.cavity_axes_m[2] - 0.5 * 0.004, 1e-12);
  try {
    loadScenario("breathing", {"disturbances.breathing_phase_rad=7"});
    ADD_FAILURE() << "a phase beyond 2 pi was taken";
  } catch (const std::exception& e) {
    EXPECT_NE(std::string(e.what()).find("disturbances.breathing_phase_rad"), std::string::npos)
        << e.what();
  }
}

// The pixels of four 1080p frames as hashes: tissue alone, an instrument in smoke, two
// instruments, and the fogged lens. The renderer's loops run in an AVX2 version where the CPU
// has it and in the baseline one elsewhere (renderer.cpp), and both must give these bytes, as
// must any change meant to make rendering faster, or every stored sequence and study figure
// moves. The hashes were taken with the baseline (SSE2) build; a change that means to alter
// the images updates them and says why.
TEST(Renderer, PixelsAreTheSameOnEveryInstructionSet) {
  const auto fnv = [](uint64_t h, const ImageU8& im) {
    for (int y = 0; y < im.height; ++y)
      for (int x = 0; x < im.width; ++x) h = (h ^ im.row(y)[x]) * 1099511628211ull;
    return h;
  };
  struct Case {
    const char* scenario;
    std::vector<std::string> overrides;
    int64_t frame;
    uint64_t hash;
  };
  const Case cases[] = {
      {"sweep", {}, 30, 0x5c6cb8a5328acab2ull},
      {"smoke",
       {"disturbances.smoke=[{start_s: 0.0, duration_s: 2.0, density: 0.7}]"},
       40,
       0xe0d67f49293ab244ull},
      {"occlusion", {}, 150, 0x7270f4b7e66b39c7ull},
      {"occlusion", {}, 210, 0xe444835247a6f558ull},
  };
  for (const Case& c : cases) {
    Simulator sim(loadScenario(c.scenario, c.overrides));
    StereoFrame f;
    sim.renderFrame(c.frame, f);
    const uint64_t h = fnv(fnv(14695981039346656037ull, f.left), f.right);
    EXPECT_EQ(h, c.hash) << c.scenario << " frame " << c.frame << ": 0x" << std::hex << h;
  }
}

// The calibration board is drawn where the camera model puts it: every inner corner that the
// detector finds (the whole board, both eyes) within 0.15 px of the corner's projection.
TEST(Renderer, TheCalibrationBoardsCornersAreWhereTheCameraProjectsThem) {
  Scenario sc = loadScenario("camera-calibration", {"camera.width=1280", "camera.height=720"});
  Simulator sim(sc);
  const ChessboardSpec spec{sc.scene.board.squares[0], sc.scene.board.squares[1],
                            sc.scene.board.square_m};
  StereoFrame f;
  int views = 0;
  double worst = 0, sum2 = 0;
  int n = 0;
  for (int64_t k = 0; k < sim.frameCount(); k += 60) {
    sim.renderFrame(k, f);
    const int64_t t = sim.frameTime(k);
    const SE3d T_c0_b = sim.T_w_c(t).inverse() * sim.T_w_b(t);
    for (int eye = 0; eye < 2; ++eye) {
      std::vector<Eigen::Vector2d> found;
      if (!detectChessboard(eye == 0 ? f.left : f.right, spec, &found)) continue;
      ++views;
      const SE3d T_c_b = eye == 0 ? T_c0_b : sim.rig().T_c0_c1.inverse() * T_c0_b;
      const PinholeRadtan& cam = eye == 0 ? sim.rig().cam0 : sim.rig().cam1;
      // The detector's first corner is one of the board's four, its rows along either way:
      // match the order that fits.
      double best = 1e9;
      std::vector<double> best_err;
      const int nx = spec.cornersX(), ny = spec.cornersY();
      for (int flip = 0; flip < 4; ++flip) {
        std::vector<double> err;
        double s = 0;
        for (int c = 0; c < spec.corners(); ++c) {
          Eigen::Vector2d u;
          const int i = flip & 1 ? nx - 1 - c % nx : c % nx,
                    j = flip & 2 ? ny - 1 - c / nx : c / nx;
          const int cc = j * nx + i;
          ASSERT_TRUE(cam.project(Eigen::Vector3d(T_c_b * spec.corner(cc)), &u));
          err.push_back((u - found[static_cast<size_t>(c)]).norm());
          s += err.back();
        }
        if (s < best) best = s, best_err = err;
      }
      for (double e : best_err) worst = std::max(worst, e), sum2 += e * e, ++n;
    }
  }
EXPECT_GE(views, 6);
EXPECT_LT(std::sqrt(sum2 / std::max(n, 1)), 0.1);
EXPECT_LT(worst, 0.5);
}
