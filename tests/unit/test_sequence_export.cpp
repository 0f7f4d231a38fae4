// trocar export --synced: the copy for systems that read the EuRoC and Kalibr files alone.
#include <gtest/gtest.h>

#include <filesystem>
#include <fstream>
#include <sstream>

#include "core/io/calibration.h"
#include "core/io/csv.h"
#include "core/io/sequence_export.h"
#include "core/odometry/replay.h"
#include "core/sim/export.h"
#include "core/sim/scenario.h"
#include "core/util/error.h"
#include "tests/unit/run_command.h"
#include "tests/unit/temp_dirs.h"

using namespace trocar;
namespace fs = std::filesystem;

namespace {
std::string slurp(const fs::path& p) {
  std::ifstream f(p);
  std::stringstream s;
  s << f.rdbuf();
  return s.str();
}

struct Rows {
  std::vector<int64_t> t;
  std::vector<std::vector<double>> v;
};
Rows rows(const fs::path& csv) {
  Rows r;
  CsvReader in(csv.string(), 2, 20);
  int64_t t = 0;
  std::vector<double> v;
  while (in.next(&t, &v)) r.t.push_back(t), r.v.push_back(v);
  return r;
}

// One 3 s sweep at 320x180 for every test here, and its export.
struct Fixture {
  fs::path dir, seq, out;
  ExportSummary summary;
};
const Fixture& fixture() {
  static const Fixture f = [] {
    Fixture x;
    x.dir = test::TempDirs::make("export");
    x.seq = x.dir / "seq";
    x.out = x.dir / "synced";
    Scenario sc =
        loadScenario("sweep", {"camera.width=320", "camera.height=180", "seed=9", "duration_s=3"});
    simulateToEuroc(sc, x.seq.string(), false);
    x.summary = exportSequence(x.seq.string(), x.out.string(), ExportOptions{});
    return x;
  }();
  return f;
}
}  // namespace

