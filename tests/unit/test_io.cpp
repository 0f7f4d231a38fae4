// The streaming reader refuses bad input with the file and line, and the CLI exits 2 leaving
// nothing that looks complete.
#include <gtest/gtest.h>
#include <sys/stat.h>

#include <algorithm>
#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <stdexcept>
#include <utility>
#include <vector>

#include <opencv2/imgcodecs.hpp>

#include "core/io/calibration.h"
#include "core/io/csv.h"
#include "core/io/euroc.h"
#include "core/io/frame_decoder.h"
#include "core/io/png_writer.h"
#include "core/sim/export.h"
#include "core/util/error.h"
#include "tests/unit/run_command.h"

namespace fs = std::filesystem;
using namespace trocar;

namespace {
// Removed first: a run long gone with the same pid may have left it (a shared /tmp).
std::string tempPath(const std::string& name) {
  const fs::path p =
      fs::temp_directory_path() / ("trocar-io-" + name + "-" + std::to_string(::getpid()));
  fs::remove_all(p);
  fs::remove(p.string() + ".csv");
  fs::remove(p.string() + ".yaml");
  return p.string();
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
  const Eigen::Matrix3d Q = SO3d::exp(Eigen::Vector3d(0.2, 0.5, -0.1)).matrix();
  imu.intrinsics.mag_soft_iron =
      Q * Eigen::Vector3d(0.9, 1.0, 1 / 0.9).asDiagonal() * Q.transpose();
  c.imus.push_back(imu);
  c.T_c_m = SE3d(SO3d::exp(Eigen::Vector3d(0.3, -0.2, 0.7)), Eigen::Vector3d(0.03, -0.02, 0.12));
  const std::string p = tempPath("calib") + ".yaml";
  writeCalibration(p, c);
  const SequenceCalibration r = readCalibration(p);
  EXPECT_LT((r.T_c_m.matrix() - c.T_c_m.matrix()).norm(), 1e-12);
  EXPECT_DOUBLE_EQ(r.rig.cam0.fx, c.rig.cam0.fx);
  EXPECT_DOUBLE_EQ(r.rig.cam0.k1, -0.2);
  EXPECT_LT((r.rig.T_c0_c1.matrix() - c.rig.T_c0_c1.matrix()).norm(), 1e-12);
  EXPECT_LT((r.constraint.d_c() - c.constraint.d_c()).norm(), 1e-12);
  EXPECT_LT((r.imus[0].T_c_i.matrix() - imu.T_c_i.matrix()).norm(), 1e-12);
  EXPECT_EQ(r.imus[0].time_offset_ns, 166'000'000);
  EXPECT_DOUBLE_EQ(r.imus[0].intrinsics.d_m, 0.97);
  EXPECT_LT((r.imus[0].intrinsics.mag_soft_iron - imu.intrinsics.mag_soft_iron).norm(), 1e-12);
  EXPECT_LT((r.imus[0].intrinsics.correctMag(Eigen::Vector3d(20, -30, 10)) -
             imu.intrinsics.correctMag(Eigen::Vector3d(20, -30, 10)))
                .norm(),
            1e-9);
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

namespace {

// A calibration whose emitted text is predictable, so a test can change one value in it.
SequenceCalibration plainCalibration() {
  SequenceCalibration c;
  PinholeRadtan& k = c.rig.cam0;
  k.width = 640, k.height = 360, k.fx = k.fy = 500, k.cx = 320, k.cy = 180, k.k1 = -0.25;
  k.finalize();
  c.rig.cam1 = k;
  c.rig.T_c0_c1 = SE3d(SO3d(), Eigen::Vector3d(0.5, 0, 0));
  c.imus.emplace_back();
  c.imus[0].time_offset_ns = 166'000'000;
  return c;
}

// plainCalibration() written with `from` replaced by `to`: the error reading it ("" if none).
std::string calibrationErrorWith(const std::string& from, const std::string& to) {
  const std::string p = tempPath("strict") + ".yaml";
  writeCalibration(p, plainCalibration());
  std::ifstream in(p);
  std::string text((std::istreambuf_iterator<char>(in)), std::istreambuf_iterator<char>());
  const size_t at = text.find(from);
  if (at == std::string::npos) return "test error: '" + from + "' not in\n" + text;
  text.replace(at, from.size(), to);
  write(p, text);
  std::string e;
  try {
    readCalibration(p);
  } catch (const InputError& x) {
    e = x.what();
  }
  fs::remove(p);
  return e;
}

}  // namespace

// As strict as trocard's configuration: every refusal names file, line and key.
TEST(Calibration, UnknownDuplicateAndMalformedKeysAreRefused) {
  const auto has = [](const std::string& e, const std::string& part) {
    return e.find(part) != std::string::npos;
  };
  EXPECT_EQ(calibrationErrorWith("camera_rate_hz: 60", "camera_rate_hz: 60"), "");
  std::string e = calibrationErrorWith("camera_rate_hz: 60", "camera_rate_hz: 60\ncolour: blue");
  EXPECT_TRUE(has(e, ".yaml:4: colour: unknown key")) << e;
  e = calibrationErrorWith("camera_rate_hz: 60", "camera_rate_hz: 60\ncamera_rate_hz: 30");
  EXPECT_TRUE(has(e, ".yaml:4: camera_rate_hz: duplicate key")) << e;
  e = calibrationErrorWith("    rate_hz: 220", "    rate_hz: 220\n    rate_hx: 200");
  EXPECT_TRUE(has(e, "imus[0].rate_hx: unknown key")) << e;
  e = calibrationErrorWith("  intrinsics: [500", "  focal: 1\n  intrinsics: [500");
  EXPECT_TRUE(has(e, "cam0.focal: unknown key")) << e;
  e = calibrationErrorWith("format: trocar-calibration-1", "format: trocar-calibration-2");
  EXPECT_TRUE(has(e, ".yaml:2: format: expected trocar-calibration-1")) << e;
  e = calibrationErrorWith("format: trocar-calibration-1\n", "");
  EXPECT_TRUE(has(e, "format: missing")) << e;
  e = calibrationErrorWith("camera_rate_hz: 60", "camera_rate_hz: \"60\"");
  EXPECT_TRUE(has(e, ".yaml:3: camera_rate_hz: expected a number")) << e;
  e = calibrationErrorWith("T_c0_c1:\n  - [1, 0, 0, 0.5]", "T_c0_c1:\n  - [1, x, 0, 0.5]");
  EXPECT_TRUE(has(e, "T_c0_c1: expected a number, got 'x'")) << e;
  e = calibrationErrorWith("mag_noise_ut: 0.40000000000000002",
                           "mag_noise_ut: 0.4\n---\nformat: other");
  EXPECT_TRUE(has(e, "a second document")) << e;
}

TEST(Calibration, ValuesOutsideSaneRangesAreRefused) {
  const auto refused = [](const std::string& from, const std::string& to, const std::string& part) {
    const std::string e = calibrationErrorWith(from, to);
    return e.find(part) != std::string::npos && e.find(".yaml:") != std::string::npos
               ? std::string()
               : "'" + to + "' gave '" + e + "', expected '" + part + "'";
  };
  EXPECT_EQ(refused("T_c0_c1:\n  - [1,", "T_c0_c1:\n  - [.nan,", "T_c0_c1: must be finite"), "");
  EXPECT_EQ(refused("  - [0, 1, 0, 0]", "  - [0, 2, 0, 0]", "T_c0_c1: rotation part"), "");
  EXPECT_EQ(refused("  - [0, 0, 0, 1]", "  - [0, 0, 1, 1]", "T_c0_c1: last row"), "");
  EXPECT_EQ(refused("intrinsics: [500,", "intrinsics: [1e300,", "cam0.intrinsics: focal"), "");
  EXPECT_EQ(refused("500, 320, 180]", "500, 320, 1e6]", "cam0.intrinsics: principal point"), "");
  EXPECT_EQ(refused("[-0.25,", "[1e30,", "cam0.distortion_k1_k2_p1_p2_k3: must be within"), "");
  EXPECT_EQ(refused("resolution: [640,", "resolution: [640.5,", "cam0.resolution: expected"), "");
  EXPECT_EQ(refused("resolution: [640,", "resolution: [1000000,", "cam0.resolution: out of"), "");
  EXPECT_EQ(refused("gyro_noise_density: 0.00012", "gyro_noise_density: -0.00012",
                    "imus[0].gyro_noise_density: out of range"),
            "");
  EXPECT_EQ(refused("time_offset_ns: 166000000", "time_offset_ns: 9223372036854775807",
                    "imus[0].time_offset_ns: out of range"),
            "");
  EXPECT_EQ(refused("time_offset_ns: 166000000", "time_offset_ns: 1.5e8",
                    "imus[0].time_offset_ns: expected an integer"),
            "");
  EXPECT_EQ(refused("ir_time_offset_ns: 0", "ir_time_offset_ns: -3600000000001",
                    "ir_time_offset_ns: out of range"),
            "");
  EXPECT_EQ(refused("camera_rate_hz: 60", "camera_rate_hz: 1e300", "camera_rate_hz: out of"), "");
  EXPECT_EQ(refused("g_w: [0, 0, -9.81", "g_w: [0, 0, -98.1", "g_w: "), "");
  EXPECT_EQ(refused("d_a: 1", "d_a: 1e9", "imus[0].d_a: out of range"), "");
  EXPECT_EQ(refused("b_g: [0,", "b_g: [1e9,", "imus[0].b_g: "), "");
  const std::string soft = "d_m: 1\n    mag_soft_iron: ";
  EXPECT_EQ(refused("d_m: 1\n", soft + "[1, 0.1, 0, 0, 1, 0, 0, 0, 1]\n",
                    "imus[0].mag_soft_iron: not symmetric"),
            "");
  EXPECT_EQ(refused("d_m: 1\n", soft + "[2, 0, 0, 0, 1, 0, 0, 0, 1]\n",
                    "imus[0].mag_soft_iron: its determinant must be 1"),
            "");
  EXPECT_EQ(refused("d_m: 1\n", soft + "[2, 0, 0, 0, 1.25, 0, 0, 0, 0.4]\n",
                    "imus[0].mag_soft_iron: its axes"),
            "");
  EXPECT_EQ(
      refused("d_m: 1\n", soft + "[1, 0, 0]\n", "imus[0].mag_soft_iron: expected a list of 9"), "");
}

// The strict reader still takes what we write: the simulator's calibration and its Kalibr
// camchain, and a bare rig calibration (no IMU) as trocard's live tests write it.
TEST(Calibration, WhatTheSimulatorWritesStillLoads) {
  const std::string d = tempPath("simcal");
  const auto sc = loadScenario(
      "sweep", {"duration_s=0.1", "camera.width=96", "camera.height=64", "scene.texture_size=64"});
  simulateToEuroc(sc, d, true);
  EXPECT_EQ(readCalibration(d + "/mav0/trocar.yaml").imus.size(), 2u);
  EXPECT_EQ(readRigCalibration(d + "/mav0/trocar.yaml").imus.size(), 2u);
  const SequenceCalibration k = readRigCalibration(d + "/camchain-imucam.yaml");
  EXPECT_EQ(k.rig.cam0.width, 96);
  SequenceCalibration rig;
  rig.rig.cam0.width = rig.rig.cam1.width = 320;
  rig.rig.cam0.height = rig.rig.cam1.height = 180;
  rig.rig.cam0.fx = rig.rig.cam0.fy = rig.rig.cam1.fx = rig.rig.cam1.fy = 256;
  writeCalibration(d + "/rig.yaml", rig);
  EXPECT_EQ(readRigCalibration(d + "/rig.yaml").rig.cam0.width, 320);
  // A Kalibr camchain gets the same ranges.
  std::ifstream in(d + "/camchain-imucam.yaml");
  std::string text((std::istreambuf_iterator<char>(in)), std::istreambuf_iterator<char>());
  const size_t fx = text.find("intrinsics: [") + 13;
  text.replace(fx, text.find(',', fx) - fx, "1e300");
  write(d + "/bad-chain.yaml", text);
  try {
    readRigCalibration(d + "/bad-chain.yaml");
    ADD_FAILURE() << "fx = 1e300 accepted";
  } catch (const InputError& e) {
    EXPECT_NE(std::string(e.what()).find("cam0.intrinsics: focal"), std::string::npos) << e.what();
  }
  fs::remove_all(d);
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
  // A FIFO in its place is refused at once (it used to block the reader, and trocard's start,
  // until something wrote to it).
  ASSERT_EQ(mkfifo((d + "/mav0/trocar.yaml").c_str(), 0600), 0);
  try {
    EurocReader r(d);
    FAIL();
  } catch (const InputError& e) {
    EXPECT_NE(std::string(e.what()).find("not a regular file"), std::string::npos) << e.what();
  }
  fs::remove_all(d);
}

namespace {
void simulateTiny(const std::string& dir) {
  simulateToEuroc(loadScenario("sweep", {"duration_s=0.3", "camera.width=96", "camera.height=64",
                                         "scene.texture_size=64"}),
                  dir, true);
}

// The frame events of a sequence, in order.
std::vector<SequenceEvent> frameEvents(EurocReader* reader) {
  std::vector<SequenceEvent> frames;
  SequenceEvent e;
  while (reader->next(&e))
    if (e.kind == SequenceEvent::Kind::kFrame) frames.push_back(e);
  return frames;
}

bool samePixels(const ImageU8& a, const ImageU8& b) {
  if (a.width != b.width || a.height != b.height) return false;
  for (int y = 0; y < a.height; ++y)
    if (!std::equal(a.row(y), a.row(y) + a.width, b.row(y))) return false;
  return true;
}
}  // namespace

// Decoded ahead on three workers, the frames come out in the order asked for and as the reader
// loads them on its own; with no workers, take() decodes them itself.
TEST(FrameDecoder, HandsFramesOutInOrderAsTheReaderLoadsThem) {
  const std::string d = tempPath("decode");
  simulateTiny(d);
  EurocReader reader(d);
  const std::vector<SequenceEvent> frames = frameEvents(&reader);
  ASSERT_GE(frames.size(), 10u);
  for (int threads : {3, 0}) {
    FrameDecoder decoder(reader, threads);
    for (const SequenceEvent& e : frames) decoder.request(e);
    EXPECT_EQ(decoder.pending(), frames.size());
    for (const SequenceEvent& e : frames) {
      StereoFrame got, want;
      decoder.take(&got);
      reader.loadFrame(e, &want);
      EXPECT_EQ(got.t_ns, e.t_ns) << threads;
      EXPECT_TRUE(samePixels(got.left, want.left) && samePixels(got.right, want.right))
          << threads << " threads, frame " << e.t_ns;
    }
    EXPECT_EQ(decoder.pending(), 0u);
    StereoFrame none;
    EXPECT_THROW(decoder.take(&none), std::logic_error);
  }
  fs::remove_all(d);
}

// Three frames ahead: the buffers of the frames taken and dropped are decoded into again (a
// fresh buffer per eye cost a page fault per 4 KB), and a frame kept after the decoder is gone
// keeps its pixels.
TEST(FrameDecoder, DecodesIntoTheBuffersOfDroppedFramesAndOutlivesThem) {
  const std::string d = tempPath("decodepool");
  simulateTiny(d);
  EurocReader reader(d);
  const std::vector<SequenceEvent> frames = frameEvents(&reader);
  ASSERT_GE(frames.size(), 10u);
  const size_t ahead = 3;
  size_t allocated = 0;
  StereoFrame kept;
  {
    FrameDecoder decoder(reader, 2);
    for (size_t i = 0; i < ahead; ++i) decoder.request(frames[i]);
    for (size_t i = 0; i < frames.size(); ++i) {
      if (i + ahead < frames.size()) decoder.request(frames[i + ahead]);
      StereoFrame got, want;
      decoder.take(&got);
      reader.loadFrame(frames[i], &want);
      EXPECT_TRUE(samePixels(got.left, want.left) && samePixels(got.right, want.right)) << i;
      if (i + 1 == frames.size()) kept = std::move(got);
    }
    allocated = decoder.buffersAllocated();
  }
  // Live at once: the frames ahead, the one taken, one per worker: 2 x 6 at most.
  EXPECT_LE(allocated, 2 * (ahead + 3)) << "for " << 2 * frames.size() << " eyes";
  StereoFrame want;
  reader.loadFrame(frames.back(), &want);
  EXPECT_TRUE(samePixels(kept.left, want.left) && samePixels(kept.right, want.right));
  fs::remove_all(d);
}

// A broken image half way is that frame's error, naming the file; the frames before it come
// out whole, and the decoder stops with frames still queued behind it (no hang, no crash).
TEST(FrameDecoder, ABrokenImageIsItsFramesErrorAndTheDecoderStopsCleanly) {
  const std::string d = tempPath("decodebad");
  simulateTiny(d);
  EurocReader reader(d);
  const std::vector<SequenceEvent> frames = frameEvents(&reader);
  ASSERT_GE(frames.size(), 10u);
  const size_t bad = frames.size() / 2;
  write(frames[bad].right_path, "not a PNG");
  FrameDecoder decoder(reader, 2);
  for (const SequenceEvent& e : frames) decoder.request(e);
  StereoFrame f;
  for (size_t i = 0; i < bad; ++i) {
    decoder.take(&f);
    EXPECT_EQ(f.t_ns, frames[i].t_ns);
  }
  try {
    decoder.take(&f);
    ADD_FAILURE() << "a broken image was decoded";
  } catch (const InputError& e) {
    EXPECT_NE(std::string(e.what()).find(frames[bad].right_path), std::string::npos) << e.what();
  }
  EXPECT_EQ(decoder.pending(), frames.size() - bad - 1);
  fs::remove_all(d);
}

// The reader decodes in place from one read of the file; OpenCV's own imread is the oracle for
// the pixels. A missing, empty, broken or wrongly sized image is an error naming its file.
TEST(EurocReader, LoadsFramesAsImreadDoesAndNamesEveryBadImage) {
  const std::string d = tempPath("loadframe");
  simulateTiny(d);
  EurocReader reader(d);
  const std::vector<SequenceEvent> frames = frameEvents(&reader);
  ASSERT_GE(frames.size(), 4u);
  StereoFrame f;
  for (int i = 0; i < 2; ++i) {  // twice into the same frame: its storage is reused
    reader.loadFrame(frames[i], &f);
    const cv::Mat want = cv::imread(frames[i].right_path, cv::IMREAD_GRAYSCALE);
    ASSERT_EQ(f.right.width, want.cols);
    ASSERT_EQ(f.right.height, want.rows);
    for (int y = 0; y < want.rows; ++y)
      ASSERT_TRUE(
          std::equal(want.ptr<uint8_t>(y), want.ptr<uint8_t>(y) + want.cols, f.right.row(y)))
          << "row " << y;
  }
  auto error = [&](const SequenceEvent& e) -> std::string {
    try {
      StereoFrame g;
      reader.loadFrame(e, &g);
    } catch (const InputError& err) {
      return err.what();
    }
    return "";
  };
  write(frames[0].left_path, "");
  write(frames[1].left_path, "\x89PNG but no more");
  cv::imwrite(frames[2].left_path, cv::Mat(10, 12, CV_8UC1, cv::Scalar(7)));
  fs::remove(frames[3].right_path);
  for (int i = 0; i < 4; ++i) {
    const std::string& bad = i == 3 ? frames[i].right_path : frames[i].left_path;
    EXPECT_NE(error(frames[i]).find(bad), std::string::npos) << i << ": " << error(frames[i]);
  }
  EXPECT_NE(error(frames[2]).find("image is 12x10, calibration says 96x64"), std::string::npos)
      << error(frames[2]);
  fs::remove_all(d);
}

// The IR rows are the tracker's pose of its marker; the reader hands out the camera's, which
// (without the tracker's noise) is the ground truth at the pose's true time. A file without
// T_c_m (before the marker) reads as identity.
TEST(EurocReader, IrRowsAreTheMarkersPoseAndComeOutAsTheCamerasOwn) {
  const std::string d = tempPath("marker");
  simulateToEuroc(loadScenario("sweep", {"duration_s=1.0", "camera.width=96", "camera.height=64",
                                         "scene.texture_size=64", "ir.noise_m=0", "ir.noise_rad=0",
                                         "ir.marker_position_m=[0.03,-0.02,0.12]",
                                         "ir.marker_rpy_deg=[20,-10,45]"}),
                  d, false);
  EurocReader reader(d);
  const SequenceCalibration& c = reader.calibration();
  ASSERT_GT(c.T_c_m.translation().norm(), 0.1);
  GroundTruthSample g;
  std::vector<GroundTruthSample> gt;
  while (reader.nextGroundTruth(&g)) gt.push_back(g);
  ASSERT_GE(gt.size(), 55u);  // 60 Hz
  SequenceEvent e;
  int checked = 0;
  while (reader.next(&e)) {
    if (e.kind != SequenceEvent::Kind::kIr) continue;
    const int64_t t = e.ir.t_ns - c.ir_time_offset_ns;
    for (const GroundTruthSample& s : gt) {
      if (s.t_ns != t) continue;
      EXPECT_LT((e.ir.T_w_c.translation() - s.T_w_c0.translation()).norm(), 1e-9);
      EXPECT_LT((e.ir.T_w_c.so3().inverse() * s.T_w_c0.so3()).log().norm(), 1e-9);
      ++checked;
    }
  }
  EXPECT_GT(checked, 0) << "no IR pose at a ground-truth stamp";
  // The raw row is the marker's: 12 cm from the camera.
  CsvReader raw(d + "/mav0/ir0/data.csv", 8);
  int64_t t = 0;
  std::vector<double> v;
  ASSERT_TRUE(raw.next(&t, &v));
  const Eigen::Vector3d p_marker(v[0], v[1], v[2]);
  bool found = false;
  for (const GroundTruthSample& s : gt) {
    if (s.t_ns != t - c.ir_time_offset_ns) continue;
    EXPECT_NEAR((p_marker - s.T_w_c0.translation()).norm(), c.T_c_m.translation().norm(), 1e-9);
    found = true;
  }
  EXPECT_TRUE(found);
  // Without the key, identity.
  SequenceCalibration none = c;
  none.T_c_m = SE3d();
  const std::string p = d + "/none.yaml";
  writeCalibration(p, none);
  std::ifstream in(p);
  std::string text((std::istreambuf_iterator<char>(in)), std::istreambuf_iterator<char>());
  const size_t at = text.find("T_c_m:");
  ASSERT_NE(at, std::string::npos);
  text.erase(at, text.find("imus:") - at);
  write(p, text);
  EXPECT_TRUE(readCalibration(p).T_c_m.matrix().isIdentity(0));
  fs::remove_all(d);
}

// Written on two workers (or on the caller with none), every image reads back as it was
// given, whatever order the workers finished in; the caller's next image into the same
// ImageU8 gets a buffer of its own while a queued one is shared.
TEST(PngWriter, WritesEveryImageAsGivenFromWorkers) {
  const std::string d = tempPath("png");
  fs::create_directories(d);
  for (int threads : {2, 0}) {
    PngWriter w(threads, 3);
    ImageU8 img;
    for (int i = 0; i < 12; ++i) {
      img.allocate(64, 48);
      for (int y = 0; y < img.height; ++y)
        for (int x = 0; x < img.width; ++x) img.row(y)[x] = static_cast<uint8_t>(x * 3 + y * i);
      w.write(img, d + "/" + std::to_string(i) + ".png");
    }
    const uint64_t written = w.finish();
    uint64_t bytes = 0;
    for (int i = 0; i < 12; ++i) bytes += fs::file_size(d + "/" + std::to_string(i) + ".png");
    EXPECT_EQ(written, bytes) << threads;
    for (int i = 0; i < 12; ++i) {
      const cv::Mat m = cv::imread(d + "/" + std::to_string(i) + ".png", cv::IMREAD_UNCHANGED);
      ASSERT_EQ(m.type(), CV_8UC1);
      ASSERT_EQ(m.cols, 64);
      for (int y = 0; y < m.rows; ++y)
        for (int x = 0; x < m.cols; ++x)
          ASSERT_EQ(m.at<uint8_t>(y, x), static_cast<uint8_t>(x * 3 + y * i)) << i;
    }
  }
  fs::remove_all(d);
}

// A file that cannot be written is an error naming it, at the next write or at finish().
TEST(PngWriter, AFailedWriteIsReportedNamingTheFile) {
  const std::string bad = tempPath("png-missing-dir") + "/no/such/dir/a.png";
  for (int threads : {2, 0}) {
    PngWriter w(threads, 2);
    ImageU8 img;
    img.allocate(16, 16);
    std::fill_n(img.data, 16 * 16, uint8_t{7});
    try {
      w.write(img, bad);
      w.finish();
      ADD_FAILURE() << "a write into a missing directory succeeded";
    } catch (const InputError& e) {
      EXPECT_NE(std::string(e.what()).find(bad), std::string::npos) << e.what();
    }
    EXPECT_THROW(w.write(img, bad), InputError) << threads;
  }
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

namespace {
// A simulated sequence in `out` for the replay tests below.
void simulateSmall(const std::string& out) {
  fs::remove_all(out);
  ASSERT_EQ(run("simulate --scenario sweep --seconds 0.3 --resolution 96x64 --set "
                "scene.texture_size=64 --quiet --out " +
                out),
            0);
}
}  // namespace

TEST(Cli, ReplayOfASequenceWithoutFramesIsAnError) {
  const std::string out = tempPath("noframes");
  simulateSmall(out);
  write(out + "/mav0/cam0/data.csv", "#timestamp [ns],filename\n");
  write(out + "/mav0/cam1/data.csv", "#timestamp [ns],filename\n");
  EXPECT_EQ(run("replay " + out + " --quiet --out " + out + "/t.tum"), 2);
  try {
    EurocReader r(out);
    ADD_FAILURE() << "a sequence without frames was read";
  } catch (const InputError& e) {
    EXPECT_NE(std::string(e.what()).find("cam0/data.csv: no frames"), std::string::npos)
        << e.what();
  }
  EXPECT_FALSE(fs::exists(out + "/t.tum"));
  fs::remove_all(out);
}

TEST(Cli, AFailedReplayLeavesNoPartialFiles) {
  const std::string out = tempPath("replayfail");
  simulateSmall(out);
  // An image missing half way: the replay fails after it has started writing.
  std::vector<fs::path> images;
  for (const auto& e : fs::directory_iterator(out + "/mav0/cam1/data")) images.push_back(e.path());
  ASSERT_GT(images.size(), 4u);
  std::sort(images.begin(), images.end());
  fs::remove(images[images.size() / 2]);
  EXPECT_EQ(run("replay " + out + " --quiet --out " + out + "/t.tum"), 2);
  for (const char* f : {"/t.tum", "/t.tum.partial", "/t.status.csv", "/t.status.csv.partial"})
    EXPECT_FALSE(fs::exists(out + f)) << f;
  // An output that is a directory is refused before the run.
  EXPECT_EQ(run("replay " + out + " --quiet --out " + out + "/mav0"), 2);
  EXPECT_FALSE(fs::exists(out + "/mav0.partial"));
  fs::remove_all(out);
}

// --config (odometry options) is read as strictly as trocard's file: a FIFO (YAML::LoadFile
// blocked on it for ever), a directory and a second YAML document (silently dropped) are
// refused before anything runs, with one line naming the file; exit 2 as other bad input.
// The windowed optimisation's keys are checked as strictly by trocar as by trocard: exit 2
// naming file, line and key, and nothing written.
TEST(Cli, ReplayRefusesBadOptimisationOptions) {
  const std::string out = tempPath("badwindow");
  simulateSmall(out);
  const std::string cfg = out + "/w.yaml";
  const std::vector<std::pair<std::string, std::string>> cases = {
      {"optimization.var_gyro: 0\n", cfg + ":1: optimization.var_gyro: out of range"},
      {"optimization.gamma: 2\n", cfg + ":1: optimization.gamma: out of range"},
      {"optimization.window: 1\n", cfg + ":1: optimization.window: out of range"},
      {"optimization.window: 3\noptimization.trigger: 4\n",
       cfg + ":2: optimization.trigger: optimization.trigger 4 is above optimization.window 3"}};
  for (const auto& [text, message] : cases) {
    write(cfg, text);
    const CommandResult r =
        runCommand(std::string(TROCAR_BIN_DIR) + "/trocar replay " + out +
                   " --quiet --variant full --out " + out + "/t.tum --config " + cfg);
    EXPECT_EQ(r.code, 2) << text << r.out;
    EXPECT_NE(r.out.find(message), std::string::npos) << r.out;
  }
  EXPECT_FALSE(fs::exists(out + "/t.tum"));
  fs::remove_all(out);
}

// --variant full takes the optimisation's keys from --config as they are: it once reset
// optimization.adaptive_weights to false, so a file that asked for them ran the fixed weights.
TEST(Cli, ReplayFullKeepsTheAdaptiveWeightsOfItsConfig) {
  const std::string out = tempPath("adaptivecfg");
  simulateSmall(out);
  const std::string cfg = out + "/w.yaml";
  write(cfg, "optimization.adaptive_weights: true\n");
  const std::string replay = std::string(TROCAR_BIN_DIR) + "/trocar replay " + out +
                             " --variant full --out " + out + "/t.tum";
  const CommandResult with = runCommand(replay + " --config " + cfg);
  ASSERT_EQ(with.code, 0) << with.out;
  EXPECT_NE(with.out.find("replay full-adaptive:"), std::string::npos) << with.out;
  const CommandResult without = runCommand(replay);
  ASSERT_EQ(without.code, 0) << without.out;
  EXPECT_NE(without.out.find("replay full:"), std::string::npos) << without.out;
  fs::remove_all(out);
}

TEST(Cli, ReplayAndStudyRefuseAConfigThatIsNotOneDocumentInARegularFile) {
  const std::string out = tempPath("badconfig");
  simulateSmall(out);
  const std::string fifo = out + "/fifo.yaml", dir = out + "/dir.yaml", two = out + "/two.yaml";
  ASSERT_EQ(mkfifo(fifo.c_str(), 0600), 0);
  fs::create_directories(dir);
  write(two, "lk.window: 21\n---\nlk.window: 9\n");
  const std::vector<std::pair<std::string, std::string>> cases = {
      {fifo, fifo + ": not a regular file"},
      {dir, dir + ": is a directory"},
      {two, two + ":3: a second YAML document"}};
  for (const auto& [path, message] : cases) {
    for (const std::string& args :
         {"replay " + out + " --quiet --out " + out + "/t.tum --config " + path,
          "study variants --seconds 0.3 --resolution 96x64 --quiet --out " + out +
              "/study --config " + path}) {
      // The timeout stands in for the hang on the FIFO.
      const CommandResult r =
          runCommand("timeout -s KILL 30 " + std::string(TROCAR_BIN_DIR) + "/trocar " + args);
      EXPECT_EQ(r.code, 2) << args << ": " << r.out;
      EXPECT_NE(r.out.find(message), std::string::npos) << args << ": " << r.out;
      EXPECT_EQ(std::count(r.out.begin(), r.out.end(), '\n'), 1) << r.out;
    }
  }
  EXPECT_FALSE(fs::exists(out + "/t.tum"));
  EXPECT_FALSE(fs::exists(out + "/study"));
  // The same options in one document of a regular file are taken.
  write(two, "lk.window: 21\n");
  EXPECT_EQ(run("replay " + out + " --quiet --out " + out + "/t.tum --config " + two), 0);
  fs::remove_all(out);
}
