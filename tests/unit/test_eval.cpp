// Evaluation: alignment, ATE / rotation / RPE on trajectories with known errors, status
// figures, strict TUM and status readers, and `trocar eval` end to end on a simulated sequence.
#include <gtest/gtest.h>

#include <cmath>
#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <functional>
#include <random>
#include <sstream>
#include <string>
#include <vector>

#include "core/eval/metrics.h"
#include "core/eval/plots.h"
#include "core/eval/trajectory.h"
#include "core/util/error.h"

namespace fs = std::filesystem;
using namespace trocar;

namespace {

std::string tempPath(const std::string& name) {
  return (fs::temp_directory_path() / ("trocar-eval-" + name + "-" + std::to_string(::getpid())))
      .string();
}
void write(const std::string& path, const std::string& text) { std::ofstream(path) << text; }

/// A pivoting motion about the origin at 30 Hz for `seconds`: camera ~9 cm from the trocar.
Trajectory pivoting(double seconds, int64_t t0_ns = 1'000'000'000) {
  Trajectory t;
  const int n = static_cast<int>(seconds * 30);
  for (int i = 0; i < n; ++i) {
    const double s = i / 30.0;
    const SO3d R =
        SO3d::exp(Eigen::Vector3d(0.3 * std::sin(0.7 * s), 0.2 * std::cos(0.5 * s), 0.1 * s));
    // Camera on the shaft: its centre is R * (0, 0, -depth) so the optical axis meets the trocar.
    const double depth = 0.09 + 0.01 * std::sin(0.3 * s);
    t.t_ns.push_back(t0_ns + static_cast<int64_t>(std::llround(s * 1e9)));
    t.T_w_c.emplace_back(R, R * Eigen::Vector3d(0, 0, -depth));
  }
  return t;
}

std::string errorOf(const std::function<void()>& f) {
  try {
    f();
  } catch (const InputError& e) {
    return e.what();
  }
  return "";
}

std::string run(const std::string& args, int* rc) {
  const std::string out = tempPath("stdout");
  const std::string cmd = std::string(TROCAR_BIN_DIR) + "/trocar " + args + " >" + out + " 2>&1";
  const int s = std::system(cmd.c_str());
  *rc = WIFEXITED(s) ? WEXITSTATUS(s) : -1;
  std::ifstream in(out);
  std::stringstream ss;
  ss << in.rdbuf();
  fs::remove(out);
  return ss.str();
}

double jsonNumber(const std::string& json, const std::string& key) {
  const size_t k = json.find("\"" + key + "\": ");
  if (k == std::string::npos) return NAN;
  return std::strtod(json.c_str() + k + key.size() + 4, nullptr);
}

}  // namespace

TEST(Umeyama, RecoversKnownTransformFromNoisyPoints) {
  std::mt19937 rng(3);
  std::normal_distribution<double> noise(0, 1e-4);
  std::uniform_real_distribution<double> u(-0.05, 0.05);
  const SE3d T(SO3d::exp(Eigen::Vector3d(0.4, -0.9, 1.7)), Eigen::Vector3d(0.1, -0.2, 0.3));
  std::vector<Eigen::Vector3d> src, dst;
  for (int i = 0; i < 200; ++i) {
    const Eigen::Vector3d p(u(rng), u(rng), u(rng));
    src.push_back(p);
    dst.push_back(T * p + Eigen::Vector3d(noise(rng), noise(rng), noise(rng)));
  }
  const SE3d est = umeyamaAlignment(src, dst);
  EXPECT_LT((est.so3().inverse() * T.so3()).log().norm(), 1e-3);
  EXPECT_LT((est.translation() - T.translation()).norm(), 1e-4);
  // Noise-free: exact.
  for (size_t i = 0; i < src.size(); ++i) dst[i] = T * src[i];
  EXPECT_LT(ominus(umeyamaAlignment(src, dst), T).norm(), 1e-12);
}