// Every IMU, magnetometer and IR stamp is moved back by its offset, and the readings have the
// calibration taken out, exactly as the odometry takes it out (ImuIntrinsics::correct*).
TEST(SequenceExport, StampsOnTheCamerasClockAndReadingsCorrected) {
  const Fixture& f = fixture();
  const SequenceCalibration in = readCalibration((f.seq / "mav0/trocar.yaml").string());
  const SequenceCalibration out = readCalibration((f.out / "mav0/trocar.yaml").string());
  ASSERT_EQ(in.imus.size(), 2u);
  ASSERT_NE(in.imus[0].time_offset_ns, 0);
  ASSERT_NE(in.ir_time_offset_ns, 0);
  ASSERT_NE(in.imus[1].intrinsics.d_a, 1.0);
  EXPECT_EQ(out.ir_time_offset_ns, 0);
  for (size_t k = 0; k < 2; ++k) {
    const ImuCalibration &a = in.imus[k], &b = out.imus[k];
    EXPECT_EQ(b.time_offset_ns, 0);
    EXPECT_EQ(b.intrinsics.b_g.norm() + b.intrinsics.b_a.norm() + b.intrinsics.b_m.norm(), 0.0);
    EXPECT_EQ(b.intrinsics.d_a, 1.0);
    EXPECT_EQ(b.intrinsics.d_m, 1.0);
    EXPECT_TRUE(b.T_c_i.matrix().isApprox(a.T_c_i.matrix(), 1e-15));
    const std::string n = std::to_string(k);
    const Rows ri = rows(f.seq / ("mav0/imu" + n + "/data.csv"));
    const Rows ro = rows(f.out / ("mav0/imu" + n + "/data.csv"));
    ASSERT_EQ(ri.t.size(), ro.t.size());
    ASSERT_GT(ri.t.size(), 600u);
    for (size_t i = 0; i < ri.t.size(); ++i) {
      ASSERT_EQ(ro.t[i], ri.t[i] - a.time_offset_ns);
      const Eigen::Vector3d w(ri.v[i][0], ri.v[i][1], ri.v[i][2]);
      const Eigen::Vector3d acc(ri.v[i][3], ri.v[i][4], ri.v[i][5]);
      const Eigen::Vector3d w2 = a.intrinsics.correctGyro(w), a2 = a.intrinsics.correctAccel(acc);
      for (int j = 0; j < 3; ++j) {
        ASSERT_EQ(ro.v[i][j], w2[j]);
        ASSERT_EQ(ro.v[i][3 + j], a2[j]);
      }
    }
    const Rows mi = rows(f.seq / ("mav0/mag" + n + "/data.csv"));
    const Rows mo = rows(f.out / ("mav0/mag" + n + "/data.csv"));
    ASSERT_EQ(mi.t.size(), mo.t.size());
    ASSERT_GT(mi.t.size(), 60u);
    const Eigen::Vector3d m0 =
        a.intrinsics.correctMag(Eigen::Vector3d(mi.v[0][0], mi.v[0][1], mi.v[0][2]));
    EXPECT_EQ(mo.t[0], mi.t[0] - a.time_offset_ns);
    EXPECT_EQ(Eigen::Vector3d(mo.v[0][0], mo.v[0][1], mo.v[0][2]), m0);
  }
  const Rows ii = rows(f.seq / "mav0/ir0/data.csv"), io = rows(f.out / "mav0/ir0/data.csv");
  ASSERT_EQ(ii.t.size(), io.t.size());
  ASSERT_GT(ii.t.size(), 40u);
  for (size_t i = 0; i < ii.t.size(); ++i) {
    ASSERT_EQ(io.t[i], ii.t[i] - in.ir_time_offset_ns);
    for (int j = 0; j < 7; ++j) ASSERT_NEAR(io.v[i][j], ii.v[i][j], 1e-15);  // |q| renormalised
  }
  // Frames and ground truth are on the cameras' clock (true time) already.
  EXPECT_EQ(slurp(f.out / "mav0/cam0/data.csv"), slurp(f.seq / "mav0/cam0/data.csv"));
  EXPECT_EQ(f.summary.frames, 180);
  EXPECT_EQ(f.summary.ground_truth, 180);
  const Rows gi = rows(f.seq / "mav0/state_groundtruth_estimate0/data.csv");
  const Rows go = rows(f.out / "mav0/state_groundtruth_estimate0/data.csv");
  ASSERT_EQ(gi.t, go.t);
  for (int j = 0; j < 7; ++j) EXPECT_EQ(go.v[10][j], gi.v[10][j]);
  EXPECT_NEAR(go.v[10][10], gi.v[10][10] - in.imus[0].intrinsics.b_g.x(), 1e-15);
}

// The images are links to the sequence's files, not copies.
TEST(SequenceExport, ImagesAreLinkedNotCopied) {
  const Fixture& f = fixture();
  EXPECT_EQ(f.summary.hard_links + f.summary.symbolic_links, f.summary.frames);
  int checked = 0;
  for (const auto& e : fs::directory_iterator(f.out / "mav0/cam1/data")) {
    const fs::path src = f.seq / "mav0/cam1/data" / e.path().filename();
    EXPECT_TRUE(fs::equivalent(e.path(), src)) << e.path();
    ++checked;
  }
  EXPECT_EQ(checked, 180);
}

// What the Kalibr-style files say is true of each: the sequence's readings are raw (and its
// imu.yaml says so, with the biases and scale), the copy's are calibrated and unshifted.
TEST(SequenceExport, TheKalibrFilesSayWhatTheReadingsAre) {
  const Fixture& f = fixture();
  const std::string raw = slurp(f.seq / "imu.yaml"), synced = slurp(f.out / "imu.yaml");
  EXPECT_NE(raw.find("model: scale-misalignment"), std::string::npos) << raw;
  EXPECT_NE(raw.find("trocar_gyroscope_bias: ["), std::string::npos);
  EXPECT_NE(raw.find("trocar_accelerometer_scale_divisor: "), std::string::npos);
  EXPECT_NE(raw.find("time_offset: 0.166"), std::string::npos);
  EXPECT_EQ(synced.find("trocar_gyroscope_bias"), std::string::npos) << synced;
  EXPECT_EQ(synced.find("model: scale-misalignment"), std::string::npos);
  EXPECT_NE(synced.find("model: calibrated"), std::string::npos);
  EXPECT_NE(synced.find("time_offset: 0\n"), std::string::npos);
  EXPECT_NE(slurp(f.out / "camchain-imucam.yaml").find("timeshift_cam_imu: 0\n"),
            std::string::npos);
}

