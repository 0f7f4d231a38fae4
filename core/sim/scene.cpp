#include "core/sim/scene.h"

#include <algorithm>
#include <cmath>
#include <opencv2/imgproc.hpp>
#include <random>

namespace trocar {

namespace {

/// Direction of texel (face, u, v), u, v in [-1, 1]; the inverse of the renderer's lookup.
Eigen::Vector3d faceDirection(int face, double u, double v) {
  switch (face) {
    case 0: return Eigen::Vector3d(1, v, u);
    case 1: return Eigen::Vector3d(-1, v, u);
    case 2: return Eigen::Vector3d(u, 1, v);
    case 3: return Eigen::Vector3d(u, -1, v);
    case 4: return Eigen::Vector3d(u, v, 1);
    default: return Eigen::Vector3d(u, v, -1);
  }
}

/// Tileable noise of `cells` blobs across an n×n image (blurred with wrap-around).
cv::Mat tileableNoise(int n, double blur_px, std::mt19937_64& rng) {
  cv::Mat noise(n, n, CV_32F);
  std::normal_distribution<float> g(0.f, 1.f);
  for (int y = 0; y < n; ++y)
    for (int x = 0; x < n; ++x) noise.at<float>(y, x) = g(rng);
  cv::Mat big;
  cv::repeat(noise, 3, 3, big);
  cv::GaussianBlur(big, big, cv::Size(0, 0), blur_px);
  cv::Mat out = big(cv::Rect(n, n, n, n)).clone();
  cv::normalize(out, out, -1.0, 1.0, cv::NORM_MINMAX);
  return out;
}

/// Smooth noise upsampled from a coarse grid (octave of value noise).
cv::Mat octave(int n, int cells, std::mt19937_64& rng) {
  cv::Mat coarse(cells + 3, cells + 3, CV_32F);
  std::uniform_real_distribution<float> u(-1.f, 1.f);
  for (int y = 0; y < coarse.rows; ++y)
    for (int x = 0; x < coarse.cols; ++x) coarse.at<float>(y, x) = u(rng);
  cv::Mat up;
  const int big = n * (cells + 3) / cells;
  cv::resize(coarse, up, cv::Size(big, big), 0, 0, cv::INTER_CUBIC);
  const int off = (big - n) / 2;
  return up(cv::Rect(off, off, n, n)).clone();
}

/// Draws a branching vessel tree into `mask` (1 = vessel core).
void drawVessels(cv::Mat& mask, int trees, std::mt19937_64& rng) {
  const int n = mask.cols;
  std::uniform_real_distribution<double> u01(0.0, 1.0);
  std::normal_distribution<double> turn(0.0, 0.12);
  struct Branch {
    cv::Point2d p;
    double heading, width;
    int steps;
  };
  for (int k = 0; k < trees; ++k) {
    std::vector<Branch> stack{{{u01(rng) * n, u01(rng) * n}, u01(rng) * 2 * M_PI,
                               (0.5 + 1.4 * u01(rng)) * n / 512.0, 60 + static_cast<int>(u01(rng) * 120)}};
    int budget = 600;
    while (!stack.empty() && budget-- > 0) {
      Branch b = stack.back();
      stack.pop_back();
      for (int s = 0; s < b.steps; ++s) {
        b.heading += turn(rng);
        const double step = 3.0 * n / 512.0;
        const cv::Point2d q = b.p + cv::Point2d(std::cos(b.heading), std::sin(b.heading)) * step;
        cv::line(mask, cv::Point(cvRound(b.p.x * 16), cvRound(b.p.y * 16)),
                 cv::Point(cvRound(q.x * 16), cvRound(q.y * 16)), cv::Scalar(1.0),
                 std::max(1, cvRound(b.width)), cv::LINE_AA, 4);
        b.p = q;
        if (q.x < -n * 0.1 || q.y < -n * 0.1 || q.x > n * 1.1 || q.y > n * 1.1) break;
        if (u01(rng) < 0.035 && b.width > 0.8) {
          stack.push_back({b.p, b.heading + (u01(rng) < 0.5 ? 0.7 : -0.7), b.width * 0.7,
                           static_cast<int>(b.steps * 0.6)});
          b.width *= 0.85;
        }
      }
    }
  }
}

CubeTexture makeTissue(int n, double hue, std::mt19937_64& rng) {
  CubeTexture tex;
  tex.n = n;
  tex.texels.resize(static_cast<size_t>(6) * n * n);
  // Large-scale mottling as a smooth function of the 3-D direction: continuous across faces.
  std::uniform_real_distribution<double> u(-1.0, 1.0);
  Eigen::Vector3d k[6];
  double ph[6];
  for (int i = 0; i < 6; ++i) {
    k[i] = Eigen::Vector3d(u(rng), u(rng), u(rng)).normalized() * (2.0 + 3.0 * (u(rng) + 1));
    ph[i] = u(rng) * M_PI;
  }
  // The mottling is smooth: evaluate it on a coarse grid per face and upsample.
  const int coarse = std::max(8, n / 16);
  for (int f = 0; f < 6; ++f) {
    cv::Mat large_c(coarse, coarse, CV_32F);
    for (int y = 0; y < coarse; ++y) {
      for (int x = 0; x < coarse; ++x) {
        const double uu = (x + 0.5) / coarse * 2 - 1, vv = (y + 0.5) / coarse * 2 - 1;
        const Eigen::Vector3d d = faceDirection(f, uu, vv).normalized();
        double large = 0;
        for (int i = 0; i < 6; ++i) large += std::sin(k[i].dot(d) + ph[i]);
        large_c.at<float>(y, x) = static_cast<float>(large);
      }
    }
    cv::Mat large;
    cv::resize(large_c, large, cv::Size(n, n), 0, 0, cv::INTER_LINEAR);
    cv::Mat mid = octave(n, 24, rng) * 0.6f + octave(n, 96, rng) * 0.4f;
    cv::Mat fine = octave(n, n / 6, rng);
    cv::Mat vessels = cv::Mat::zeros(n, n, CV_32F);
    drawVessels(vessels, 4, rng);
    cv::Mat halo;
    cv::GaussianBlur(vessels, halo, cv::Size(0, 0), 2.5 * n / 512.0);
    std::uniform_real_distribution<double> depth(0.25, 0.5);
    const double vessel_dark = depth(rng);
    uint8_t* out = tex.texels.data() + static_cast<size_t>(f) * n * n;
    for (int y = 0; y < n; ++y) {
      for (int x = 0; x < n; ++x) {
        double a = hue + 0.06 * large.at<float>(y, x) + 0.14 * mid.at<float>(y, x) +
                   0.10 * fine.at<float>(y, x);
        a *= 1.0 - vessel_dark * std::min(1.0f, vessels.at<float>(y, x)) - 0.12 * halo.at<float>(y, x);
        out[y * n + x] = static_cast<uint8_t>(std::clamp(a, 0.03, 1.0) * 255.0 + 0.5);
      }
    }
  }
  return tex;
}

std::vector<uint8_t> toBytes(const cv::Mat& m, double mean, double amp) {
  std::vector<uint8_t> out(m.total());
  for (int y = 0; y < m.rows; ++y)
    for (int x = 0; x < m.cols; ++x)
      out[y * m.cols + x] =
          static_cast<uint8_t>(std::clamp(mean + amp * m.at<float>(y, x), 0.0, 1.0) * 255.0 + 0.5);
  return out;
}

}  // namespace

AbdomenScene::AbdomenScene(const SceneOptions& scene, const DisturbanceOptions& dist, uint64_t seed)
    : opt_(scene), dist_(dist), board_(scene.board, seed) {
  std::mt19937_64 rng(seed * 0xD1B54A32D192ED03ull + 5);
  std::uniform_real_distribution<double> u01(0.0, 1.0);
  const double A = scene.cavity_axes_m[0], B = scene.cavity_axes_m[1], H = scene.cavity_axes_m[2];
  textures_.push_back(makeTissue(scene.texture_size, 0.62, rng));
  // Organs: mostly embedded in the floor, so their tops stay well below the scope.
  for (int i = 0; i < scene.organs; ++i) {
    Sphere s;
    s.r = 0.025 + 0.025 * u01(rng);
    const double ang = 2 * M_PI * (i + 0.3 * u01(rng)) / std::max(1, scene.organs);
    const double rad = 0.25 + 0.4 * u01(rng);
    s.c_w = Eigen::Vector3d(A * rad * std::cos(ang), B * rad * std::sin(ang), -2 * H + 0.15 * s.r);
    s.texture = static_cast<int>(textures_.size());
    s.breathing_phase = u01(rng) * 0.8;
    organs_.push_back(s);
    textures_.push_back(makeTissue(std::max(64, scene.texture_size / 2), 0.5 + 0.25 * u01(rng), rng));
  }
  detail_n_ = 512;
  detail_ = toBytes(tileableNoise(detail_n_, 1.2, rng), 0.5, 0.5);
  smoke_n_ = 256;
  smoke_ = toBytes(tileableNoise(smoke_n_, 18.0, rng), 0.5, 0.5);
  // Ports of other instruments on the abdominal wall, around the camera's trocar.
  for (int i = 0; i < dist.instruments; ++i) {
    const double ang = M_PI * 0.5 + M_PI * i + 0.4 * u01(rng);
    const Eigen::Vector3d p(0.7 * A * std::cos(ang), 0.7 * B * std::sin(ang), 0.0);
    // On the ellipsoid surface below that (x, y): z = -H + H sqrt(1 - x²/A² - y²/B²).
    const double q = 1 - p.x() * p.x() / (A * A) - p.y() * p.y() / (B * B);
    ports_.emplace_back(p.x(), p.y(), -H + H * std::sqrt(std::max(0.0, q)));
    port_phase_.push_back(u01(rng) * 2 * M_PI);
  }
}

SceneState AbdomenScene::state(double t) const {
  SceneState s;
  s.t_s = t;
  if (board_.present()) s.board = true, s.T_w_b = board_.T_w_b(t);
  const double H = opt_.cavity_axes_m[2];
  const double w = 2 * M_PI * dist_.breathing_freq_hz;
  const double phase = w * t + dist_.breathing_phase_rad;
  const double breath = dist_.breathing_amplitude_m * std::sin(phase);
  // Breathing lifts the floor; the top (the trocar) stays put.
  s.cavity_axes = Eigen::Vector3d(opt_.cavity_axes_m[0], opt_.cavity_axes_m[1], H - 0.5 * breath);
  s.cavity_c_w = Eigen::Vector3d(0, 0, -s.cavity_axes.z());
  s.organs = organs_;
  for (Sphere& o : s.organs) {
    o.c_w.z() += dist_.breathing_amplitude_m * std::sin(phase - o.breathing_phase);
  }
  // Instruments sweep their tips through the region below the camera.
  for (size_t i = 0; i < ports_.size(); ++i) {
    const double ph = port_phase_[i], sp = dist_.instrument_speed;
    const Eigen::Vector3d target(0.06 * std::sin(0.9 * sp * t + ph) + 0.03,
                                 0.07 * std::sin(0.6 * sp * t + 2 * ph), -1.6 * H);
    Instrument ins;
    ins.entry_w = ports_[i];
    ins.axis_w = (target - ports_[i]).normalized();
    ins.length = (target - ports_[i]).norm() * (0.75 + 0.15 * std::sin(0.5 * sp * t + ph));
    s.instruments.push_back(ins);
  }
  auto ramp = [](double t, const Interval& iv) {
    const double e = 0.05;  // seconds to fade in / out
    if (t < iv.start_s || t > iv.start_s + iv.duration_s) return 0.0;
    const double a = std::min(t - iv.start_s, iv.start_s + iv.duration_s - t);
    return std::min(1.0, a / e);
  };
  for (const Interval& iv : dist_.occlusions) s.fog = std::max(s.fog, ramp(t, iv));
  for (const Interval& iv : dist_.smoke) s.smoke = std::max(s.smoke, iv.density * ramp(t, iv));
  return s;
}

}  // namespace trocar