TEST(Metrics, EqualTrajectoriesHaveNoError) {
  const Trajectory gt = pivoting(4);
  const EvalResult r = evaluate(gt, gt, nullptr);
  EXPECT_EQ(r.frames, static_cast<int>(gt.size()));
  EXPECT_NEAR(r.ate_rmse_mm, 0, 1e-9);
  EXPECT_NEAR(r.ate_aligned_rmse_mm, 0, 1e-9);
  EXPECT_NEAR(r.rot_rmse_deg, 0, 1e-6);
  EXPECT_NEAR(r.rpe_trans_mm, 0, 1e-9);
  EXPECT_EQ(r.tracked_fraction, -1);
  EXPECT_EQ(r.max_tracking_error_mm, -1);
}

TEST(Metrics, ConstantOffsetIsAteButNotAlignedAteOrRpe) {
  const Trajectory gt = pivoting(4);
  Trajectory est = gt;
  const Eigen::Vector3d offset(0.003, -0.004, 0);  // 5 mm in w
  for (SE3d& T : est.T_w_c) T.translation() += offset;
  const EvalResult r = evaluate(gt, est, nullptr);
  EXPECT_NEAR(r.ate_rmse_mm, 5, 1e-9);
  EXPECT_NEAR(r.ate_median_mm, 5, 1e-9);
  EXPECT_NEAR(r.ate_max_mm, 5, 1e-9);
  EXPECT_NEAR(r.ate_aligned_rmse_mm, 0, 1e-6);
  EXPECT_NEAR(r.rot_rmse_deg, 0, 1e-6);
  EXPECT_NEAR(r.rpe_trans_mm, 0, 1e-9);
  EXPECT_NEAR(r.rpe_rot_deg, 0, 1e-6);
  EXPECT_GT(r.rpe_pairs, 80);
  // ξ's translation part is p_gt - p_est in w when the rotation is right.
  for (const auto& xi : r.xi) {
    EXPECT_NEAR(xi.head<3>().norm(), 0, 1e-9);
    EXPECT_LT((xi.tail<3>() + offset).norm(), 1e-12);
  }
}

TEST(Metrics, ConstantRotationError) {
  const Trajectory gt = pivoting(3);
  Trajectory est = gt;
  const double angle = 2.0 * M_PI / 180;
  const SO3d dR = SO3d::exp(Eigen::Vector3d(0, angle, 0));
  for (SE3d& T : est.T_w_c) T.so3() = T.so3() * dR;  // in the camera frame: centres unchanged
  const EvalResult r = evaluate(gt, est, nullptr);
  EXPECT_NEAR(r.rot_rmse_deg, 2.0, 1e-9);
  EXPECT_NEAR(r.ate_rmse_mm, 0, 1e-9);
  for (const auto& xi : r.xi) EXPECT_NEAR(xi.head<3>().norm(), angle, 1e-9);
}

TEST(Metrics, LinearDriftGivesRpeOfDriftTimesDelta) {
  const Trajectory gt = pivoting(6);
  Trajectory est = gt;
  const Eigen::Vector3d v(0.002, 0, -0.0015);  // 2.5 mm/s
  for (size_t i = 0; i < est.size(); ++i) {
    est.T_w_c[i].translation() += v * ((est.t_ns[i] - est.t_ns[0]) * 1e-9);
  }
  const EvalResult r = evaluate(gt, est, nullptr);
  EXPECT_NEAR(r.rpe_trans_mm, 2.5, 1e-6);
  EXPECT_NEAR(r.rpe_rot_deg, 0, 1e-6);
  EXPECT_EQ(r.rpe_pairs, static_cast<int>(gt.size()) - 30);  // 30 Hz: none past the end
  const EvalResult r2 = evaluate(gt, est, nullptr, {.rpe_delta_s = 2.0, .occluded_ns = {}});
  EXPECT_NEAR(r2.rpe_trans_mm, 5.0, 1e-6);
  EXPECT_EQ(r2.rpe_delta_s, 2.0);
  EXPECT_EQ(r2.rpe_pairs, static_cast<int>(gt.size()) - 60);
}

TEST(Metrics, AssociationSkipsStampsFurtherThanOneMs) {
  const Trajectory gt = pivoting(1);
  Trajectory est = gt;
  est.t_ns[3] += 900'000;    // kept
  est.t_ns[5] += 1'100'000;  // skipped
  EXPECT_EQ(evaluate(gt, est, nullptr).frames, static_cast<int>(gt.size()) - 1);
}

