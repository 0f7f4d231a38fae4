#include "core/sim/simulator.h"

#include <cmath>
#include <limits>
#include <random>

#include "core/sim/renderer.h"
#include "core/sim/scene.h"
#include "core/sim/trajectory.h"

namespace trocar {

namespace {
constexpr double kDeg = M_PI / 180.0;

int64_t toNs(double s) { return static_cast<int64_t>(std::llround(s * 1e9)); }

Eigen::Vector3d vec(const std::array<double, 3>& a) { return Eigen::Vector3d(a[0], a[1], a[2]); }

SO3d rpy(const std::array<double, 3>& deg) {
  return SO3d::exp(Eigen::Vector3d::UnitZ() * deg[2] * kDeg) *
         SO3d::exp(Eigen::Vector3d::UnitY() * deg[1] * kDeg) *
         SO3d::exp(Eigen::Vector3d::UnitX() * deg[0] * kDeg);
}

/// Counter-based normal deviates so IR noise is independent of consumption order.
Eigen::Vector3d gaussAt(uint64_t seed, int64_t j, int which) {
  std::mt19937_64 rng(seed ^ (static_cast<uint64_t>(j) * 0x9E3779B97F4A7C15ull) ^
                      (static_cast<uint64_t>(which) << 56));
  std::normal_distribution<double> n(0.0, 1.0);
  const double a = n(rng), b = n(rng), c = n(rng);
  return Eigen::Vector3d(a, b, c);
}
}  // namespace

int64_t Simulator::Stream::trueTime(const Simulator& s, int64_t j) const {
  return s.sc_.start_time_ns + static_cast<int64_t>(std::llround(j * 1e9 / rate_hz));
}

Simulator::Simulator(const Scenario& sc) : sc_(sc) {
  const CameraOptions& c = sc.camera;
  // Stereo rig: c1 to the right of c0 by the baseline, with a small misalignment.
  rig_.cam0 = PinholeRadtan::fromHorizontalFov(c.width, c.height, c.hfov_deg * kDeg);
  rig_.cam0.k1 = c.distortion[0], rig_.cam0.k2 = c.distortion[1];
  rig_.cam0.p1 = c.distortion[2], rig_.cam0.p2 = c.distortion[3], rig_.cam0.k3 = c.distortion[4];
  rig_.cam0.finalize();
  rig_.cam1 = rig_.cam0;
  rig_.cam1.cx += 0.8, rig_.cam1.cy -= 0.6, rig_.cam1.fx *= 1.001;
  rig_.T_c0_c1 = SE3d(SO3d::exp(Eigen::Vector3d(0.0006, c.right_yaw_deg * kDeg, -0.0004)),
                      Eigen::Vector3d(c.baseline_m, 0.00003, -0.00002));

  constraint_ = TrocarConstraint::fromName(sc.scope.type, vec(sc.scope.shaft_offset_m));
  field_ = MagneticField::earth(sc.scene.field_ut, sc.scene.inclination_deg * kDeg);
  field_.dipole_moment_w = vec(sc.scene.dipole_moment);
  field_.dipole_p_w = vec(sc.scene.dipole_position_m);

  const SO3d R_c_s = constraint_.R_s_c().inverse();
  for (size_t b = 0; b < sc.imu.boards.size(); ++b) {
    const ImuBoardOptions& o = sc.imu.boards[b];
    SimImu imu;
    const Eigen::Vector3d p_c = constraint_.o_c() + o.position_m[2] * constraint_.d_c() +
                                R_c_s * Eigen::Vector3d(o.position_m[0], o.position_m[1], 0.0);
    imu.T_c_i = SE3d(R_c_s * rpy(o.rpy_deg), p_c);
    imu.time_offset_ns = toNs(o.time_offset_s);
    imu.intrinsics.b_g = vec(o.gyro_bias_dps) * kDeg;
    imu.intrinsics.b_a = vec(o.accel_bias);
    imu.intrinsics.b_m = vec(o.mag_bias_ut);
    imu.intrinsics.d_a = o.accel_scale;
    imu.intrinsics.d_m = o.mag_scale;
    imu.noise = ImuNoise{o.gyro_noise_density, o.gyro_random_walk, o.accel_noise_density,
                         o.accel_random_walk, o.mag_noise_ut};
    imus_.push_back(imu);
    samplers_.emplace_back(imu.intrinsics, imu.noise, sc.imu.rate_hz, sc.duration_s + 1.0,
                           sc.seed * 1000 + 101 * (b + 1));
  }
  ir_offset_ns_ = toNs(sc.ir.time_offset_s);
  T_c_m_ = SE3d(rpy(sc.ir.marker_rpy_deg), vec(sc.ir.marker_position_m));
  ir_rng_state_ = sc.seed * 7919 + 3;

  traj_ = std::make_unique<ScopeTrajectory>(sc.motion, constraint_, sc.seed);
  scene_ = std::make_unique<AbdomenScene>(sc.scene, sc.disturbances, sc.seed);
  renderer_ = std::make_unique<StereoRenderer>(*scene_, rig_, sc.render);

  n_frames_ = static_cast<int64_t>(std::floor(sc.duration_s * c.rate_hz + 1e-9));
  const auto count = [&](double rate) {
    return static_cast<int64_t>(std::floor(sc.duration_s * rate + 1e-9));
  };
  streams_.push_back({SimEvent::Kind::kFrame, 0, c.rate_hz, 0, n_frames_});
  for (size_t b = 0; b < imus_.size(); ++b) {
    const int bi = static_cast<int>(b);
    streams_.push_back({SimEvent::Kind::kImu, bi, sc.imu.rate_hz, imus_[b].time_offset_ns,
                        count(sc.imu.rate_hz)});
    streams_.push_back({SimEvent::Kind::kMag, bi, sc.imu.mag_rate_hz, imus_[b].time_offset_ns,
                        count(sc.imu.mag_rate_hz)});
  }
  streams_.push_back({SimEvent::Kind::kIr, 0, sc.ir.rate_hz, ir_offset_ns_, count(sc.ir.rate_hz)});
}

Simulator::~Simulator() = default;

int64_t Simulator::frameTime(int64_t k) const { return streams_[0].trueTime(*this, k); }

SE3d Simulator::T_w_c(int64_t t) const { return traj_->T_w_c(seconds(t)); }

Eigen::Vector3d Simulator::velocity_w_i(int b, int64_t t) const {
  return traj_->velocity_w(seconds(t), imus_[b].T_c_i.translation());
}

ImuIntrinsics Simulator::imuIntrinsicsAt(int b, int64_t t) const {
  return samplers_[b].intrinsicsAt(seconds(t));
}

Eigen::Vector3d Simulator::omega_c(int64_t t) const { return traj_->omega_c(seconds(t)); }

double Simulator::rayDistance(int64_t t, const Eigen::Vector3d& ray_c0) const {
  return renderer_->rayDistance(scene_->state(seconds(t)), T_w_c(t), ray_c0);
}

SE3d Simulator::T_w_b(int64_t t_true_ns) const {
  return scene_->board().present() ? scene_->board().T_w_b(seconds(t_true_ns)) : SE3d();
}

bool Simulator::next(SimEvent& e) {
  Stream* best = nullptr;
  int64_t best_stamp = std::numeric_limits<int64_t>::max();
  for (Stream& s : streams_) {
    if (s.next >= s.count) continue;
    const int64_t stamp = s.trueTime(*this, s.next) + s.offset_ns;
    if (stamp < best_stamp) best_stamp = stamp, best = &s;
  }
  if (!best) return false;
  const int64_t j = best->next++;
  const int64_t t_true = best->trueTime(*this, j);
  const double t = seconds(t_true);
  e.kind = best->kind;
  e.t_ns = best_stamp;
  e.index = j;
  switch (best->kind) {
    case SimEvent::Kind::kFrame:
      break;
    case SimEvent::Kind::kImu: {
      const SimImu& imu = imus_[best->board];
      const SE3d T_w_i = traj_->T_w_c(t) * imu.T_c_i;
      const Eigen::Vector3d omega_i = imu.T_c_i.so3().inverse() * traj_->omega_c(t);
      const Eigen::Vector3d a_w = traj_->accel_w(t, imu.T_c_i.translation());
      const Eigen::Vector3d f_i = T_w_i.so3().inverse() * (a_w - gravityWorld());
      e.imu = samplers_[best->board].sample(t, best_stamp, best->board, omega_i, f_i);
      break;
    }
    case SimEvent::Kind::kMag: {
      const SimImu& imu = imus_[best->board];
      const SE3d T_w_i = traj_->T_w_c(t) * imu.T_c_i;
      const Eigen::Vector3d m_i = T_w_i.so3().inverse() * field_.at(T_w_i.translation());
      e.mag = samplers_[best->board].sampleMag(best_stamp, best->board, m_i);
      break;
    }
    case SimEvent::Kind::kIr: {
      const SE3d T = traj_->T_w_c(t) * T_c_m_;  // the marker's pose, as a tracker reports it
      const Eigen::Vector3d dth = sc_.ir.noise_rad * gaussAt(ir_rng_state_, j, 0);
      const Eigen::Vector3d dp = sc_.ir.noise_m * gaussAt(ir_rng_state_, j, 1);
      e.ir.t_ns = best_stamp;
      e.ir.T_w_c = SE3d(T.so3() * SO3d::exp(dth), T.translation() + dp);
      break;
    }
  }
  return true;
}

void Simulator::renderFrame(int64_t k, StereoFrame& out) {
  const int64_t t_ns = frameTime(k);
  const double t = seconds(t_ns);
  const SceneState state = scene_->state(t);
  std::vector<SE3d> poses;
  const int n = sc_.render.motion_blur_samples;
  for (int i = 0; i < n; ++i) {
    // Exposure centred on the stamp.
    const double dt = n == 1 ? 0.0 : sc_.camera.exposure_s * ((i + 0.5) / n - 0.5);
    poses.push_back(traj_->T_w_c(t + dt));
  }
  out.t_ns = t_ns;
  out.sequence = k;
  renderer_->render(state, poses, sc_.seed * 1'000'003ull + static_cast<uint64_t>(k), out.left,
                    out.right);
}

}  // namespace trocar
