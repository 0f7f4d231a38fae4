// The streaming reader refuses bad input with the file and line, and the CLI exits 2 leaving
// nothing that looks complete.
#include <gtest/gtest.h>

#include <cstdlib>
#include <filesystem>
#include <fstream>

#include "core/io/calibration.h"
#include "core/io/csv.h"
#include "core/io/euroc.h"
#include "core/sim/export.h"
#include "core/util/error.h"

namespace fs = std::filesystem;
using namespace trocar;

namespace {
std::string tempPath(const std::string& name) {
  return (fs::temp_directory_path() / ("trocar-io-" + name + "-" + std::to_string(::getpid())))
      .string();
}
void write(const std::string& path, const std::string& text) {
  fs::create_directories(fs::path(path).parent_path());
  std::ofstream(path) << text;
}
std::string csvError(const std::string& text, int fields) {
  const std::string p = tempPath("csv") + ".csv";
  write(p, text);
  try {
    CsvReader r(p, fields);
    int64_t t;
    std::vector<double> v;
    while (r.next(&t, &v)) {
    }
  } catch (const InputError& e) {
    fs::remove(p);
    return e.what();
  }
  fs::remove(p);
  return "";
}
int run(const std::string& args) {
  const std::string cmd = std::string(TROCAR_BIN_DIR) + "/trocar " + args + " >/dev/null 2>&1";
  const int rc = std::system(cmd.c_str());
  return WIFEXITED(rc) ? WEXITSTATUS(rc) : -1;
}
}  // namespace

TEST(Csv, ReadsRowsAndSkipsComments) {
  const std::string p = tempPath("ok") + ".csv";
  write(p, "#timestamp [ns],a,b\n10,1.5,2\r\n\n20, -3e-2 ,4\n");
  CsvReader r(p, 3);
  int64_t t;
  std::vector<double> v;
  ASSERT_TRUE(r.next(&t, &v));
  EXPECT_EQ(t, 10);
  EXPECT_EQ(v, (std::vector<double>{1.5, 2}));
  ASSERT_TRUE(r.next(&t, &v));
  EXPECT_EQ(t, 20);
  EXPECT_DOUBLE_EQ(v[0], -0.03);
  EXPECT_FALSE(r.next(&t, &v));
  fs::remove(p);
}

TEST(Csv, MalformedLinesNameFileAndLine) {
  std::string e = csvError("#h\n10,1,2\n20,1\n", 3);
  EXPECT_NE(e.find(".csv:3: expected 3 fields, found 2"), std::string::npos) << e;
  e = csvError("10,1,2\n20,x,2\n", 3);
  EXPECT_NE(e.find(".csv:2: field 2 'x' is not a number"), std::string::npos) << e;
  e = csvError("10,1,2\n10,1,2\n", 3);
  EXPECT_NE(e.find(".csv:2: timestamp 10 does not increase"), std::string::npos) << e;
  e = csvError("10,1,2\n20,nan,2\n", 3);
  EXPECT_NE(e.find(".csv:2: field 2 is not finite"), std::string::npos) << e;
  e = csvError("1.5,1,2\n", 3);
  EXPECT_NE(e.find("timestamp [ns]) '1.5' is not an integer"), std::string::npos) << e;
}

TEST(Calibration, RoundTripsAndRejectsBadFields) {
  SequenceCalibration c;
  c.rig.cam0 = PinholeRadtan::fromHorizontalFov(640, 360, 1.3);
  c.rig.cam0.k1 = -0.2;
  c.rig.cam1 = c.rig.cam0;
  c.rig.T_c0_c1 =
      SE3d(SO3d::exp(Eigen::Vector3d(0.001, 0.002, 0.0)), Eigen::Vector3d(0.0045, 0, 0));
  c.constraint = TrocarConstraint::oblique(0.5, Eigen::Vector3d(0.002, 0, 0));
  ImuCalibration imu;
  imu.T_c_i = SE3d(SO3d::exp(Eigen::Vector3d(1.0, 0.2, -0.3)), Eigen::Vector3d(0.03, 0, -0.3));
  imu.time_offset_ns = 166'000'000;
  imu.intrinsics.b_a = Eigen::Vector3d(0.1, 0.2, 0.3);
  imu.intrinsics.d_m = 0.97;
  c.imus.push_back(imu);
  const std::string p = tempPath("calib") + ".yaml";
  writeCalibration(p, c);
  const SequenceCalibration r = readCalibration(p);
  EXPECT_DOUBLE_EQ(r.rig.cam0.fx, c.rig.cam0.fx);
  EXPECT_DOUBLE_EQ(r.rig.cam0.k1, -0.2);
  EXPECT_LT((r.rig.T_c0_c1.matrix() - c.rig.T_c0_c1.matrix()).norm(), 1e-12);
  EXPECT_LT((r.constraint.d_c() - c.constraint.d_c()).norm(), 1e-12);
  EXPECT_LT((r.imus[0].T_c_i.matrix() - imu.T_c_i.matrix()).norm(), 1e-12);
  EXPECT_EQ(r.imus[0].time_offset_ns, 166'000'000);
  EXPECT_DOUBLE_EQ(r.imus[0].intrinsics.d_m, 0.97);
  // A bad field names the file, line and key.
  std::ifstream in(p);
  std::string text((std::istreambuf_iterator<char>(in)), std::istreambuf_iterator<char>());
  const auto pos = text.find("camera_rate_hz: ");
  text.replace(pos, text.find('\n', pos) - pos, "camera_rate_hz: fast");
  write(p, text);
  try {
    readCalibration(p);
    FAIL();
  } catch (const InputError& e) {
    EXPECT_NE(std::string(e.what()).find(p + ":"), std::string::npos) << e.what();
    EXPECT_NE(std::string(e.what()).find("camera_rate_hz"), std::string::npos) << e.what();
  }
  EXPECT_THROW(readCalibration(p + ".missing"), InputError);
  fs::remove(p);
}