TEST(Metrics, TrackedFractionAndMaxTrackingError) {
  const Trajectory gt = pivoting(1);  // 30 frames
  Trajectory est = gt;
  std::vector<FrameStatus> st;
  for (size_t i = 0; i < gt.size(); ++i) {
    FrameStatus s;
    s.t_ns = gt.t_ns[i];
    s.status = i < 3 ? "initialising" : i < 20 ? "tracking" : i < 25 ? "degraded" : "lost";
    st.push_back(s);
    est.T_w_c[i].translation().x() += (i < 20 ? 1e-4 * static_cast<double>(i) : 0.05);
  }
  const EvalResult r = evaluate(gt, est, &st);
  EXPECT_DOUBLE_EQ(r.tracked_fraction, 17.0 / 30.0);
  EXPECT_NEAR(r.max_tracking_error_mm, 1.9, 1e-9);  // frame 19; the 50 mm frames are not tracking
  EXPECT_NEAR(r.ate_max_mm, 50, 1e-9);
  EXPECT_EQ(r.status_rows, 30);
  const std::string j = toJson(r);
  EXPECT_NEAR(jsonNumber(j, "tracked_fraction"), 17.0 / 30.0, 1e-12) << j;
  EXPECT_NEAR(jsonNumber(j, "max_tracking_error_mm"), 1.9, 1e-9) << j;
}

TEST(Metrics, TrackedFractionLeavesFullOcclusionsOut) {
  const Trajectory gt = pivoting(1);  // 30 frames
  std::vector<FrameStatus> st;
  for (size_t i = 0; i < gt.size(); ++i) {
    FrameStatus s;
    s.t_ns = gt.t_ns[i];
    s.status = i >= 10 && i < 16 ? "degraded" : "tracking";  // frames 10-15 fogged
    st.push_back(s);
  }
  EvalOptions o;
  o.occluded_ns = {{gt.t_ns[10], gt.t_ns[14]}};  // the occlusion; frame 15 is recovery
  const EvalResult r = evaluate(gt, gt, &st, o);
  EXPECT_DOUBLE_EQ(r.tracked_fraction, 24.0 / 30.0);
  EXPECT_EQ(r.occluded_frames, 5);
  EXPECT_DOUBLE_EQ(r.tracked_fraction_visible, 24.0 / 25.0);
  EXPECT_NEAR(jsonNumber(toJson(r), "tracked_fraction_visible"), 24.0 / 25.0, 1e-12);
}

TEST(Metrics, JsonHasEveryScalarAndNullForUndefined) {
  const Trajectory gt = pivoting(0.5);  // shorter than the RPE delta: no pairs
  const std::string j = toJson(evaluate(gt, gt, nullptr));
  for (const char* key : {"frames", "ate_rmse_mm", "ate_median_mm", "ate_max_mm",
                          "ate_aligned_rmse_mm", "rot_rmse_deg", "rpe_trans_mm", "rpe_rot_deg",
                          "tracked_fraction", "max_tracking_error_mm"}) {
    EXPECT_NE(j.find(std::string("\"") + key + "\": "), std::string::npos) << key << " in " << j;
  }
  EXPECT_NE(j.find("\"rpe_trans_mm\": null"), std::string::npos) << j;
  EXPECT_EQ(j.front(), '{');
  EXPECT_EQ(j.back(), '}');
}

TEST(Tum, RoundTripIsExactToTheNanosecond) {
  Trajectory t = pivoting(1, 1'403'636'579'763'555'584);
  t.t_ns[1] = t.t_ns[0] + 1;  // 1 ns apart
  const std::string p = tempPath("rt") + ".tum";
  writeTum(p, t);
  const Trajectory back = readTum(p);
  ASSERT_EQ(back.size(), t.size());
  for (size_t i = 0; i < t.size(); ++i) {
    EXPECT_EQ(back.t_ns[i], t.t_ns[i]);
    EXPECT_LT((back.T_w_c[i].translation() - t.T_w_c[i].translation()).norm(), 1e-15);
    EXPECT_LT(ominus(back.T_w_c[i], t.T_w_c[i]).norm(), 1e-15);
  }
  fs::remove(p);
}

