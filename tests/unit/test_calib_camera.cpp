// calibrate camera on a simulated recording of a chessboard under the scope, against the
// simulator's rig (the targets: focal lengths within 0.2 %, principal point within
// 1 px, baseline within 1 %), and its refusals.
#include <gtest/gtest.h>

#include <cmath>
#include <filesystem>
#include <string>

#include "core/io/calibration.h"
#include "tests/unit/run_command.h"

namespace trocar {
namespace {

CommandResult trocar(const std::string& args) {
  return runCommand(std::string(TROCAR_BIN_DIR) + "/trocar " + args);
}

void expectEye(const PinholeRadtan& c, const PinholeRadtan& truth, const char* eye) {
  EXPECT_NEAR(c.fx, truth.fx, 2e-3 * truth.fx) << eye;
  EXPECT_NEAR(c.fy, truth.fy, 2e-3 * truth.fy) << eye;
  EXPECT_NEAR(c.cx, truth.cx, 1.0) << eye;
  EXPECT_NEAR(c.cy, truth.cy, 1.0) << eye;
  EXPECT_NEAR(c.k1, truth.k1, 0.01) << eye;
  EXPECT_NEAR(c.k2, truth.k2, 0.02) << eye;
  EXPECT_EQ(c.width, truth.width);
}

TEST(CalibrateCamera, MeetsTheTargetsOnASimulatedBoardAndRefusesARecordingWithout) {
  const std::string d = ::testing::TempDir() + "/calib_camera";
  std::filesystem::remove_all(d);
  ASSERT_EQ(trocar("simulate --scenario camera-calibration --resolution 1280x720 --set "
                   "camera.rate_hz=5 --seed 21 --out " +
                   d + "/rec")
                .code,
            0);
  // Start from a file whose cameras are 3 % off: the tool replaces them, keeps the rest.
  SequenceCalibration off = readCalibration(d + "/rec/mav0/trocar.yaml");
  const SequenceCalibration truth = off;
  off.rig.cam0.fx *= 1.03, off.rig.cam1.cx += 20, off.imus[0].time_offset_ns = 123;
  writeCalibration(d + "/off.yaml", off);
  const CommandResult r =
      trocar("calibrate camera " + d + "/rec --calibration " + d +
             "/off.yaml --board 9x6 --square-mm 5 --out " + d + "/cal/rig.yaml");
  ASSERT_EQ(r.code, 0) << r.out;
  EXPECT_EQ(r.out.find("warning"), std::string::npos) << r.out;
  EXPECT_TRUE(std::filesystem::is_regular_file(d + "/cal/rig.camera.png"));
  const SequenceCalibration c = readCalibration(d + "/cal/rig.yaml");
  expectEye(c.rig.cam0, truth.rig.cam0, "left");
  expectEye(c.rig.cam1, truth.rig.cam1, "right");
  const double baseline = truth.rig.T_c0_c1.translation().norm();
  EXPECT_NEAR(c.rig.T_c0_c1.translation().norm(), baseline, 0.01 * baseline);
  EXPECT_LT((c.rig.T_c0_c1.so3().inverse() * truth.rig.T_c0_c1.so3()).log().norm() * 180 / M_PI,
            0.1);
  EXPECT_EQ(c.imus[0].time_offset_ns, 123);  // the rest is the file's
  // A square of the wrong size scales the baseline with it (and nothing else).
  const CommandResult r6 =
      trocar("calibrate camera " + d + "/rec --square-mm 6 --out " + d + "/cal/six.yaml");
  ASSERT_EQ(r6.code, 0) << r6.out;
  const SequenceCalibration six = readCalibration(d + "/cal/six.yaml");
  EXPECT_NEAR(six.rig.T_c0_c1.translation().norm(), 1.2 * baseline, 0.012 * baseline);
  EXPECT_NEAR(six.rig.cam0.fx, truth.rig.cam0.fx, 2e-3 * truth.rig.cam0.fx);

  // No board in view: says what is missing, writes nothing.
  ASSERT_EQ(
      trocar("simulate --scenario sweep --seconds 2 --resolution 640x360 --out " + d + "/sweep")
          .code,
      0);
  const CommandResult none = trocar("calibrate camera " + d + "/sweep --out " + d + "/x.yaml");
  EXPECT_EQ(none.code, 2);
  EXPECT_NE(none.out.find("saw the whole board in 0 views"), std::string::npos) << none.out;
  EXPECT_EQ(trocar("calibrate camera " + d + "/rec --board 9by6 --out " + d + "/x.yaml").code, 2);
  EXPECT_EQ(trocar("calibrate camera " + d + "/rec --square-mm 0 --out " + d + "/x.yaml").code, 2);
  EXPECT_FALSE(std::filesystem::exists(d + "/x.yaml"));
  EXPECT_EQ(trocar("calibrate camera --help").code, 0);
  std::filesystem::remove_all(d);
}

}  // namespace
}  // namespace trocar