// trocar, which reads the offsets and the calibration from trocar.yaml, makes the same
// trajectory of either: the export moved what the calibration says, no more. (Not the same
// bytes: the IR poses' quaternions are renormalised on the way, 1e-16.)
TEST(SequenceExport, TheOdometryMakesTheSameTrajectoryOfTheCopy) {
  const Fixture& f = fixture();
  OdometryOptions o;
  o.variant = Variant::kV4;
  o.ir_align_s = 1;  // within the 3 s: the IR poses pair with frames (they come after them here)
  const ReplaySummary a = replaySequence(f.seq.string(), o, (f.dir / "seq.tum").string());
  const ReplaySummary b = replaySequence(f.out.string(), o, (f.dir / "synced.tum").string());
  EXPECT_EQ(a.frames, 180);
  EXPECT_EQ(a.status_counts, b.status_counts);
  auto tum = [](const std::string& path) {
    std::ifstream in(path);
    std::vector<double> v;
    std::string line;
    while (std::getline(in, line)) {
      if (line.empty() || line[0] == '#') continue;
      std::istringstream l(line);
      for (double x; l >> x;) v.push_back(x);
    }
    return v;
  };
  const std::vector<double> ta = tum(a.tum_path), tb = tum(b.tum_path);
  ASSERT_EQ(ta.size(), tb.size());
  ASSERT_EQ(ta.size(), 180u * 8);
  double worst = 0;
  for (size_t i = 0; i < ta.size(); ++i) worst = std::max(worst, std::abs(ta[i] - tb[i]));
  EXPECT_LT(worst, 1e-12);
}

TEST(SequenceExport, BadInputIsAClearErrorAndLeavesNothing) {
  const Fixture& f = fixture();
  auto error = [](const std::string& in, const std::string& out) -> std::string {
    try {
      exportSequence(in, out, ExportOptions{});
    } catch (const InputError& e) {
      return e.what();
    }
    return "no error";
  };
  EXPECT_NE(error(f.seq.string(), f.out.string()).find("exists"), std::string::npos);
  EXPECT_NE(error(f.seq.string(), f.seq.string()).find("is the sequence being exported"),
            std::string::npos);
  const std::string missing = (f.dir / "nowhere").string();
  EXPECT_NE(error(missing, (f.dir / "x").string()).find(missing), std::string::npos);
  EXPECT_FALSE(fs::exists(f.dir / "x"));
  EXPECT_FALSE(fs::exists(f.dir / "x.partial"));
  const std::string bin = TROCAR_BIN_DIR "/trocar";
  EXPECT_EQ(runCommand(bin + " export " + f.seq.string() + " --out " + (f.dir / "y").string()).code,
            2);  // --synced is required
  const CommandResult ok = runCommand(bin + " export " + f.seq.string() + " --synced --raw --out " +
                                      (f.dir / "y").string());
  EXPECT_EQ(ok.code, 0) << ok.out;
  EXPECT_NE(ok.out.find("180 frames"), std::string::npos) << ok.out;
  // --raw keeps the readings: the biases stay in the calibration, and imu.yaml says so.
  EXPECT_EQ(rows(f.dir / "y/mav0/imu0/data.csv").v, rows(f.seq / "mav0/imu0/data.csv").v);
  EXPECT_NE(slurp(f.dir / "y/imu.yaml").find("trocar_gyroscope_bias"), std::string::npos);
}