TEST(Tum, ParsesStampsAsText) {
  const std::string p = tempPath("stamps") + ".tum";
  write(p,
        "# comment\n\n1.5 0 0 0 0 0 0 1\n  2\t0 0 0 0 0 0 1\n2.000000001 0 0 0 0 0 0 1\n"
        "3.1234567896 0 0 0 0 0 0 1\n");
  const Trajectory t = readTum(p);
  EXPECT_EQ(t.t_ns,
            (std::vector<int64_t>{1'500'000'000, 2'000'000'000, 2'000'000'001, 3'123'456'790}));
  fs::remove(p);
}

TEST(Tum, MalformedLinesNameFileAndLine) {
  const std::string p = tempPath("bad") + ".tum";
  const auto err = [&](const std::string& text) {
    write(p, text);
    return errorOf([&] { readTum(p); });
  };
  const std::string ok = "1.0 0 0 0 0 0 0 1\n";
  EXPECT_NE(err(ok + "2.0 0 0 0 0 0 1\n").find(".tum:2: expected 8 fields"), std::string::npos);
  EXPECT_NE(err(ok + "2.0 0 x 0 0 0 0 1\n").find(".tum:2: field 3 'x' is not a number"),
            std::string::npos);
  EXPECT_NE(err(ok + "1.0 0 0 0 0 0 0 1\n").find(".tum:2: time 1.0 does not increase"),
            std::string::npos);
  EXPECT_NE(err("#\n" + ok + "2.0 0 0 0 0 0 0 1.1\n").find(".tum:3: quaternion is not unit"),
            std::string::npos);
  EXPECT_NE(err("1e9 0 0 0 0 0 0 1\n").find(".tum:1: field 1 (t [s]) '1e9' is not a time"),
            std::string::npos);
  EXPECT_NE(err("-1.0 0 0 0 0 0 0 1\n").find(".tum:1: field 1"), std::string::npos);
  EXPECT_NE(err(ok + "2.0 0 0 nan 0 0 0 1\n").find(".tum:2: field 4 is not finite"),
            std::string::npos);
  EXPECT_NE(errorOf([] { readTum("/nonexistent/x.tum"); }).find("cannot open"), std::string::npos);
  fs::remove(p);
}

TEST(Status, ReadsRowsAndRejectsMalformedOnes) {
  const std::string p = tempPath("st") + ".status.csv";
  const std::string header =
      "#t_ns,status,quality,tracked,p_w_trocar_x,p_w_trocar_y,p_w_trocar_z\n";
  write(p, header + "10,initialising,nan,0,nan,nan,nan\n20,tracking,0.9,120,0.001,-0.002,0\n");
  const std::vector<FrameStatus> s = readStatus(p);
  ASSERT_EQ(s.size(), 2u);
  EXPECT_EQ(s[0].status, "initialising");
  EXPECT_TRUE(std::isnan(s[0].quality));
  EXPECT_EQ(s[1].t_ns, 20);
  EXPECT_EQ(s[1].tracked, 120);
  EXPECT_DOUBLE_EQ(s[1].quality, 0.9);
  EXPECT_EQ(s[1].p_w_trocar, Eigen::Vector3d(0.001, -0.002, 0));
  EXPECT_EQ(s[1].rejection, "");
  // Newer files say why vision rejected a frame in an 8th column.
  write(p, header + "10,degraded,0,3,0,0,0,few-tracks\n20,tracking,1,90,0,0,0,\n");
  const std::vector<FrameStatus> s8 = readStatus(p);
  ASSERT_EQ(s8.size(), 2u);
  EXPECT_EQ(s8[0].rejection, "few-tracks");
  EXPECT_EQ(s8[1].rejection, "");

  const auto err = [&](const std::string& row) {
    write(p, header + "10,tracking,1,5,0,0,0\n" + row);
    return errorOf([&] { readStatus(p); });
  };
  EXPECT_NE(err("20,flying,1,5,0,0,0\n").find(".csv:3: field 2 (status) 'flying'"),
            std::string::npos);
  EXPECT_NE(err("20,lost,1,-1,0,0,0\n").find(".csv:3: field 4 (tracked) '-1'"), std::string::npos);
  EXPECT_NE(err("20,lost,1,2.5,0,0,0\n").find(".csv:3: field 4 (tracked)"), std::string::npos);
  EXPECT_NE(err("20,lost,q,2,0,0,0\n").find(".csv:3: field 3 (quality) 'q' is not a number"),
            std::string::npos);
  EXPECT_NE(err("20,lost,1,2,0,inf,0\n").find(".csv:3: field 6 (p_w_trocar_y) is infinite"),
            std::string::npos);
  EXPECT_NE(err("20,lost,1,2,0,0\n").find(".csv:3: expected 7-8 fields"), std::string::npos);
  EXPECT_NE(err("20,lost,1,2,0,0,0,dark\n").find(".csv:3: field 8 (rejection) 'dark'"),
            std::string::npos);
  EXPECT_NE(err("5,lost,1,2,0,0,0\n").find(".csv:3: timestamp 5 does not increase"),
            std::string::npos);
  fs::remove(p);
}

