// trocar calibrate import | export: other tools' calibration files into ours (OpenCV
// FileStorage, Kalibr's camera and IMU chains, a ROS camera_info pair) and ours out as Kalibr's.
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <string>
#include <vector>

#include "core/io/calibration.h"
#include "core/io/kalibr.h"
#include "core/util/error.h"
#include "tools/trocar/calibrate.h"

namespace trocar::cli {
namespace {

enum class Kind { kOpenCv, kRosCameraInfo, kYaml };

// OpenCV's FileStorage YAML starts with its own directive; a ROS camera_info has camera_matrix
// and image_width; anything else is for importCalibration to tell.
Kind kindOf(const std::string& path) {
  std::ifstream in(path);
  if (!in) throw InputError(path + ": cannot open");
  std::string first, text, line;
  std::getline(in, first);
  if (first.rfind("%YAML:1.", 0) == 0) return Kind::kOpenCv;
  text = first + "\n";
  while (std::getline(in, line)) text += line + "\n";
  const bool ros = text.find("camera_matrix:") != std::string::npos &&
                   text.find("image_width:") != std::string::npos;
  return ros ? Kind::kRosCameraInfo : Kind::kYaml;
}

int importUsage(bool help) {
  std::fputs(
      "usage: trocar calibrate import FILE [FILE...] --out FILE [--calibration FILE]\n\n"
      "Other tools' calibrations into ours (trocar-calibration-1), in the order given, each\n"
      "replacing what it holds in --calibration's numbers (default: nothing but defaults):\n"
      "  an OpenCV FileStorage file of a stereo calibration (M1 D1 M2 D2 R T, or K1/K2,\n"
      "      cameraMatrix1/2, distCoeffs1/2; image_width/height, else the file's resolution)\n"
      "  a Kalibr camchain (camchain.yaml, camchain-imucam.yaml: the cameras, T_c0_c1, and\n"
      "      imu0's T_c_i and time offset from T_cam_imu and timeshift_cam_imu)\n"
      "  a Kalibr IMU chain (imu.yaml: each board's noise, rate, time offset, pose against imu0)\n"
      "  two ROS camera_info files, left then right (plumb_bob; T_c0_c1 from the\n"
      "      rectification matrices and the right projection's baseline)\n",
      help ? stdout : stderr);
  return help ? 0 : 2;
}

}  // namespace

int calibrateImport(int argc, char** argv) {
  const Args a(argc, argv, 3, {"out", "calibration"}, {"help"});
  if (a.has("help") || a.positional().empty() || !a.has("out")) return importUsage(a.has("help"));
  const std::string out = a.get("out");
  if (std::filesystem::is_directory(out)) throw InputError(out + ": is a directory");
  SequenceCalibration c;
  if (a.has("calibration")) c = readCalibration(a.get("calibration"));
  std::vector<std::string> ros;
  for (const std::string& f : a.positional()) {
    switch (kindOf(f)) {
      case Kind::kOpenCv:
        importOpenCvStereo(f, &c);
        break;
      case Kind::kRosCameraInfo:
        ros.push_back(f);
        if (ros.size() == 2) importRosStereo(ros[0], ros[1], &c), ros.clear();
        break;
      case Kind::kYaml:
        importCalibration(f, &c);
        break;
    }
    std::printf("imported %s\n", f.c_str());
  }
  if (!ros.empty())
    throw InputError(ros[0] + ": a ROS camera_info without its pair (left, then right)");
  if (c.rig.cam0.width <= 0 || c.rig.cam1.width <= 0)
    throw InputError("no cameras in what was imported, nor in --calibration");
  const std::filesystem::path parent = std::filesystem::path(out).parent_path();
  if (!parent.empty()) std::filesystem::create_directories(parent);
  writeCalibration(out, c);
  // What was written must read back as strictly as trocard reads it.
  readCalibration(out);
  std::printf("wrote %s (%zu IMU boards)\n", out.c_str(), c.imus.size());
  return 0;
}

int calibrateExport(int argc, char** argv) {
  const Args a(argc, argv, 3, {"kalibr"}, {"help"});
  if (a.has("help") || a.positional().size() != 1 || !a.has("kalibr")) {
    std::fputs(
        "usage: trocar calibrate export CALIBRATION --kalibr DIR\n\n"
        "Our calibration as Kalibr's: DIR/camchain-imucam.yaml (cameras against imu0,\n"
        "T_cn_cnm1, timeshift_cam_imu) and DIR/imu.yaml (each board; raw readings' biases and\n"
        "scale under trocar_* keys, since Kalibr has no place for them).\n",
        a.has("help") ? stdout : stderr);
    return a.has("help") ? 0 : 2;
  }
  const SequenceCalibration c = readCalibration(a.positional()[0]);
  const std::filesystem::path dir = a.get("kalibr");
  std::filesystem::create_directories(dir);
  for (const auto& [name, text] :
       {std::pair<std::string, std::string>{"camchain-imucam.yaml", kalibrCamchainYaml(c)},
        {"imu.yaml", kalibrImuYaml(c)}}) {
    std::ofstream f(dir / name);
    f << text;
    if (!f) throw InputError((dir / name).string() + ": cannot write");
  }
  std::printf("wrote %s and %s\n", (dir / "camchain-imucam.yaml").c_str(),
              (dir / "imu.yaml").c_str());
  return 0;
}

}  // namespace trocar::cli