TEST(EurocReader, MissingCalibrationAndBrokenRowsAreClearErrors) {
  const std::string d = tempPath("seq");
  const auto sc = loadScenario(
      "sweep", {"duration_s=0.3", "camera.width=96", "camera.height=64", "scene.texture_size=64"});
  simulateToEuroc(sc, d, false);
  {
    EurocReader ok(d);
    SequenceEvent e;
    int n = 0;
    while (ok.next(&e)) ++n;
    EXPECT_GT(n, 100);
  }
  // A malformed IMU row.
  const std::string imu = d + "/mav0/imu0/data.csv";
  std::ifstream in(imu);
  std::string text((std::istreambuf_iterator<char>(in)), std::istreambuf_iterator<char>());
  in.close();
  const auto third = text.find('\n', text.find('\n', text.find('\n') + 1) + 1);
  text.insert(third + 1, "123,garbage\n");
  write(imu, text);
  try {
    EurocReader r(d);
    SequenceEvent e;
    while (r.next(&e)) {
    }
    FAIL() << "no error";
  } catch (const InputError& e) {
    EXPECT_NE(std::string(e.what()).find("imu0/data.csv:4"), std::string::npos) << e.what();
  }
  fs::remove(d + "/mav0/trocar.yaml");
  try {
    EurocReader r(d);
    FAIL();
  } catch (const InputError& e) {
    EXPECT_NE(std::string(e.what()).find("missing calibration"), std::string::npos) << e.what();
  }
  fs::remove_all(d);
}

TEST(Cli, BadInputExitsTwoAndWritesNothing) {
  const std::string out = tempPath("cli");
  EXPECT_EQ(run("simulate --scenario nope --out " + out), 2);
  EXPECT_EQ(run("simulate --scenario sweep --set camera.widht=3 --out " + out), 2);
  EXPECT_EQ(run("simulate --scenario sweep --resolution 640by480 --out " + out), 2);
  EXPECT_EQ(run("simulate --scenario sweep --seconds -1 --out " + out), 2);
  EXPECT_EQ(run("simulate --bogus"), 2);
  EXPECT_EQ(run("frobnicate"), 2);
  EXPECT_EQ(run("info " + out), 2);
  EXPECT_FALSE(fs::exists(out));
  EXPECT_FALSE(fs::exists(out + ".partial"));
  EXPECT_EQ(run("simulate --scenario sweep --seconds 0.2 --resolution 96x64 --set "
                "scene.texture_size=64 --quiet --out " +
                out),
            0);
  EXPECT_TRUE(fs::exists(out + "/mav0/cam0/data.csv"));
  EXPECT_EQ(run("simulate --scenario sweep --seconds 0.2 --resolution 96x64 --out " + out), 2);
  EXPECT_EQ(run("info --check-images " + out), 0);
  // replay and study: bad input exits 2, a good run 0 with both outputs in place.
  EXPECT_EQ(run("replay " + out + ".nope --out " + out + "/t.tum"), 2);
  EXPECT_EQ(run("replay " + out + " --variant V9 --out " + out + "/t.tum"), 2);
  EXPECT_EQ(run("replay " + out), 2);
  EXPECT_EQ(run("replay " + out + " --variant V3 --quiet --out " + out + "/t.tum"), 0);
  EXPECT_TRUE(fs::exists(out + "/t.tum"));
  EXPECT_TRUE(fs::exists(out + "/t.status.csv"));
  EXPECT_EQ(run("study variants --scenario nope --out " + out + "/study"), 2);
  EXPECT_EQ(run("study frobnicate"), 2);
  fs::remove_all(out);
}