TEST(EvalCli, SimulatedSequenceWithOneMillimetreOffset) {
  const std::string seq = tempPath("seq"), est = tempPath("est"), plots = tempPath("plots");
  fs::remove_all(seq);
  fs::remove_all(est);
  fs::remove_all(plots);
  int rc = -1;
  const std::string sim =
      run("simulate --scenario sweep --seconds 2 --resolution 96x64 "
          "--set scene.texture_size=64 --quiet --out " +
              seq,
          &rc);
  ASSERT_EQ(rc, 0) << sim;

  // The exact ground truth, 1 mm off along w's x, as the estimate.
  Trajectory t = readTum(seq + "/groundtruth_cam0.tum");
  ASSERT_GT(t.size(), 100u);
  for (SE3d& T : t.T_w_c) T.translation().x() += 0.001;
  fs::create_directories(est);
  writeTum(est + "/traj.tum", t);

  std::string out = run("eval --gt " + seq + " --est " + est + "/traj.tum --json", &rc);
  ASSERT_EQ(rc, 0) << out;
  EXPECT_EQ(jsonNumber(out, "frames"), static_cast<double>(t.size())) << out;
  EXPECT_NEAR(jsonNumber(out, "ate_rmse_mm"), 1.0, 1e-6) << out;
  EXPECT_NEAR(jsonNumber(out, "ate_max_mm"), 1.0, 1e-6) << out;
  EXPECT_NEAR(jsonNumber(out, "ate_aligned_rmse_mm"), 0.0, 1e-6) << out;
  EXPECT_NEAR(jsonNumber(out, "rot_rmse_deg"), 0.0, 1e-6) << out;
  EXPECT_NEAR(jsonNumber(out, "rpe_trans_mm"), 0.0, 1e-6) << out;
  EXPECT_EQ(jsonNumber(out, "tracked_fraction"), -1) << out;

  // The status beside the estimate is picked up; the table and the figures.
  std::string rows = "#t_ns,status,quality,tracked,p_w_trocar_x,p_w_trocar_y,p_w_trocar_z\n";
  for (size_t i = 0; i < t.size(); ++i) {
    const char* s = i < 10   ? "initialising"
                    : i < 60 ? "tracking"
                    : i < 80 ? "degraded"
                    : i < 95 ? "lost"
                             : "tracking";
    rows += std::to_string(t.t_ns[i]) + "," + s + ",0.5,40,0,0,0\n";
  }
  write(est + "/traj.status.csv", rows);
  out = run("eval --gt " + seq + " --est " + est + "/traj.tum --json --plot " + plots, &rc);
  ASSERT_EQ(rc, 0) << out;
  EXPECT_NEAR(jsonNumber(out, "tracked_fraction"), (50.0 + t.size() - 95) / t.size(), 1e-12) << out;
  EXPECT_NEAR(jsonNumber(out, "max_tracking_error_mm"), 1.0, 1e-6) << out;
  for (const char* png : {"/trajectory.png", "/errors.png"}) {
    ASSERT_TRUE(fs::exists(plots + png)) << png;
    EXPECT_GT(fs::file_size(plots + png), 10000u) << png;
  }
  out = run("eval --gt " + seq + " --est " + est + "/traj.tum --rpe-delta 0.5", &rc);
  EXPECT_EQ(rc, 0) << out;
  EXPECT_NE(out.find("ATE          rmse 1.000 mm"), std::string::npos) << out;
  EXPECT_NE(out.find("traj.status.csv"), std::string::npos) << out;

  // Bad input: exit 2 with the file and line.
  write(est + "/bad.tum", "1.0 0 0 0 0 0 0 1\n2.0 0 0\n");
  out = run("eval --gt " + seq + " --est " + est + "/bad.tum", &rc);
  EXPECT_EQ(rc, 2) << out;
  EXPECT_NE(out.find("bad.tum:2: expected 8 fields"), std::string::npos) << out;
  out = run("eval --gt " + seq + " --est " + est + "/missing.tum", &rc);
  EXPECT_EQ(rc, 2) << out;
  out = run("eval --gt " + seq + " --est " + est + "/traj.tum --status " + est + "/bad.tum", &rc);
  EXPECT_EQ(rc, 2) << out;
  out = run("eval --gt " + est + " --est " + est + "/traj.tum", &rc);  // not a sequence
  EXPECT_EQ(rc, 2) << out;
  out = run("eval --gt " + seq + " --est " + est + "/traj.tum --rpe-delta -1", &rc);
  EXPECT_EQ(rc, 2) << out;
  // Stamps that match nothing.
  Trajectory late = t;
  for (int64_t& s : late.t_ns) s += 5'000'000;
  writeTum(est + "/late.tum", late);
  out = run("eval --gt " + seq + " --est " + est + "/late.tum", &rc);
  EXPECT_EQ(rc, 2) << out;
  EXPECT_NE(out.find("no pose matches"), std::string::npos) << out;

  fs::remove_all(seq);
  fs::remove_all(est);
  fs::remove_all(plots);
}

