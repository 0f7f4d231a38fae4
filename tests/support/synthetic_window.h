#pragma once
// A window for the optimisation (core/optimization/window.h) with exact ground truth, shared by
// its tests and its benchmark: 10 keyframes 0.2 s apart pivoting about the trocar, the first
// fixed (an older anchor), 60 landmarks anchored in each of keyframes 0, 3 and 6 seen by both
// eyes wherever they project, two boards whose gyro bias the calibration does not know,
// gravity and field exact.
#include <cmath>
#include <random>
#include <vector>

#include "core/models/camera.h"
#include "core/models/trocar_constraint.h"
#include "core/optimization/window.h"

namespace trocar {
namespace testing_support {

constexpr double kDeg = M_PI / 180.0;

inline StereoRig testRig() {
  StereoRig rig;
  rig.cam0 = PinholeRadtan::fromHorizontalFov(1920, 1080, 75 * kDeg);
  rig.cam0.k1 = -0.12;
  rig.cam0.k2 = 0.03;
  rig.cam0.p1 = 1e-4;
  rig.cam0.finalize();
  rig.cam1 = rig.cam0;
  rig.T_c0_c1 = SE3d(SO3d::exp(Eigen::Vector3d(0.002, -0.01, 0.001)), Eigen::Vector3d(0.005, 0, 0));
  return rig;
}

struct SyntheticWindow {
  StereoRig rig = testRig();
  TrocarConstraint constraint = TrocarConstraint::zeroDegree(Eigen::Vector3d(0.0025, 0, 0));
  std::vector<SE3d> truth;
  std::vector<Eigen::Vector3d> x_true;
  std::vector<SO3d> R_c_i = {SO3d::exp(Eigen::Vector3d(0.1, 0.2, -0.3)),
                             SO3d::exp(Eigen::Vector3d(-1.2, 0.4, 0.2))};
  std::vector<Eigen::Vector3d> bias_true = {Eigen::Vector3d(0.3, -0.3, 0.2) * kDeg,
                                            Eigen::Vector3d(-0.2, 0.1, 0.25) * kDeg};
  Window w;

  explicit SyntheticWindow(double pixel_noise = 0.3, unsigned seed = 7) {
    std::mt19937 rng(seed);
    std::normal_distribution<double> px(0, pixel_noise);
    const int n = 10;
    for (int k = 0; k < n; ++k) {
      const double a = 0.02 * k;
      truth.push_back(constraint.pose(
          SO3d::exp(Eigen::Vector3d(2.6 + 0.5 * a, 0.2 - a, 0.1 + 0.7 * a)), 0.08 + 0.0005 * k));
      WindowKeyframe kf;
      kf.t_ns = int64_t(k) * 200'000'000;
      kf.T_c_w = truth[k];
      kf.fixed = k == 0;
      for (int b = 0; b < 2; ++b) {
        WindowImuMean m;
        m.board = b;
        m.has_gravity = m.has_field = true;
        m.g_c = truth[k].so3() * w.g_w;
        m.m_c = truth[k].so3() * w.m_w;
        kf.imu.push_back(m);
      }
      w.keyframes.push_back(kf);
    }
    addLandmarks(rng, px);
    addGyro();
    w.bias_prior = {Eigen::Vector3d::Zero(), Eigen::Vector3d::Zero()};
    w.bias_prior_sigma = {0.01, 0.01};
  }

  /// The odometry's errors: keyframes after the first off by 0.3° and 1 mm (σ), landmarks not
  /// anchored in the fixed keyframe by 0.3 mm.
  void perturb(unsigned seed = 3) {
    std::mt19937 rng(seed);
    std::normal_distribution<double> n(0, 1);
    auto noise = [&](double sd) -> Eigen::Vector3d {
      return Eigen::Vector3d(n(rng), n(rng), n(rng)) * sd;
    };
    for (size_t k = 1; k < w.keyframes.size(); ++k) {
      SE3d& T = w.keyframes[k].T_c_w;
      T = SE3d(SO3d::exp(noise(0.3 * kDeg)) * T.so3(), T.translation() + noise(0.001));
    }
    for (WindowLandmark& l : w.landmarks)
      if (l.anchor != 0) l.x_c += noise(0.0003);
  }

  void addLandmarks(std::mt19937& rng, std::normal_distribution<double>& px) {
    std::uniform_real_distribution<double> xy(-0.03, 0.03), z(0.05, 0.09);
    for (int anchor : {0, 3, 6}) {
      for (int i = 0; i < 60; ++i) {
        const Eigen::Vector3d x(xy(rng), xy(rng), z(rng));  // in the anchor's c0
        const Eigen::Vector3d p_w = truth[anchor].inverse() * x;
        const int id = static_cast<int>(w.landmarks.size());
        bool seen = false;
        for (int k = 0; k < static_cast<int>(truth.size()); ++k)
          for (int eye = 0; eye < 2; ++eye) {
            const SE3d T_e_c0 = eye ? rig.T_c0_c1.inverse() : SE3d();
            Eigen::Vector2d u;
            const PinholeRadtan& cam = eye ? rig.cam1 : rig.cam0;
            if (!cam.project(Eigen::Vector3d(T_e_c0 * (truth[k] * p_w)), &u) || !cam.inImage(u))
              continue;
            w.observations.push_back({k, id, eye, u + Eigen::Vector2d(px(rng), px(rng))});
            seen = true;
          }
        if (!seen) continue;
        w.landmarks.push_back({anchor, x});
        x_true.push_back(x);
      }
    }
  }

  // Rate constant in c0 over each interval, sampled at 200 Hz, plus the unknown bias.
  void addGyro() {
    for (int k = 0; k + 1 < static_cast<int>(truth.size()); ++k) {
      const double dt = 0.2;
      const Eigen::Vector3d w_c =
          ominus(truth[k].so3().inverse(), truth[k + 1].so3().inverse()) / dt;
      for (int b = 0; b < 2; ++b) {
        GyroPreintegration p(R_c_i[b], Eigen::Vector3d::Zero(), 1.2e-4);
        for (int s = 0; s < 40; ++s) p.add(R_c_i[b].inverse() * w_c + bias_true[b], dt / 40);
        w.gyro.push_back({k, b, p});
      }
    }
  }
};

}  // namespace testing_support
}  // namespace trocar
