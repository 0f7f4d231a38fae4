// calibrate time's estimator on motions with a known offset: a board's gyro at 220 Hz and an IR
// tracker at 20 Hz, both stamped late, against a camera at 60 Hz, each in its own frame.
#include <gtest/gtest.h>
#include <sys/wait.h>

#include <algorithm>
#include <cmath>
#include <cstdlib>
#include <filesystem>
#include <functional>
#include <random>
#include <string>
#include <vector>

#include "core/calib/hand_eye.h"
#include "core/calib/rotation_track.h"
#include "core/calib/shaft_axis.h"
#include "core/calib/time_offset.h"
#include "core/io/calibration.h"
#include "core/models/trocar_constraint.h"
#include "core/util/error.h"

namespace trocar {
namespace {

constexpr int64_t kMs = 1'000'000;
constexpr double kPi = 3.14159265358979323846;

// A scope turned by hand: body rates made of a few incommensurate sines (rad/s).
Eigen::Vector3d handRate(double t) {
  return {0.35 * std::sin(2 * kPi * 0.31 * t) + 0.12 * std::sin(2 * kPi * 1.7 * t + 1),
          0.25 * std::sin(2 * kPi * 0.23 * t + 2) + 0.08 * std::sin(2 * kPi * 2.3 * t),
          0.30 * std::sin(2 * kPi * 0.41 * t + 4) + 0.10 * std::sin(2 * kPi * 1.1 * t + 3)};
}

// The body's attitude on a 0.1 ms grid over [0, seconds], integrated from `rate`.
struct Motion {
  template <typename Rate>
  Motion(double seconds, Rate rate) {
    const int n = static_cast<int>(seconds / kDt);
    R.resize(n + 1);
    for (int k = 0; k < n; ++k) R[k + 1] = R[k] * SO3d::exp(rate((k + 0.5) * kDt) * kDt);
    w = [rate](double t) { return rate(t); };
  }
  SO3d at(double t) const {
    const double x = t / kDt;
    const int k = std::clamp(static_cast<int>(x), 0, static_cast<int>(R.size()) - 2);
    return R[k] * SO3d::exp(w((k + 0.5) * kDt) * ((x - k) * kDt));
  }
  static constexpr double kDt = 1e-4;
  std::vector<SO3d> R;
  std::function<Eigen::Vector3d(double)> w;
};

// A camera at 60 Hz on true time, attitudes in a world of its own, with `noise` rad per axis.
RotationTrack camera(const Motion& m, double seconds, double noise, uint64_t seed) {
  std::mt19937_64 rng(seed);
  std::normal_distribution<double> n(0, noise);
  const SO3d R_v_w = SO3d::exp({0.3, -1.2, 0.7});
  std::vector<int64_t> t;
  std::vector<SO3d> R;
  for (int64_t k = 0; k * 1e9 / 60 < seconds * 1e9; ++k) {
    t.push_back(k * 1'000'000'000 / 60);
    R.push_back(R_v_w * m.at(static_cast<double>(t.back()) * 1e-9) *
                SO3d::exp({n(rng), n(rng), n(rng)}));
  }
  return RotationTrack::fromAttitudes(t, R, 40 * kMs);
}

// A board's gyro in its frame i (R_i_c), stamped `offset` late, white noise per sample.
RotationTrack gyro(const Motion& m, double seconds, int64_t offset, double noise, uint64_t seed) {
  std::mt19937_64 rng(seed);
  std::normal_distribution<double> n(0, noise);
  const SO3d R_i_c = SO3d::exp({2.0, 0.4, -0.9});
  std::vector<int64_t> t;
  std::vector<Eigen::Vector3d> w;
  for (int64_t k = 0; k * 1e9 / 220 < seconds * 1e9; ++k) {
    const int64_t t_true = k * 1'000'000'000 / 220;
    t.push_back(t_true + offset);
    w.push_back(R_i_c * m.w(static_cast<double>(t_true) * 1e-9) +
                Eigen::Vector3d(n(rng), n(rng), n(rng)));
  }
  return RotationTrack::fromRates(t, w, 20 * kMs);
}

// An IR tracker's marker (R_m_c apart from the camera) at 20 Hz, stamped `offset` late.
RotationTrack tracker(const Motion& m, double seconds, int64_t offset) {
  const SO3d R_c_m = SO3d::exp({-0.5, 0.1, 1.4});
  std::vector<int64_t> t;
  std::vector<SO3d> R;
  for (int64_t k = 0; k * 50 * kMs < static_cast<int64_t>(seconds * 1e9); ++k) {
    t.push_back(k * 50 * kMs + offset);
    R.push_back(m.at(k * 0.05) * R_c_m);
  }
  return RotationTrack::fromAttitudes(t, R, 150 * kMs);
}

std::string errorOf(const RotationTrack& a, const RotationTrack& b, const TimeOffsetOptions& o) {
  try {
    estimateTimeOffset(a, b, o);
  } catch (const InputError& e) {
    return e.what();
  }
  return "";
}

}  // namespace

// Relative rotations of a track do not depend on where it started or how it was sampled.
TEST(RotationTrack, IntegratedRatesAndAttitudesAgreeAndHolesAreNotCrossed) {
  const Motion m(4.0, handRate);
  const RotationTrack g = gyro(m, 4.0, 0, 0, 1), c = camera(m, 4.0, 0, 1);
  for (int frame : {12, 63, 150}) {
    const int64_t ta = frame * 1'000'000'000LL / 60, tb = (frame + 2) * 1'000'000'000LL / 60;
    const double truth = (m.at(ta * 1e-9).inverse() * m.at(tb * 1e-9)).log().norm();
    // At its stamps the camera's attitudes are exact; the 220 Hz rates integrate to the same
    // angle, to a few microradians.
    EXPECT_NEAR(c.angle(ta, tb), truth, 1e-9) << frame;
    EXPECT_NEAR(g.angle(ta, tb), truth, 5e-6) << frame;
  }
  std::vector<int64_t> t = {0, 10 * kMs, 20 * kMs, 200 * kMs, 210 * kMs};
  std::vector<SO3d> R(t.size());
  const RotationTrack holed = RotationTrack::fromAttitudes(t, R, 50 * kMs);
  EXPECT_TRUE(holed.covers(0, 20 * kMs));
  EXPECT_TRUE(holed.covers(200 * kMs, 210 * kMs));
  EXPECT_FALSE(holed.covers(15 * kMs, 205 * kMs));
  EXPECT_FALSE(holed.covers(-1, 5 * kMs));
  EXPECT_FALSE(holed.covers(205 * kMs, 211 * kMs));
}

// The simulator's offsets and others (−40 ms, 250 ms): sub-millisecond without noise, within
// the issue's ±2 ms with a camera's and a gyro's noise, whatever the boards' and marker's frames.
TEST(TimeOffset, FindsTheOffsetOfAGyroAndOfAnIrTrackerAgainstTheCamera) {
  const double seconds = 20;
  const Motion m(seconds, handRate);
  TimeOffsetOptions o;
  o.match_attitudes = true;  // for the tracker; a gyro track has no attitudes to match
  for (int64_t offset : {166 * kMs, -40 * kMs, 250 * kMs, 0 * kMs}) {
    const RotationTrack exact_cam = camera(m, seconds, 0, 2);
    const TimeOffsetResult g = estimateTimeOffset(exact_cam, gyro(m, seconds, offset, 0, 3), o);
    EXPECT_NEAR(static_cast<double>(g.offset_ns - offset), 0, 0.2 * kMs) << offset;
    const TimeOffsetResult ir = estimateTimeOffset(exact_cam, tracker(m, seconds, offset), o);
    EXPECT_NEAR(static_cast<double>(ir.offset_ns - offset), 0, 0.5 * kMs) << offset;
    // 0.3 mrad per axis per frame (PnP at 1080p), 0.1 °/s per axis per gyro sample.
    const RotationTrack cam = camera(m, seconds, 3e-4, 4);
    const TimeOffsetResult gn = estimateTimeOffset(cam, gyro(m, seconds, offset, 1.7e-3, 5), o);
    EXPECT_NEAR(static_cast<double>(gn.offset_ns - offset), 0, 0.5 * kMs) << offset;
    // The velocities were matched with the board's extrinsic rotation and the marker's.
    const double deg = 180 / kPi;
    EXPECT_LT((gn.R_s_ref.inverse() * SO3d::exp({2.0, 0.4, -0.9})).log().norm() * deg, 0.05);
    EXPECT_LT((g.R_s_ref.inverse() * SO3d::exp({2.0, 0.4, -0.9})).log().norm() * deg, 0.02);
    EXPECT_LT((ir.R_s_ref * SO3d::exp({-0.5, 0.1, 1.4})).log().norm() * deg, 0.02);
    EXPECT_LT(gn.sigma_ns, 1.0 * kMs);
    EXPECT_GT(gn.contrast, 20);
    const TimeOffsetResult irn = estimateTimeOffset(cam, tracker(m, seconds, offset), o);
    EXPECT_NEAR(static_cast<double>(irn.offset_ns - offset), 0, 0.5 * kMs) << offset;
    // Without the camera's smoothing, its noise read between its stamps pulls the speeds' IR
    // offset off (the attitudes' stage does not read the camera between stamps so much).
    TimeOffsetOptions raw = o;
    raw.smooth_half_width = 0;
    const TimeOffsetResult irr = estimateTimeOffset(cam, tracker(m, seconds, offset), raw);
    EXPECT_GT(std::abs(static_cast<double>(irr.speed_offset_ns - offset)), 1.0 * kMs) << offset;
    EXPECT_NEAR(static_cast<double>(irr.offset_ns - offset), 0, 0.5 * kMs) << offset;
    EXPECT_GT(gn.excitation, 0.1);
    EXPECT_LT(gn.rotation_sigma_rad * 180 / kPi, 0.05);
    EXPECT_GT(g.intervals, 1000);
    EXPECT_GT(ir.intervals, 300);
  }
}

// Motions that cannot be timed are refused, saying why, rather than given a number.
TEST(TimeOffset, RefusesMotionsThatCannotTellOffsetsApart) {
  const double seconds = 12;
  TimeOffsetOptions o;
  // At rest (a scope left on its holder).
  const Motion still(seconds, [](double) { return Eigen::Vector3d(0, 0, 1e-4); });
  EXPECT_NE(errorOf(camera(still, seconds, 0, 1), gyro(still, seconds, 0, 0, 1), o)
                .find("too little rotation"),
            std::string::npos);
  // Turning at a steady rate: every offset fits as well.
  const Motion steady(seconds, [](double) { return Eigen::Vector3d(0.3, 0, 0.2); });
  EXPECT_NE(errorOf(camera(steady, seconds, 2e-4, 1), gyro(steady, seconds, 0, 1e-3, 1), o)
                .find("hardly depends"),
            std::string::npos);
  // A swing of 0.4 s period searched over ±0.5 s: valleys 0.4 s apart.
  const Motion swing(
      seconds, [](double t) { return Eigen::Vector3d(0.4 * std::sin(2 * kPi * 2.5 * t), 0, 0); });
  EXPECT_NE(errorOf(camera(swing, seconds, 0, 1), gyro(swing, seconds, 100 * kMs, 0, 1), o)
                .find("ambiguous"),
            std::string::npos);
  // Outside the search.
  const Motion hand(seconds, handRate);
  o.search_ns = 100 * kMs;
  EXPECT_NE(errorOf(camera(hand, seconds, 0, 1), gyro(hand, seconds, 166 * kMs, 0, 1), o)
                .find("edge of the search"),
            std::string::npos);
  // Two recordings that barely overlap.
  o.search_ns = 500 * kMs;
  EXPECT_NE(errorOf(camera(hand, 1.0, 0, 1), gyro(hand, 1.0, 0, 0, 1), o).find("intervals"),
            std::string::npos);
  o.step_ns = 0;
  EXPECT_NE(errorOf(camera(hand, seconds, 0, 1), gyro(hand, seconds, 0, 0, 1), o).find("step"),
            std::string::npos);
}

// The marker from poses made exactly by T_v_m = Z T_w_c X, then with a tracker's noise; a
// recording too short to pair is refused.
TEST(HandEye, RecoversTheMarkerAndTheTrackersWorld) {
  const Motion m(20, handRate);
  const SE3d X(SO3d::exp({0.35, -0.17, 0.79}), Eigen::Vector3d(0.03, -0.02, 0.12));
  const SE3d Z(SO3d::exp({-1.0, 0.4, 2.2}), Eigen::Vector3d(0.8, -0.3, 1.1));
  // The scope pivots about a trocar 0.12 m ahead along its shaft (camera z).
  auto camera = [&](double t) {
    const SO3d R = m.at(t);
    return SE3d(R, -(R * Eigen::Vector3d(0, 0, -0.12)));
  };
  std::vector<int64_t> ct, it;
  std::vector<SE3d> cT, iT, iT_noisy;
  for (int k = 0; k < 1200; ++k)
    ct.push_back(k * 1'000'000'000LL / 60), cT.push_back(camera(k / 60.0));
  std::mt19937_64 rng(7);
  std::normal_distribution<double> n(0, 1);
  const int64_t offset = 100 * kMs;
  for (int k = 0; k < 399; ++k) {
    const double t = k * 0.05;
    it.push_back(static_cast<int64_t>(k) * 50 * kMs + offset);
    iT.push_back(Z * camera(t) * X);
    iT_noisy.push_back(iT.back() * SE3d(SO3d::exp(5e-4 * Eigen::Vector3d(n(rng), n(rng), n(rng))),
                                        2.5e-4 * Eigen::Vector3d(n(rng), n(rng), n(rng))));
  }
  const HandEyeResult exact = solveHandEye(it, iT, ct, cT, offset, 40 * kMs);
  // Between frames the camera is interpolated: a few µm and millidegrees off, no more.
  EXPECT_LT((exact.T_c_m.translation() - X.translation()).norm(), 2e-5);
  EXPECT_LT((exact.T_c_m.so3().inverse() * X.so3()).log().norm() * 180 / kPi, 2e-3);
  EXPECT_LT((exact.T_v_w.translation() - Z.translation()).norm(), 2e-5);
  const HandEyeResult noisy = solveHandEye(it, iT_noisy, ct, cT, offset, 40 * kMs);
  EXPECT_LT((noisy.T_c_m.translation() - X.translation()).norm(), 5e-4);
  EXPECT_LT((noisy.T_c_m.so3().inverse() * X.so3()).log().norm() * 180 / kPi, 0.1);
  EXPECT_GT(noisy.sigma_t_m, 0);
  EXPECT_LT(noisy.sigma_t_m, 5e-4);
  EXPECT_NEAR(noisy.rms_m, 2.5e-4 * std::sqrt(3.0), 1e-4);
  EXPECT_EQ(noisy.pairs, 399);
  const std::vector<int64_t> few(it.begin(), it.begin() + 10);
  const std::vector<SE3d> fewT(iT.begin(), iT.begin() + 10);
  EXPECT_THROW(solveHandEye(few, fewT, ct, cT, offset, 40 * kMs), InputError);
}

// A 30° scope with its shaft off the lens centre, pivoting and sliding in a trocar that is not
// at the world's origin: the line and the trocar back, exactly and then from noisy poses (vision:
// 0.2 mm, 0.02°); without sliding the direction's 1σ says it is unknown.
TEST(ShaftAxis, FindsTheShaftOfAnObliqueScopeFromItsPoses) {
  const TrocarConstraint truth = TrocarConstraint::oblique(30 * kPi / 180, {0.003, -0.001, 0});
  const Eigen::Vector3d p_w(0.01, -0.02, 0.03);
  std::mt19937_64 rng(3);
  std::normal_distribution<double> n(0, 1);
  auto poses = [&](double slide_m, double noise) {
    std::vector<SE3d> T;
    for (int k = 0; k < 600; ++k) {
      const double t = k / 60.0;
      const SO3d R_c_w = SO3d::exp({0.25 * std::sin(0.7 * t), 0.2 * std::sin(0.45 * t + 1),
                                    0.5 * std::sin(0.3 * t + 2)}) *
                         SO3d::exp({2.0, 0.3, 0.1});
      const double s = 0.085 + slide_m * std::sin(0.9 * t);
      const SE3d T_c_w(R_c_w, truth.o_c() + s * truth.d_c() - (R_c_w * p_w));
      const SE3d e(SO3d::exp(noise * 3.5e-4 * Eigen::Vector3d(n(rng), n(rng), n(rng))),
                   noise * 2e-4 * Eigen::Vector3d(n(rng), n(rng), n(rng)));
      T.push_back(T_c_w.inverse() * e);
    }
    return T;
  };
  const ShaftAxisFit exact = fitShaftAxis(poses(0.01, 0));
  EXPECT_LT(std::acos(std::min(1.0, exact.d_c.dot(truth.d_c()))), 1e-7);
  EXPECT_LT((exact.o_c - truth.o_c()).norm(), 1e-7);
  EXPECT_LT((exact.p_w - p_w).norm(), 1e-7);
  const ShaftAxisFit noisy = fitShaftAxis(poses(0.01, 1));
  EXPECT_LT(std::acos(std::min(1.0, noisy.d_c.dot(truth.d_c()))) * 180 / kPi, 0.2);
  EXPECT_LT((noisy.o_c - truth.o_c()).norm(), 0.3e-3);
  EXPECT_LT(noisy.direction_sigma_rad * 180 / kPi, 0.2);
  const ShaftAxisFit still = fitShaftAxis(poses(0, 1));
  EXPECT_GT(still.direction_sigma_rad * 180 / kPi, 1.0);
  EXPECT_THROW(fitShaftAxis(std::vector<SE3d>(10)), InputError);
  EXPECT_THROW(fitShaftAxis(std::vector<SE3d>(100)), InputError);  // never turned
}

// A roll about the shaft shows its direction from rotations alone, to 0.01° (the few turns
// that straddle the roll's end and the pivots' start lean), although the pivots after it turn
// about axes that are not across the shaft (about the world's x with the shaft tilted 35°:
// part roll); then o_c follows without any sliding. Without a roll the
// pivots dominate and the roll's share says so.
TEST(ShaftAxis, TheRollsAxisIsTheShaftsDirection) {
  const TrocarConstraint truth = TrocarConstraint::oblique(30 * kPi / 180, {0.003, -0.001, 0});
  auto poses = [&](double roll_deg) {
    std::vector<SE3d> T;
    for (int k = 0; k < 1200; ++k) {
      const double t = k / 60.0;
      const double roll = t < 7.854 ? roll_deg * kPi / 180 * std::sin(0.8 * t) : 0.0;  // 2π/0.8
      const double pivot = t < 8 ? 0.0 : 0.25 * std::sin(0.9 * (t - 8));
      const SO3d R_w_s = SO3d::exp({pivot, 0.6 * pivot * std::cos(0.5 * t), 0}) *
                         SO3d::exp({0, kPi - 35 * kPi / 180, 0}) * SO3d::exp({0, 0, roll});
      const SO3d R_c_w = (R_w_s * truth.R_s_c()).inverse();
      T.push_back(truth.pose(R_c_w, 0.085).inverse());
    }
    return T;
  };
  const std::vector<SE3d> T = poses(60);
  std::vector<SO3d> R;
  for (const SE3d& x : T) R.push_back(x.so3());
  const RollAxis r = rollAxis(R, 30);
  EXPECT_GT(r.dominance, 4) << r.pairs;
  EXPECT_LT(std::acos(std::min(1.0, std::abs(r.d_c.dot(truth.d_c())))), 2e-4);
  const ShaftAxisFit f = fitShaftAxis(T, &r.d_c);
  EXPECT_LT(std::acos(std::min(1.0, f.d_c.dot(truth.d_c()))), 2e-4);  // turned to the trocar
  EXPECT_LT((f.o_c - truth.o_c()).norm(), 2e-5);
  EXPECT_LT(f.spread_m, 1e-9);  // it never slid
  std::vector<SO3d> no_roll;
  for (const SE3d& x : poses(0)) no_roll.push_back(x.so3());
  EXPECT_LT(rollAxis(no_roll, 30).dominance * std::abs(rollAxis(no_roll, 30).d_c.dot(truth.d_c())),
            4);
  EXPECT_THROW(rollAxis(std::vector<SO3d>(30), 30), InputError);
}

namespace {
int trocar(const std::string& args) {
  const std::string cmd = std::string(TROCAR_BIN_DIR) + "/trocar " + args + " >/dev/null 2>&1";
  const int rc = std::system(cmd.c_str());
  return WIFEXITED(rc) ? WEXITSTATUS(rc) : -1;
}
}  // namespace

// The whole tool on a simulated recording: boards at the simulator's 166 ms and a tracker at
// -40 ms. 720p, 16 s (the issue's ±2 ms are at 1080p, docs/calibration.md): within 3 ms here.
TEST(CalibrateTime, FindsASimulatedRigsOffsetsAndRefusesBadInput) {
  const std::string d = ::testing::TempDir() + "/calib_time";
  std::filesystem::remove_all(d);
  ASSERT_EQ(trocar("simulate --scenario sweep --seconds 16 --resolution 1280x720 --seed 5 --set "
                   "ir.time_offset_s=-0.04 --out " +
                   d + "/rec"),
            0);
  ASSERT_EQ(trocar("calibrate time " + d + "/rec --out " + d + "/cal/rig.yaml"), 0);
  const SequenceCalibration c = readCalibration(d + "/cal/rig.yaml");
  ASSERT_EQ(c.imus.size(), 2u);
  for (const ImuCalibration& b : c.imus)
    EXPECT_NEAR(static_cast<double>(b.time_offset_ns - 166 * kMs), 0, 3 * kMs);
  EXPECT_NEAR(static_cast<double>(c.ir_time_offset_ns + 40 * kMs), 0, 3 * kMs);
  EXPECT_TRUE(std::filesystem::is_regular_file(d + "/cal/rig.time.png"));
  // The rest of the file is the recording's.
  const SequenceCalibration rec = readCalibration(d + "/rec/mav0/trocar.yaml");
  EXPECT_EQ(c.rig.cam0.fx, rec.rig.cam0.fx);
  EXPECT_TRUE(c.imus[1].T_c_i.so3().quaternion().isApprox(rec.imus[1].T_c_i.so3().quaternion()));
  // extrinsics: from a file whose boards are turned 3° off, their rotations back to within
  // the 0.2°, their lever arms and offsets left as they were.
  SequenceCalibration off = rec;
  for (ImuCalibration& b : off.imus)
    b.T_c_i = SE3d(b.T_c_i.so3() * SO3d::exp({0.04, -0.03, 0.02}), b.T_c_i.translation());
  writeCalibration(d + "/off.yaml", off);
  ASSERT_EQ(trocar("calibrate extrinsics " + d + "/rec --calibration " + d + "/off.yaml --out " +
                   d + "/cal/ext.yaml"),
            0);
  const SequenceCalibration ext = readCalibration(d + "/cal/ext.yaml");
  for (size_t b = 0; b < 2; ++b) {
    const double deg = (ext.imus[b].T_c_i.so3().inverse() * rec.imus[b].T_c_i.so3()).log().norm();
    EXPECT_LT(deg * 180 / kPi, 0.2) << b;
    EXPECT_EQ(ext.imus[b].T_c_i.translation(), off.imus[b].T_c_i.translation());
    EXPECT_EQ(ext.imus[b].time_offset_ns, off.imus[b].time_offset_ns);
  }
  // shaft: runs and writes a line (its accuracy from vision's poses is in docs/calibration.md;
  // the solver's own in ShaftAxis.*), keeping the rest.
  ASSERT_EQ(trocar("calibrate shaft " + d + "/rec --out " + d + "/cal/shaft.yaml"), 0);
  const SequenceCalibration sh = readCalibration(d + "/cal/shaft.yaml");
  EXPECT_NEAR(sh.constraint.d_c().norm(), 1.0, 1e-12);
  EXPECT_GT(sh.constraint.d_c().dot(rec.constraint.d_c()), std::cos(20 * kPi / 180));
  EXPECT_EQ(sh.imus[1].time_offset_ns, rec.imus[1].time_offset_ns);
  EXPECT_EQ(trocar("calibrate shaft " + d + "/rec"), 2);
  EXPECT_EQ(trocar("calibrate shaft --help"), 0);
  EXPECT_EQ(trocar("calibrate time " + d + "/rec"), 2);                 // no --out
  EXPECT_EQ(trocar("calibrate wobble " + d + "/rec --out x.yaml"), 2);  // no such tool
  EXPECT_EQ(trocar("calibrate time " + d + "/none --out " + d + "/x.yaml"), 2);
  EXPECT_EQ(trocar("calibrate time " + d + "/rec --search-ms 5 --out " + d + "/x.yaml"), 2);
  EXPECT_EQ(trocar("calibrate time " + d + "/rec --out " + d + "/cal"), 2);  // a directory
  EXPECT_FALSE(std::filesystem::exists(d + "/x.yaml"));
  std::filesystem::remove_all(d);
}

}  // namespace trocar
