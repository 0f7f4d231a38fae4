// trocar calibrate: the numbers of a rig's calibration file from recordings of it (issue 11).
// `time`: each board's and the IR tracker's time offset against the cameras, by matching how
// fast each turns (core/calib/time_offset.h, docs/calibration.md); `extrinsics`: each board's
// rotation, the one its velocities were matched with on the way.
#include "tools/trocar/calibrate.h"

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <filesystem>
#include <string>
#include <vector>

#include "core/calib/board_pose.h"
#include "core/calib/hand_eye.h"
#include "core/calib/shaft_axis.h"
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

std::string stemOf(const std::string& out) {
  for (const char* ext : {".yaml", ".yml"}) {
    const std::string e = ext;
    if (out.size() > e.size() && out.compare(out.size() - e.size(), e.size(), e) == 0)
      return out.substr(0, out.size() - e.size());
  }
  return out;
}

SequenceCalibration startingCalibration(const Args& a, const std::string& seq,
                                        const std::string& out) {
  if (std::filesystem::is_directory(out)) throw InputError(out + ": is a directory");
  const std::filesystem::path parent = std::filesystem::path(out).parent_path();
  if (!parent.empty()) std::filesystem::create_directories(parent);
  return a.has("calibration") ? readCalibration(a.get("calibration"))
                              : EurocReader(seq).calibration();
}