// A ground-truth row whose quaternion is zero or far from unit has no rotation: refused with
// file:line. One that is unit to 1e-3 (rounding in a text file) is normalised, as in readTum.
TEST(GroundTruth, ANonUnitQuaternionIsRefusedWithFileAndLine) {
  const std::string seq = tempPath("gtq");
  fs::remove_all(seq);
  int rc = -1;
  const std::string sim =
      run("simulate --scenario sweep --seconds 0.3 --resolution 96x64 --set scene.texture_size=64 "
          "--quiet --out " +
              seq,
          &rc);
  ASSERT_EQ(rc, 0) << sim;
  const std::string csv = seq + "/mav0/state_groundtruth_estimate0/data.csv";
  std::ifstream in(csv);
  std::vector<std::string> rows;
  for (std::string l; std::getline(in, l);) rows.push_back(l);
  in.close();
  ASSERT_GT(rows.size(), 4u);
  // Row 4 (line 4): fields 5..8 are q_w, q_x, q_y, q_z.
  const auto withQuaternion = [&](const std::string& q) {
    std::vector<std::string> f;
    std::stringstream ss(rows[3]);
    for (std::string x; std::getline(ss, x, ',');) f.push_back(x);
    std::string line = f[0] + "," + f[1] + "," + f[2] + "," + f[3] + "," + q;
    for (size_t k = 8; k < f.size(); ++k) line += "," + f[k];
    std::string text;
    for (size_t i = 0; i < rows.size(); ++i) text += (i == 3 ? line : rows[i]) + "\n";
    write(csv, text);
  };
  for (const char* q : {"0,0,0,0", "2,0,0,0", "0.99,0,0,0"}) {
    withQuaternion(q);
    const std::string e = errorOf([&] { readGroundTruth(seq); });
    EXPECT_NE(e.find("state_groundtruth_estimate0/data.csv:4: quaternion is not unit"),
              std::string::npos)
        << q << ": " << e;
    const std::string out =
        run("eval --gt " + seq + " --est " + seq + "/groundtruth_cam0.tum", &rc);
    EXPECT_EQ(rc, 2) << out;
  }
  withQuaternion("1.0005,0,0,0");
  const Trajectory gt = readGroundTruth(seq);
  EXPECT_NEAR(gt.T_w_c[3].so3().quaternion().norm(), 1.0, 1e-12);
  fs::remove_all(seq);
}
