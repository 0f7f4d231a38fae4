// trocar calibrate: the numbers of a rig's calibration file from recordings of it (issue 11).
// `time`: each board's and the IR tracker's time offset against the cameras, by matching how
// fast each turns (core/calib/time_offset.h, docs/calibration.md).
#include <cmath>
#include <cstdio>
#include <filesystem>
#include <string>
#include <vector>

#include "core/calib/time_offset.h"
#include "core/eval/calib_plots.h"
#include "core/eval/trajectory.h"
#include "core/io/calibration.h"
#include "core/io/euroc.h"
#include "core/odometry/replay.h"
#include "core/util/error.h"
#include "tools/trocar/args.h"
#include "tools/trocar/commands.h"

namespace trocar::cli {
namespace {

constexpr double kMsToNs = 1e6;

// The stem of `out` without its .yaml/.yml, for the files written beside it.
std::string stemOf(const std::string& out) {
  for (const char* ext : {".yaml", ".yml"}) {
    const std::string e = ext;
    if (out.size() > e.size() && out.compare(out.size() - e.size(), e.size(), e) == 0)
      return out.substr(0, out.size() - e.size());
  }
  return out;
}

// The cameras' attitude from vision alone (V2 over the frames, no IMU, no IR), the frames
// whose pose vision supported. Runs with `rig`'s cameras.
RotationTrack cameraTrack(const std::string& seq, const SequenceCalibration& rig,
                          const std::string& scratch_tum) {
  OdometryOptions opt;
  opt.variant = Variant::kV2;
  const ReplaySummary sum =
      replaySequence(seq, opt, scratch_tum, ReplayStreams::kFramesOnly, 2, &rig);
  const Trajectory traj = readTum(sum.tum_path);
  const std::vector<FrameStatus> status = readStatus(sum.status_path);
  std::filesystem::remove(sum.tum_path);
  std::filesystem::remove(sum.status_path);
  std::vector<int64_t> t;
  std::vector<SO3d> R;
  size_t s = 0;
  for (size_t i = 0; i < traj.size(); ++i) {
    while (s < status.size() && status[s].t_ns < traj.t_ns[i]) ++s;
    if (s < status.size() && status[s].t_ns == traj.t_ns[i] && status[s].status == "tracking" &&
        status[s].rejection.empty()) {
      t.push_back(traj.t_ns[i]);
      R.push_back(traj.T_w_c[i].so3());
    }
  }
  const int64_t period = static_cast<int64_t>(1e9 / rig.camera_rate_hz);
  return RotationTrack::fromAttitudes(t, R, period * 5 / 2);
}

struct SensorStreams {
  std::vector<std::vector<int64_t>> gyro_t;
  std::vector<std::vector<Eigen::Vector3d>> gyro_w;  ///< bias taken out, the board's frame
  std::vector<int64_t> ir_t;
  std::vector<SO3d> ir_R;
};

SensorStreams readSensors(const std::string& seq, const SequenceCalibration& calib) {
  EurocReader reader(seq);
  SensorStreams s;
  s.gyro_t.resize(calib.imus.size());
  s.gyro_w.resize(calib.imus.size());
  SequenceEvent e;
  while (reader.next(&e)) {
    if (e.kind == SequenceEvent::Kind::kImu && e.imu.imu >= 0 &&
        e.imu.imu < static_cast<int>(calib.imus.size())) {
      const ImuCalibration& b = calib.imus[static_cast<size_t>(e.imu.imu)];
      if (!e.imu.gyro_i.allFinite()) continue;
      s.gyro_t[static_cast<size_t>(e.imu.imu)].push_back(e.imu.t_ns);
      s.gyro_w[static_cast<size_t>(e.imu.imu)].push_back(b.intrinsics.correctGyro(e.imu.gyro_i));
    } else if (e.kind == SequenceEvent::Kind::kIr &&
               e.ir.T_w_c.so3().quaternion().coeffs().allFinite()) {
      s.ir_t.push_back(e.ir.t_ns);
      s.ir_R.push_back(e.ir.T_w_c.so3());
    }
  }
  return s;
}

void printResult(const std::string& name, const TimeOffsetResult& r) {
  std::printf("  %-5s %9.2f ms   1 sigma %5.2f ms   speeds %8.2f ms   velocities %8.2f ms",
              name.c_str(), r.offset_ns * 1e-6, r.sigma_ns * 1e-6, r.speed_offset_ns * 1e-6,
              r.velocity_offset_ns * 1e-6);
  if (std::isfinite(r.attitude_rms_rad))
    std::printf("   attitude RMS %.3f deg", r.attitude_rms_rad * 180 / M_PI);
  std::printf("   %.3f of %.2f deg/s   %d intervals\n", r.residual_rms_rad_s * 180 / M_PI,
              r.speed_rms_rad_s * 180 / M_PI, r.intervals);
}

int usageTime(bool help) {
  std::fputs(
      "usage: trocar calibrate time RECORDING --out FILE [--calibration FILE]\n"
      "                             [--search-ms 500] [--guess-ms 0] [--plot PNG]\n\n"
      "The time offset of each IMU board and of the IR tracker against the cameras\n"
      "(stamp = true time + offset), from how fast each turns: the cameras' rotation from\n"
      "vision alone, each board's gyro, the tracker's poses. Turn the scope about, in\n"
      "every direction and not at a steady rate, for 20 s or more.\n\n"
      "  --calibration FILE  the rig's calibration (its cameras are used, its offsets\n"
      "                      replaced); default: the recording's mav0/trocar.yaml\n"
      "  --out FILE          the calibration with the offsets found (trocar-calibration-1)\n"
      "  --search-ms N       offsets tried: guess +- N ms (default 500)\n"
      "  --guess-ms N        the search's centre (default 0)\n"
      "  --plot PNG          the figure (default: beside --out, <stem>.time.png)\n",
      help ? stdout : stderr);
  return help ? 0 : 2;
}

int calibrateTime(int argc, char** argv) {
  const Args a(argc, argv, 3, {"out", "calibration", "search-ms", "guess-ms", "plot"}, {"help"});
  if (a.has("help") || a.positional().size() != 1 || !a.has("out")) return usageTime(a.has("help"));
  const std::string seq = a.positional()[0], out = a.get("out");
  TimeOffsetOptions o;
  o.search_ns = std::llround(a.number("search-ms", 500) * kMsToNs);
  o.guess_ns = std::llround(a.number("guess-ms", 0) * kMsToNs);
  if (o.search_ns < 10 * 1'000'000 || o.search_ns > 10'000'000'000LL)
    throw InputError("--search-ms: must be within [10, 10000]");
  if (std::filesystem::is_directory(out)) throw InputError(out + ": is a directory");
  const std::filesystem::path parent = std::filesystem::path(out).parent_path();
  if (!parent.empty()) std::filesystem::create_directories(parent);
  SequenceCalibration calib =
      a.has("calibration") ? readCalibration(a.get("calibration")) : EurocReader(seq).calibration();
  const RotationTrack cameras = cameraTrack(seq, calib, stemOf(out) + ".cameras.partial.tum");
  const SensorStreams s = readSensors(seq, calib);
  std::vector<TimeOffsetPanel> panels;
  auto time = [&](const std::string& name, const RotationTrack& sensor) {
    try {
      const TimeOffsetResult r = estimateTimeOffset(cameras, sensor, o);
      panels.push_back({name, angularSpeeds(cameras, sensor, o, r.offset_ns), r});
      printResult(name, r);
      return r.offset_ns;
    } catch (const InputError& e) {
      throw InputError(seq + ": " + name + ": " + e.what());
    }
  };
  std::printf("calibrate time %s: %zu camera frames with vision\n", seq.c_str(),
              cameras.stamps().size());
  for (size_t b = 0; b < calib.imus.size(); ++b) {
    const std::string name = "imu" + std::to_string(b);
    if (s.gyro_t[b].size() < 2) {
      std::printf("  %-5s no samples: its offset stays %.2f ms\n", name.c_str(),
                  calib.imus[b].time_offset_ns * 1e-6);
      continue;
    }
    const int64_t gap = static_cast<int64_t>(5e9 / calib.imus[b].rate_hz);
    calib.imus[b].time_offset_ns =
        time(name, RotationTrack::fromRates(s.gyro_t[b], s.gyro_w[b], gap));
  }
  if (s.ir_t.size() >= 2) {
    calib.ir_time_offset_ns = time("ir", RotationTrack::fromAttitudes(s.ir_t, s.ir_R, 150'000'000));
  } else {
    std::printf("  ir    no poses: its offset stays %.2f ms\n", calib.ir_time_offset_ns * 1e-6);
  }
  writeCalibration(out, calib);
  const std::string png = a.get("plot", stemOf(out) + ".time.png");
  if (!panels.empty()) writeTimeOffsetPlot(png, panels);
  std::printf("wrote %s%s\n", out.c_str(), panels.empty() ? "" : (" and " + png).c_str());
  return 0;
}

}  // namespace

int calibrate(int argc, char** argv) {
  const std::string sub = argc > 2 ? argv[2] : "";
  if (sub == "time") return calibrateTime(argc, argv);
  const bool help = sub == "--help" || sub == "-h";
  std::fputs(
      "usage: trocar calibrate SUBCOMMAND RECORDING --out FILE [options]\n\n"
      "  time   the IMU boards' and the IR tracker's time offsets against the cameras\n\n"
      "`trocar calibrate SUBCOMMAND --help` shows its options.\n",
      help ? stdout : stderr);
  if (!help && !sub.empty())
    std::fprintf(stderr, "trocar calibrate: unknown subcommand '%s'\n", sub.c_str());
  return help ? 0 : 2;
}

}  // namespace trocar::cli