namespace {

constexpr double kMsToNs = 1e6;
constexpr int64_t kIrGapNs = 150'000'000;  // 3 poses at 20 Hz: an occluded marker

// The cameras' poses from vision alone (V2 over the frames, no IMU, no IR), the frames whose
// pose vision supported. Runs with `rig`'s cameras.
struct CameraPoses {
  std::vector<int64_t> t_ns;
  std::vector<SE3d> T_w_c;
  int64_t max_gap_ns = 0;  ///< neighbours further apart are a hole
  RotationTrack rotations() const {
    std::vector<SO3d> R;
    for (const SE3d& T : T_w_c) R.push_back(T.so3());
    return RotationTrack::fromAttitudes(t_ns, R, max_gap_ns);
  }
};

CameraPoses cameraPoses(const std::string& seq, const SequenceCalibration& rig,
                        const std::string& scratch_tum) {
  OdometryOptions opt;
  opt.variant = Variant::kV2;
  const ReplaySummary sum =
      replaySequence(seq, opt, scratch_tum, ReplayStreams::kFramesOnly, 2, &rig);
  const Trajectory traj = readTum(sum.tum_path);
  const std::vector<FrameStatus> status = readStatus(sum.status_path);
  std::filesystem::remove(sum.tum_path);
  std::filesystem::remove(sum.status_path);
  CameraPoses c;
  size_t s = 0;
  for (size_t i = 0; i < traj.size(); ++i) {
    while (s < status.size() && status[s].t_ns < traj.t_ns[i]) ++s;
    if (s < status.size() && status[s].t_ns == traj.t_ns[i] && status[s].status == "tracking" &&
        status[s].rejection.empty()) {
      c.t_ns.push_back(traj.t_ns[i]);
      c.T_w_c.push_back(traj.T_w_c[i]);
    }
  }
  c.max_gap_ns = static_cast<int64_t>(1e9 / rig.camera_rate_hz) * 5 / 2;
  return c;
}

// A board of another size than --square-mm says scales every pose, and the shaft's offset with
// them: the stereo rig's baseline, seen through the board (each eye's pose apart), tells. Each
// eye's rotation error times the board's distance is a part of the 4.5 mm measured: 0.3 % off
// at 1080p, 3.4 % at 640x360. So above 10 % (a square of 5 mm given for 4) it is an error,
// above 3 % a warning.
void checkBoardScale(const std::string& seq, const SequenceCalibration& rig,
                     const ChessboardSpec& spec, std::vector<double> baselines) {
  if (baselines.size() < 5) {
    std::printf(
        "  the board's size not checked against the baseline (the right eye saw it in "
        "%zu frames)\n",
        baselines.size());
    return;
  }
  std::sort(baselines.begin(), baselines.end());
  const double ratio = baselines[baselines.size() / 2] / rig.rig.T_c0_c1.translation().norm();
  std::printf("  the baseline through the board: %.2f %% of the file's\n", 100 * ratio);
  if (std::abs(ratio - 1) > 0.03 && std::abs(ratio - 1) <= 0.1)
    std::printf(
        "  warning: the board's squares may be %.2f mm rather than %.2f (within what "
        "this image size resolves, ~3 %%): check --square-mm\n",
        spec.square_m * 1e3 / ratio, spec.square_m * 1e3);
  if (std::abs(ratio - 1) > 0.1) {
    char msg[200];
    std::snprintf(msg, sizeof msg,
                  ": through the board the stereo baseline is %.1f %% of the file's: its squares "
                  "are %.2f mm, not %.2f (check --square-mm, or calibrate the camera first)",
                  100 * ratio, spec.square_m * 1e3 / ratio, spec.square_m * 1e3);
    throw InputError(seq + msg);
  }
}

// The cameras' poses against a chessboard on the table (the board's frame the world): the left
// eye's PnP on the board's corners in up to `frames` frames spread over the recording, each
// order chosen to continue the last pose's. Poses whose corners reproject worse than 1 px are
// left out (a corner on the wrong square).
CameraPoses boardPoses(const std::string& seq, const SequenceCalibration& rig,
                       const ChessboardSpec& spec, int frames, int* step_out) {
  EurocReader reader(seq);
  const std::vector<SequenceEvent> all = frameEvents(reader, seq);
  const size_t step = (all.size() + static_cast<size_t>(frames) - 1) / static_cast<size_t>(frames);
  CameraPoses c;
  StereoFrame f;
  SO3d last;
  std::vector<double> baselines;
  for (size_t k = 0; k < all.size(); k += step) {
    reader.loadFrame(all[k], &f);
    BoardPose p;
    if (!boardPose(f.left, rig.rig.cam0, spec, c.T_w_c.empty() ? nullptr : &last, &p) ||
        p.rms_px > 1.0)
      continue;
    last = p.T_c_b.so3();
    c.t_ns.push_back(all[k].t_ns);
    c.T_w_c.push_back(p.T_c_b.inverse());
    // Every 5th: the right eye's pose too, whose distance from the left's is the baseline as
    // the board's size says it.
    BoardPose q;
    const SO3d R_c1_b = rig.rig.T_c0_c1.so3().inverse() * last;
    if (c.T_w_c.size() % 5 == 1 && boardPose(f.right, rig.rig.cam1, spec, &R_c1_b, &q) &&
        q.rms_px <= 1.0)
      baselines.push_back((p.T_c_b * q.T_c_b.inverse()).translation().norm());
  }
  const size_t examined = (all.size() + step - 1) / step;
  std::printf("  the board seen whole in %zu of %zu frames examined\n", c.T_w_c.size(), examined);
  if (c.T_w_c.size() < 50) {
    char spec_text[64];
    std::snprintf(spec_text, sizeof spec_text, "%dx%d board of %.1f mm squares", spec.squares_x,
                  spec.squares_y, spec.square_m * 1e3);
    throw InputError(seq + ": the " + spec_text + " was seen whole in " +
                     std::to_string(c.T_w_c.size()) + " of " + std::to_string(examined) +
                     " frames examined; 50 are needed: keep the whole board in view while "
                     "pivoting (or check --board and --square-mm)");
  }
  checkBoardScale(seq, rig, spec, baselines);
  c.max_gap_ns = static_cast<int64_t>(1e9 / rig.camera_rate_hz * static_cast<double>(step)) * 5 / 2;
  *step_out = static_cast<int>(step);
  return c;
}

// The poses a motion tool works on: against the board with --board (in up to --frames frames,
// `step` apart), else vision's over tissue (every frame).
CameraPoses posesFor(const Args& a, const std::string& seq, const SequenceCalibration& calib,
                     const std::string& out, long long default_frames, int* step) {
  *step = 1;
  if (!a.has("board")) return cameraPoses(seq, calib, stemOf(out) + ".cameras.partial.tum");
  const long long frames = a.integer("frames", default_frames);
  if (frames < 50 || frames > 1000000) throw InputError("--frames: within [50, 1000000]");
  return boardPoses(seq, calib, boardSpec(a), static_cast<int>(frames), step);
}

struct SensorStreams {
  std::vector<std::vector<int64_t>> gyro_t;
  std::vector<std::vector<Eigen::Vector3d>> gyro_w;  ///< bias taken out, the board's frame
  std::vector<int64_t> ir_t;
  std::vector<SE3d> ir_T_v_m;  ///< the tracker's poses of its marker, as recorded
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
    } else if (e.kind == SequenceEvent::Kind::kIr) {
      s.ir_t.push_back(e.ir.t_ns);  // the reader gave T_w_c: back to the marker's pose
      s.ir_T_v_m.push_back(e.ir.T_w_c * reader.calibration().T_c_m);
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
  // The formal 1σ was honest on the gentle sweeps tried: 7 ms for an IR tracker found 8 ms off.
  if (r.sigma_ns > 2e6)
    std::printf(
        "  warning: %s is known to %.1f ms (1 sigma) only: record a faster turn, about "
        "every axis\n",
        name.c_str(), r.sigma_ns * 1e-6);
}

int usage(const std::string& sub, bool help) {
  std::fprintf(help ? stdout : stderr,
               "usage: trocar calibrate %s RECORDING --out FILE [--calibration FILE]\n"
               "                             [--search-ms 500] [--guess-ms 0] [--plot PNG]\n"
               "                             [--board 9x6 --square-mm 5 [--frames N]]\n\n",
               sub.c_str());
  const char* what =
      sub == "time"
          ? "The time offset of each IMU board and of the IR tracker against the cameras\n"
            "(stamp = true time + offset), from how fast each turns: the cameras'\n"
            "rotation from vision alone, each board's gyro, the tracker's poses.\n"
      : sub == "extrinsics"
          ? "Each IMU board's rotation against the cameras (T_c_i; its lever arm stays as\n"
            "in the file: rotation alone does not show it), from the board's angular\n"
            "velocity against the cameras', with its time offset found on the way.\n"
          : "The IR tracker's marker on the scope, T_c_m (the tracker reports T_w_m), from\n"
            "its poses against the cameras' poses from vision, at the tracker's time offset\n"
            "found on the way (AX = ZB: one pose each, one rotation between the worlds).\n";
  std::fputs(what, help ? stdout : stderr);
  std::fputs(
      "Turn the scope about, in every direction and not at a steady rate, for 20 s or more.\n\n"
      "  --calibration FILE  the rig's calibration (its cameras are used, the numbers found\n"
      "                      replaced); default: the recording's mav0/trocar.yaml\n"
      "  --out FILE          the calibration with the numbers found (trocar-calibration-1)\n"
      "  --search-ms N       offsets tried: guess +- N ms (default 500)\n"
      "  --guess-ms N        the search's centre (default 0)\n"
      "  --plot PNG          the figure (default: beside --out, <stem>.time.png)\n"
      "  --board CxR         the cameras' poses from a chessboard kept whole in view (PnP on\n"
      "                      its corners) instead of vision over tissue; --square-mm its\n"
      "                      squares, --frames how many frames to use (default all)\n",
      help ? stdout : stderr);
  return help ? 0 : 2;
}

// One sensor timed against the cameras; board -1 is the IR tracker.
struct Timed {
  int board;
  TimeOffsetPanel panel;
};

// Every sensor with data timed against the cameras' vision-only rotation: the boards directly,
// the IR tracker through the best-timed board's gyro when there is one. The gyro is a cleaner
// reference than vision: on a 1080p fast-lateral sweep the tracker came out 0.1 ms off against
// it and 0.3 ms off against the cameras (and 6.8 ms with the attitudes matched).
std::vector<Timed> timeSensors(const std::string& seq, const SequenceCalibration& calib,
                               const TimeOffsetOptions& o, const CameraPoses& poses,
                               const SensorStreams& s) {
  const RotationTrack cameras = poses.rotations();
  std::printf("%s: %zu camera frames with vision\n", seq.c_str(), cameras.stamps().size());
  std::vector<Timed> out;
  std::vector<RotationTrack> gyros;
  auto time = [&](int board, const std::string& name, const RotationTrack& reference,
                  const RotationTrack& sensor, const TimeOffsetOptions& opt, int64_t shift,
                  double shift_sigma) {
    try {
      TimeOffsetResult r = estimateTimeOffset(reference, sensor, opt);
      TimeOffsetPanel panel{name, angularSpeeds(reference, sensor, opt, r.offset_ns), r};
      r.offset_ns += shift, r.speed_offset_ns += shift, r.velocity_offset_ns += shift;
      r.sigma_ns = std::hypot(r.sigma_ns, shift_sigma);
      panel.result = r;
      out.push_back({board, panel});
      printResult(name, r);
    } catch (const InputError& e) {
      throw InputError(seq + ": " + name + ": " + e.what());
    }
  };
  int best = -1;
  for (size_t b = 0; b < calib.imus.size(); ++b) {
    const std::string name = "imu" + std::to_string(b);
    gyros.push_back(RotationTrack::fromRates(s.gyro_t[b], s.gyro_w[b],
                                             static_cast<int64_t>(5e9 / calib.imus[b].rate_hz)));
    if (gyros.back().empty()) {
      std::printf("  %-5s no samples: left as it was\n", name.c_str());
      continue;
    }
    time(static_cast<int>(b), name, cameras, gyros.back(), o, 0, 0);
    if (best < 0 ||
        out.back().panel.result.sigma_ns < out[static_cast<size_t>(best)].panel.result.sigma_ns)
      best = static_cast<int>(out.size()) - 1;
  }
  std::vector<SO3d> ir_R;
  for (const SE3d& T : s.ir_T_v_m) ir_R.push_back(T.so3());
  const RotationTrack ir = RotationTrack::fromAttitudes(s.ir_t, ir_R, kIrGapNs);
  if (ir.empty()) {
    std::printf("  ir    no poses: left as it was\n");
  } else if (best < 0) {
    time(-1, "ir", cameras, ir, o, 0, 0);
  } else {
    const TimeOffsetResult& g = out[static_cast<size_t>(best)].panel.result;
    TimeOffsetOptions via = o;
    via.guess_ns = o.guess_ns - g.offset_ns;  // the tracker's stamp less the board's
    via.smooth_half_width = 0;                // integrated rates: nothing to smooth
    const int b = out[static_cast<size_t>(best)].board;
    time(-1, "ir (against imu" + std::to_string(b) + ")", gyros[static_cast<size_t>(b)], ir, via,
         g.offset_ns, g.sigma_ns);
  }
  return out;
}

// A board's rotation from the velocities it was timed with; refused when the motion turned
// about one axis only.
void applyRotation(const Timed& t, ImuCalibration* b) {
  const TimeOffsetResult& r = t.panel.result;
  const double deg = 180 / M_PI;
  if (r.excitation < 1e-3) {
    throw InputError(t.panel.name + ": the scope turned about one axis only (second direction " +
                     std::to_string(r.excitation) + " of the first): its rotation about it " +
                     "cannot be told");
  }
  const SO3d R_c_i = r.R_s_ref.inverse();
  std::printf("  %-5s rotation moved %.3f deg from the file's (1 sigma %.3f deg)\n",
              t.panel.name.c_str(), (b->T_c_i.so3().inverse() * R_c_i).log().norm() * deg,
              r.rotation_sigma_rad * deg);
  b->T_c_i = SE3d(R_c_i, b->T_c_i.translation());
}

// The marker from the tracker's poses against the cameras', at the offset just found.
SE3d handEye(const CameraPoses& poses, const SensorStreams& s, const TimeOffsetResult& ir) {
  const HandEyeResult h =
      solveHandEye(s.ir_t, s.ir_T_v_m, poses.t_ns, poses.T_w_c, ir.offset_ns, poses.max_gap_ns);
  const double deg = 180 / M_PI;
  const Eigen::Vector3d p = h.T_c_m.translation() * 1e3, r = h.T_c_m.so3().log() * deg;
  std::printf(
      "  marker T_c_m: p [%.2f %.2f %.2f] mm (1 sigma %.2f), rotation vector [%.3f %.3f "
      "%.3f] deg; residual %.2f mm, %.3f deg over %d poses\n",
      p.x(), p.y(), p.z(), h.sigma_t_m * 1e3, r.x(), r.y(), r.z(), h.rms_m * 1e3, h.rms_rad * deg,
      h.pairs);
  if (h.sigma_t_m > 1e-3) {
    throw InputError("the marker's position is known to " + std::to_string(h.sigma_t_m * 1e3) +
                     " mm only: turn the scope about more than one axis");
  }
  return h.T_c_m;
}

int calibrateWithMotion(const std::string& sub, int argc, char** argv) {
  const Args a(
      argc, argv, 3,
      {"out", "calibration", "search-ms", "guess-ms", "plot", "board", "square-mm", "frames"},
      {"help"});
  if (a.has("help") || a.positional().size() != 1 || !a.has("out"))
    return usage(sub, a.has("help"));
  const std::string seq = a.positional()[0], out = a.get("out");
  TimeOffsetOptions o;
  o.search_ns = std::llround(a.number("search-ms", 500) * kMsToNs);
  o.guess_ns = std::llround(a.number("guess-ms", 0) * kMsToNs);
  if (o.search_ns < 10 * 1'000'000 || o.search_ns > 10'000'000'000LL)
    throw InputError("--search-ms: must be within [10, 10000]");
  SequenceCalibration calib = startingCalibration(a, seq, out);
  std::printf("calibrate %s ", sub.c_str());
  // Against a board every frame by default: the offsets want the rates densely.
  int step = 1;
  const CameraPoses poses = posesFor(a, seq, calib, out, 1000000, &step);
  const SensorStreams streams = readSensors(seq, calib);
  const std::vector<Timed> timed = timeSensors(seq, calib, o, poses, streams);
  std::vector<TimeOffsetPanel> panels;
  for (const Timed& t : timed) {
    panels.push_back(t.panel);
    if (sub == "time" && t.board >= 0)
      calib.imus[static_cast<size_t>(t.board)].time_offset_ns = t.panel.result.offset_ns;
    if (sub == "time" && t.board < 0) calib.ir_time_offset_ns = t.panel.result.offset_ns;
    if (sub == "extrinsics" && t.board >= 0)
      applyRotation(t, &calib.imus[static_cast<size_t>(t.board)]);
    if (sub == "hand-eye" && t.board < 0) calib.T_c_m = handEye(poses, streams, t.panel.result);
  }
  if (sub == "hand-eye" && (timed.empty() || timed.back().board >= 0))
    throw InputError(seq + ": no IR poses to find the marker with");
  writeCalibration(out, calib);
  const std::string png = a.get("plot", stemOf(out) + ".time.png");
  if (!panels.empty()) writeTimeOffsetPlot(png, panels);
  std::printf("wrote %s%s\n", out.c_str(), panels.empty() ? "" : (" and " + png).c_str());
  return 0;
}

// The shaft's direction comes from a roll when the recording has one that outweighs its
// pivots (rotations alone: exact whatever vision's depth errors), else from the sliding.
constexpr double kRollDominance = 4;
constexpr double kMinRollRad = 5 * M_PI / 180;  // RMS about the axis over half-second turns

struct ShaftSolution {
  ShaftAxisFit fit;
  RollAxis roll;
  bool from_roll = false;
};

// `gyro`, when given, is the roll axis from the boards' gyros (in c): used for the direction
// instead of vision's when there is a roll.
ShaftSolution solveShaft(const std::vector<SE3d>& T_w_c, int stride, const RollAxis* gyro = nullptr,
                         bool prefer_gyro = true) {
  std::vector<SO3d> R;
  for (const SE3d& T : T_w_c) R.push_back(T.so3());
  ShaftSolution s;
  s.roll = rollAxis(R, stride);
  s.from_roll = s.roll.dominance >= kRollDominance && s.roll.roll_rms_rad >= kMinRollRad;
  // The gyros saw a roll that dominated (gyroRollAxis): theirs when preferred, or where the
  // poses missed it.
  if (gyro && (prefer_gyro || !s.from_roll)) s.roll = *gyro, s.from_roll = true;
  s.fit = fitShaftAxis(T_w_c, s.from_roll ? &s.roll.d_c : nullptr);
  if (s.from_roll) s.fit.direction_sigma_rad = s.roll.sigma_rad;
  return s;
}

// The roll axis from each board's gyro (its bias and rotation from the calibration), in c:
// the boards' mean, with the angle between them. Vision's relative rotations leaned 0.3°
// off the roll's axis on a 1080p recording where the gyro's agree with the truth to its
// extrinsics. False without boards, or when they saw no roll.
bool gyroRollAxis(const SensorStreams& s, const SequenceCalibration& calib, RollAxis* out,
                  double* boards_apart_rad) {
  std::vector<Eigen::Vector3d> axes;
  for (size_t b = 0; b < s.gyro_t.size(); ++b) {
    if (s.gyro_t[b].size() < 1000) continue;
    const RotationTrack track = RotationTrack::fromRates(s.gyro_t[b], s.gyro_w[b], 50'000'000);
    std::vector<SO3d> R;
    for (int64_t t : s.gyro_t[b]) R.push_back(track.attitude(t));
    const int stride = std::max(1, static_cast<int>(std::lround(calib.imus[b].rate_hz / 2)));
    RollAxis r = rollAxis(R, stride);
    if (r.dominance < kRollDominance || r.roll_rms_rad < kMinRollRad) continue;
    r.d_c = calib.imus[b].T_c_i.so3() * r.d_c;
    if (!axes.empty() && r.d_c.dot(axes[0]) < 0) r.d_c = -r.d_c;
    axes.push_back(r.d_c);
    if (axes.size() == 1) *out = r;
  }
  if (axes.empty()) return false;
  Eigen::Vector3d mean = Eigen::Vector3d::Zero();
  for (const Eigen::Vector3d& a : axes) mean += a;
  out->d_c = mean.normalized();
  *boards_apart_rad = axes.size() > 1 ? std::acos(std::clamp(axes[0].dot(axes[1]), -1.0, 1.0)) : 0;
  return true;
}

void printShaft(const std::string& seq, const ShaftSolution& s, const SequenceCalibration& calib,
                const char* source) {
  const ShaftAxisFit& f = s.fit;
  const double deg = 180 / M_PI;
  std::printf("calibrate shaft %s: %d poses %s; the direction from %s\n", seq.c_str(), f.poses,
              source, s.from_roll ? "the roll" : "the sliding (no roll outweighs the pivots)");
  std::printf("  roll: %.1f deg RMS over half-second turns, %.1f times the rest\n",
              s.roll.roll_rms_rad * deg, s.roll.dominance);
  std::printf("  d_c [%.5f %.5f %.5f] (1 sigma %.3f deg, %.3f deg from the file's)\n", f.d_c.x(),
              f.d_c.y(), f.d_c.z(), f.direction_sigma_rad * deg,
              std::acos(std::clamp(f.d_c.dot(calib.constraint.d_c()), -1.0, 1.0)) * deg);
  std::printf(
      "  o_c [%.3f %.3f %.3f] mm (%.3f mm from the file's); poses %.3f mm off the line, "
      "slid %.1f mm RMS\n",
      f.o_c.x() * 1e3, f.o_c.y() * 1e3, f.o_c.z() * 1e3,
      (f.o_c - calib.constraint.o_c()).norm() * 1e3, f.rms_m * 1e3, f.spread_m * 1e3);
}

// The formal 1σ takes vision's errors as white; they are not. The two halves of the recording
// fitted apart say how far the answer holds; false when a half cannot be fitted alone.
bool halvesAgree(const CameraPoses& poses, int stride, const RollAxis* gyro, bool prefer_gyro,
                 double* deg, double* mm) {
  // Halves of the recording's time, not of its poses: where the poses are fewer in one part (a
  // board out of view during a roll), halves by count would split a pivot.
  const std::vector<SE3d>& T = poses.T_w_c;
  if (T.empty()) return false;
  const int64_t mid = (poses.t_ns.front() + poses.t_ns.back()) / 2;
  const auto half =
      std::lower_bound(poses.t_ns.begin(), poses.t_ns.end(), mid) - poses.t_ns.begin();
  try {
    const ShaftSolution a = solveShaft({T.begin(), T.begin() + half}, stride, gyro, prefer_gyro);
    const ShaftSolution b = solveShaft({T.begin() + half, T.end()}, stride, gyro, prefer_gyro);
    std::printf("  halves: o_c [%.3f %.3f %.3f] and [%.3f %.3f %.3f] mm\n", a.fit.o_c.x() * 1e3,
                a.fit.o_c.y() * 1e3, a.fit.o_c.z() * 1e3, b.fit.o_c.x() * 1e3, b.fit.o_c.y() * 1e3,
                b.fit.o_c.z() * 1e3);
    *deg = std::acos(std::clamp(a.fit.d_c.dot(b.fit.d_c), -1.0, 1.0)) * 180 / M_PI;
    *mm = (a.fit.o_c - b.fit.o_c).norm() * 1e3;
    return true;
  } catch (const InputError& e) {
    std::printf("  a half alone: %s\n", e.what());
    return false;
  }
}

// How the boards' gyros' roll axis (gyroRollAxis) is used for the direction. Against a board
// the poses' axis is better (0.005 deg at 1080p; the gyros carry their extrinsics' error, 0.13
// deg from the chain's `calibrate extrinsics`): the gyros' only stands in where the poses miss
// the roll (an oblique scope's roll turns the board out of view). From vision over tissue the
// gyros' is better (0.13 against vision's 0.26) and preferred. Either way, more than 1 deg from
// the poses' axis, the file's extrinsics are wrong and the gyros are not used.
enum class GyroAxis { kNone, kFallback, kPreferred };

GyroAxis gyroAxisToUse(const std::string& seq, const SequenceCalibration& calib,
                       const CameraPoses& poses, int stride, bool board, RollAxis* gyro) {
  double boards_apart = 0;
  if (!gyroRollAxis(readSensors(seq, calib), calib, gyro, &boards_apart)) return GyroAxis::kNone;
  if (boards_apart > 1.0 * M_PI / 180) {
    std::printf(
        "  warning: the boards' gyros see the roll's axis %.2f deg apart: their rotations "
        "in the file are wrong, their gyros are not used; run `trocar calibrate "
        "extrinsics` first\n",
        boards_apart * 180 / M_PI);
    return GyroAxis::kNone;
  }
  const GyroAxis use = board ? GyroAxis::kFallback : GyroAxis::kPreferred;
  std::vector<SO3d> R;
  for (const SE3d& T : poses.T_w_c) R.push_back(T.so3());
  if (R.size() < 2 * static_cast<size_t>(stride) + 20) return use;
  const RollAxis v = rollAxis(R, stride);
  if (v.dominance < kRollDominance || v.roll_rms_rad < kMinRollRad) return use;  // cannot check
  const double apart = std::acos(std::min(1.0, std::abs(v.d_c.dot(gyro->d_c)))) * 180 / M_PI;
  std::printf(
      "  the roll's axis from the boards' gyros (%.3f deg between the boards) is %.3f deg "
      "from the %s poses' axis\n",
      boards_apart * 180 / M_PI, apart, board ? "board" : "vision");
  if (apart <= 1.0) return use;
  std::printf(
      "  warning: that is too far for the boards' rotations in the file: their gyros are "
      "not used; run `trocar calibrate extrinsics` first\n");
  return GyroAxis::kNone;
}

int calibrateShaft(int argc, char** argv) {
  const Args a(argc, argv, 3, {"out", "calibration", "board", "square-mm", "frames"}, {"help"});
  if (a.has("help") || a.positional().size() != 1 || !a.has("out")) {
    std::fputs(
        "usage: trocar calibrate shaft RECORDING --out FILE [--calibration FILE]\n\n"
        "Where the shaft runs in the camera frame (shaft.o_c, shaft.d_c), from the camera's\n"
        "poses from vision while the scope rolls about its shaft (45 deg or more each way:\n"
        "the direction) and pivots in its trocar (the line's place), as `trocar simulate\n"
        "--scenario shaft-calibration` does. Without a roll, sliding 2 cm or more in and out\n"
        "shows the direction, less well. Everything else is kept.\n"
        "--board 9x6 [--square-mm 5] [--frames 600]: the poses from a chessboard on the\n"
        "table instead (PnP on its corners, far better than vision's over tissue: the board\n"
        "whole in view while pivoting, as `--scenario shaft-board`), in up to --frames\n"
        "frames spread over the recording.\n",
        a.has("help") ? stdout : stderr);
    return a.has("help") ? 0 : 2;
  }
  const std::string seq = a.positional()[0], out = a.get("out");
  SequenceCalibration calib = startingCalibration(a, seq, out);
  int step = 1;
  const CameraPoses poses = posesFor(a, seq, calib, out, 600, &step);
  // Half a second of poses.
  const int stride = std::max(1, static_cast<int>(std::lround(calib.camera_rate_hz / 2 / step)));
  RollAxis gyro;
  const GyroAxis use = gyroAxisToUse(seq, calib, poses, stride, a.has("board"), &gyro);
  const RollAxis* with_gyro = use == GyroAxis::kNone ? nullptr : &gyro;
  const bool prefer = use == GyroAxis::kPreferred;
  ShaftSolution s;
  try {
    s = solveShaft(poses.T_w_c, stride, with_gyro, prefer);
  } catch (const InputError& e) {
    throw InputError(seq + ": " + e.what());
  }
  printShaft(seq, s, calib, a.has("board") ? "against the board" : "with vision");
  if (!s.from_roll && s.fit.spread_m < 1e-3) {
    throw InputError(seq + ": the scope neither rolled (" +
                     std::to_string(s.roll.roll_rms_rad * 180 / M_PI) + " deg RMS) nor slid (" +
                     std::to_string(s.fit.spread_m * 1e3) +
                     " mm RMS): roll it about its shaft, 45 deg or more each way, to show the "
                     "shaft's direction");
  }
  double halves_deg = 0, halves_mm = 0;
  const bool halves = halvesAgree(poses, stride, with_gyro, prefer, &halves_deg, &halves_mm);
  if (halves)
    std::printf("  the recording's halves apart: %.3f deg and %.3f mm from each other\n",
                halves_deg, halves_mm);
  if (!halves)
    std::printf(
        "  warning: not checked: a half of the recording cannot be fitted alone; roll and "
        "pivot twice (both halves of the recording) to have the result checked\n");
  else if (s.fit.direction_sigma_rad * 180 / M_PI > 0.2 || halves_deg > 0.2 || halves_mm > 0.3)
    std::printf(
        "  warning: the shaft is not known to 0.2 deg and 0.3 mm: roll further, pivot wider, "
        "twice (both halves of the recording)\n");
  calib.constraint = TrocarConstraint(s.fit.o_c, s.fit.d_c);
  writeCalibration(out, calib);
  std::printf("wrote %s\n", out.c_str());
  return 0;
}

}  // namespace

int calibrate(int argc, char** argv) {
  const std::string sub = argc > 2 ? argv[2] : "";
  if (sub == "time" || sub == "extrinsics" || sub == "hand-eye")
    return calibrateWithMotion(sub, argc, argv);
  if (sub == "shaft") return calibrateShaft(argc, argv);
  if (sub == "imu") return calibrateImu(argc, argv);
  if (sub == "mag") return calibrateMag(argc, argv);
  if (sub == "camera") return calibrateCamera(argc, argv);
  if (sub == "import") return calibrateImport(argc, argv);
  if (sub == "export") return calibrateExport(argc, argv);
  const bool help = sub == "--help" || sub == "-h";
  std::fputs(
      "usage: trocar calibrate SUBCOMMAND RECORDING --out FILE [options]\n\n"
      "  camera      the stereo rig (intrinsics, distortion, T_c0_c1) from a chessboard\n"
      "  time        the IMU boards' and the IR tracker's time offsets against the cameras\n"
      "  extrinsics  the IMU boards' rotations against the cameras\n"
      "  hand-eye    the IR tracker's marker on the scope (T_c_m)\n"
      "  shaft       where the shaft runs in the camera frame (o_c, d_c)\n"
      "  imu         each board's accelerometer bias and scale and gyro bias, from rests\n"
      "  mag         each board's magnetometer bias and scale, and the field's inclination\n"
      "  import      OpenCV, Kalibr and ROS calibration files into ours\n"
      "  export      ours as Kalibr's camchain and imu.yaml\n\n"
      "`trocar calibrate SUBCOMMAND --help` shows its options.\n",
      help ? stdout : stderr);
  if (!help && !sub.empty())
    std::fprintf(stderr, "trocar calibrate: unknown subcommand '%s'\n", sub.c_str());
  return help ? 0 : 2;
}

}  // namespace trocar::cli
