// `trocar calibrate shaft --board`: the camera's poses against a chessboard on the table
// (core/calib/board_pose.h) instead of vision's over tissue, for the targets (shaft
// direction within 0.2°, offset within 0.3 mm) with a 0° and a 30° oblique scope; and its
// refusals (no board, a wrong square size).
#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <filesystem>
#include <string>
#include <vector>

#include "core/calib/board_pose.h"
#include "core/io/calibration.h"
#include "core/sim/simulator.h"
#include "tests/unit/run_command.h"
#include "tests/unit/temp_dirs.h"

namespace trocar {
namespace {

constexpr double kDeg = M_PI / 180;

CommandResult cli(const std::string& args) {
  return runCommand(std::string(TROCAR_BIN_DIR) + "/trocar " + args);
}

double degreesBetween(const Eigen::Vector3d& a, const Eigen::Vector3d& b) {
  return std::acos(std::clamp(a.normalized().dot(b.normalized()), -1.0, 1.0)) / kDeg;
}

}  // namespace

// Through a roll of ±60° the board's pose keeps one of its corner orders (the nearest to the
// last), so the poses are the truth's times one constant in-plane turn; at 720p the camera's
// centre is within hundredths of a millimetre of the truth's (median), tenths at worst.
TEST(BoardPose, AgainstTheSimulatorsBoardWithinHundredthsOfAMillimetreThroughARoll) {
  const Scenario sc = loadScenario("shaft-board", {"camera.width=1280", "camera.height=720"});
  Simulator sim(sc);
  const ChessboardSpec spec{sc.scene.board.squares[0], sc.scene.board.squares[1],
                            sc.scene.board.square_m};
  StereoFrame f;
  SO3d last;
  bool have = false, have_D = false;
  SE3d D;  // est = truth * D for every pose
  int seen = 0, examined = 0;
  double worst_mm = 0, worst_deg = 0;
  std::vector<double> mm;
  for (int64_t k = 0; k < sim.frameCount(); k += 15) {
    sim.renderFrame(k, f);
    ++examined;
    BoardPose p;
    if (!boardPose(f.left, sim.rig().cam0, spec, have ? &last : nullptr, &p)) continue;
    ++seen;
    last = p.T_c_b.so3(), have = true;
    const int64_t t = sim.frameTime(k);
    const SE3d truth = sim.T_w_c(t).inverse() * sim.T_w_b(t);
    if (!have_D) D = truth.inverse() * p.T_c_b, have_D = true;
    const SE3d err = (truth * D).inverse() * p.T_c_b;
    // The camera's centre in the board's frame: what the shaft's fit sees.
    mm.push_back(1e3 *
                 (p.T_c_b.inverse().translation() - (truth * D).inverse().translation()).norm());
    worst_mm = std::max(worst_mm, mm.back());
    worst_deg = std::max(worst_deg, err.so3().log().norm() / kDeg);
    EXPECT_LT(p.rms_px, 0.3);
  }
  std::sort(mm.begin(), mm.end());
  ASSERT_FALSE(mm.empty());
  std::printf(
      "board whole in %d of %d frames; the camera's centre %.4f mm (median), %.4f mm "
      "(worst) from the truth, %.4f deg (worst); the detector's order turned by %.1f deg "
      "from the board's\n",
      seen, examined, mm[mm.size() / 2], worst_mm, worst_deg, D.so3().log().norm() / kDeg);
  EXPECT_GT(seen, examined * 3 / 4);
  EXPECT_LT(mm[mm.size() / 2], 0.08);
  EXPECT_LT(worst_mm, 0.25);
  EXPECT_LT(worst_deg, 0.2);
  // D is the identity or a half-turn about the board's normal: a face-up order.
  EXPECT_NEAR(std::abs((D.so3() * Eigen::Vector3d::UnitZ()).z()), 1.0, 1e-3);
}

// The shaft from a recording over the board, from a file whose shaft is 3° and 2 mm off and
// whose boards are turned 3° (so their gyros are refused): the truth's within the issue's
// targets, the rest of the file kept; then a 30° oblique scope, whose roll turns the board out
// of view (the direction then from the gyros of a file with the true boards). On the 0° scope's
// recording, `time`, `extrinsics` and `hand-eye` against the board too.
TEST(CalibrateShaft, AgainstABoardMeetsTheTargetsForAZeroAndAnObliqueScopeAsDoTimeAndHandEye) {
  const auto d = test::TempDirs::make("shaft_board").string();
  struct Case {
    const char* name;
    std::string sets;
    bool turn_boards;
  };
  for (const Case& c :
       {Case{"zero",
             " --set ir.marker_position_m=[0.01,0.02,0.12] --set ir.marker_rpy_deg=[20,-10,45] "
             "--set ir.time_offset_s=0.25",
             true},
        Case{"oblique", " --set scope.type=oblique30 --set scene.board.centre_m=[0,-0.043,-0.16]",
             false}}) {
    const std::string rec = d + "/" + c.name;
    ASSERT_EQ(cli("simulate --scenario shaft-board --resolution 1280x720 --set camera.rate_hz=20" +
                  c.sets + " --seed 7 --out " + rec)
                  .code,
              0);
    const SequenceCalibration truth = readCalibration(rec + "/mav0/trocar.yaml");
    SequenceCalibration off = truth;
    off.constraint = TrocarConstraint(truth.constraint.o_c() + Eigen::Vector3d(0.002, 0, 0),
                                      SO3d::exp({0.05, 0, 0}) * truth.constraint.d_c());
    if (c.turn_boards)
      for (ImuCalibration& b : off.imus)
        b.T_c_i = SE3d(SO3d::exp({0.05, 0, 0}) * b.T_c_i.so3(), b.T_c_i.translation());
    writeCalibration(d + "/off.yaml", off);
    const std::string out = d + "/" + c.name + ".yaml";
    const CommandResult r = cli("calibrate shaft " + rec + " --board 9x6 --square-mm 4 " +
                                "--calibration " + d + "/off.yaml --out " + out);
    ASSERT_EQ(r.code, 0) << r.out;
    std::printf("%s", r.out.c_str());
    const SequenceCalibration got = readCalibration(out);
    const double deg = degreesBetween(got.constraint.d_c(), truth.constraint.d_c());
    const double mm = 1e3 * (got.constraint.o_c() - truth.constraint.o_c()).norm();
    std::printf("%s scope: d_c %.4f deg, o_c %.4f mm from the truth\n", c.name, deg, mm);
    EXPECT_LT(deg, 0.2) << c.name;
    EXPECT_LT(mm, 0.3) << c.name;
    EXPECT_EQ(r.out.find("warning: the shaft"), std::string::npos) << r.out;
    // The oblique scope's pivots turn the board out of view in part of a half: that half
    // alone may not show the trocar, and the tool says the result is not checked.
    if (std::string(c.name) == "zero") {
      EXPECT_EQ(r.out.find("warning: not checked"), std::string::npos) << r.out;
    }
    EXPECT_EQ(c.turn_boards, r.out.find("their gyros are not used") != std::string::npos);
    EXPECT_TRUE(
        got.imus[0].T_c_i.so3().quaternion().isApprox(off.imus[0].T_c_i.so3().quaternion()));
  }
  // time, extrinsics and hand-eye against the board on the same recording (boards turned 3°
  // in the file, the marker 12 cm up the shaft and turned, the tracker 250 ms late).
  const std::string rec = d + "/zero";
  const SequenceCalibration truth = readCalibration(rec + "/mav0/trocar.yaml");
  for (const char* sub : {"time", "extrinsics", "hand-eye"}) {
    const CommandResult r = cli(std::string("calibrate ") + sub + " " + rec +
                                " --board 9x6 --square-mm 4 --calibration " + d + "/off.yaml" +
                                " --out " + d + "/" + sub + ".yaml");
    ASSERT_EQ(r.code, 0) << r.out;
  }
  const SequenceCalibration time = readCalibration(d + "/time.yaml");
  for (const ImuCalibration& b : time.imus)
    EXPECT_NEAR(1e-6 * static_cast<double>(b.time_offset_ns), 166, 2);
  EXPECT_NEAR(1e-6 * static_cast<double>(time.ir_time_offset_ns), 250, 2);
  const SequenceCalibration ext = readCalibration(d + "/extrinsics.yaml");
  for (size_t b = 0; b < 2; ++b) {
    const double deg = (ext.imus[b].T_c_i.so3().inverse() * truth.imus[b].T_c_i.so3()).log().norm();
    std::printf("extrinsics against the board: board %zu %.4f deg from the truth\n", b, deg / kDeg);
    EXPECT_LT(deg / kDeg, 0.2) << b;
  }
  const SE3d he = readCalibration(d + "/hand-eye.yaml").T_c_m;
  const double he_mm = 1e3 * (he.translation() - truth.T_c_m.translation()).norm();
  const double he_deg = (he.so3().inverse() * truth.T_c_m.so3()).log().norm() / kDeg;
  std::printf("hand-eye against the board: %.3f mm, %.4f deg from the truth\n", he_mm, he_deg);
  EXPECT_LT(he_mm, 0.5);
  EXPECT_LT(he_deg, 0.1);

  // A board of 5 mm squares given for the 4 mm one: refused, nothing written.
  const CommandResult wrong = cli("calibrate shaft " + d + "/zero --board 9x6 --square-mm 5 " +
                                  "--out " + d + "/wrong.yaml");
  EXPECT_EQ(wrong.code, 2);
  EXPECT_NE(wrong.out.find("not 5.00 (check --square-mm"), std::string::npos) << wrong.out;
  EXPECT_FALSE(std::filesystem::exists(d + "/wrong.yaml"));
  // No board in the recording.
  ASSERT_EQ(
      cli("simulate --scenario sweep --seconds 2 --resolution 320x180 --out " + d + "/sweep").code,
      0);
  const CommandResult none =
      cli("calibrate shaft " + d + "/sweep --board 9x6 --out " + d + "/none.yaml");
  EXPECT_EQ(none.code, 2);
  EXPECT_NE(none.out.find("was seen whole in 0 of"), std::string::npos) << none.out;
  EXPECT_FALSE(std::filesystem::exists(d + "/none.yaml"));
}

}  // namespace trocar
