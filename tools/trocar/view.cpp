// trocar view: the paper's debug view (Fig. 3) of an estimate, from a replay of its sequence.
#include <unistd.h>

#include <cstdio>
#include <filesystem>
#include <string>

#include "core/eval/trajectory.h"
#include "core/io/euroc.h"
#include "core/util/error.h"
#include "tools/trocar/args.h"
#include "tools/trocar/commands.h"
#include "tools/trocar/debug_view_writer.h"
#include "tools/trocar/replay_options.h"

namespace trocar::cli {

namespace fs = std::filesystem;

namespace {
// The estimate is this replay's if its poses agree to within the TUM file's rounding.
constexpr double kSameMm = 1e-3, kSameDeg = 1e-4;

void usage(FILE* f) {
  std::fprintf(
      f,
      "usage: trocar view SEQUENCE_DIR --est traj.tum --out view.mp4|view.avi|DIR "
      "[--variant V1|V2|V3|V4|full|full-adaptive] [--config FILE] [--calibration FILE] "
      "[--frames-only | --no-ir] [--from S] [--to S] [--width PX]\n\n"
      "The paper's debug view (Fig. 3) of every frame: the left and right images with\n"
      "the LK tracks of the landmarks that supported the pose (teal), the ORB stereo\n"
      "matches a keyframe added (green, joined across the images), those tracked but not\n"
      "judged (yellow), PnP-RANSAC's outliers (red x), the refinement's (orange x) and\n"
      "LK's losses (light blue x); the status and, when vision said no, which check failed;\n"
      "an inset of the keyframes' shaft lines meeting at the estimated trocar.\n"
      "The tracks come from a replay of the sequence with the options given, which must\n"
      "be those that made traj.tum: its poses are compared with the replay's, and drawn\n"
      "(magenta) beside them. A trajectory from another system is drawn the same way.\n"
      "OUT: .mp4 (OpenCV's FFmpeg backend), .avi (MJPEG) or a new directory of PNGs.\n"
      "--from/--to: seconds after the first frame to draw (the replay runs from the\n"
      "start). --width: of the picture, both images side by side (default 1920).\n\n%s",
      kReplayOptionsUsage);
}
}  // namespace

int view(int argc, char** argv) {
  const Args a(argc, argv, 2,
               {"est", "out", "variant", "config", "calibration", "from", "to", "width"},
               {"help", "frames-only", "no-ir", "quiet"});
  if (a.has("help") || a.positional().size() != 1 || !a.has("out") || !a.has("est")) {
    usage(a.has("help") ? stdout : stderr);
    return a.has("help") ? 0 : 2;
  }
  const std::string seq = a.positional()[0];
  const Trajectory est = readTum(a.get("est"));
  if (est.empty()) throw InputError(a.get("est") + ": no pose");
  const ReplayRequest q = replayRequest(a);
  DebugViewRange range;
  range.from_s = a.number("from", 0);
  range.to_s = a.number("to", 1e300);
  range.width = static_cast<int>(a.integer("width", 1920));
  if (range.to_s < range.from_s) throw InputError("--to is before --from");
  const SequenceCalibration calib = q.rig ? *q.rig : EurocReader(seq).calibration();
  DebugViewWriter writer(calib, a.get("out"), range, &est);
  // The replay's own trajectory is a by-product: written to a scratch file and removed.
  const fs::path scratch =
      fs::temp_directory_path() / ("trocar-view-" + std::to_string(::getpid()) + ".tum");
  replaySequence(seq, q.options, scratch.string(), q.streams, 2, q.rig.get(), &writer);
  std::error_code ec;
  fs::remove(scratch, ec);
  fs::remove(fs::path(scratch).replace_extension(".status.csv"), ec);
  const int n = writer.finish();
  if (!a.has("quiet"))
    std::printf("view %s: %d frames to %s\n", q.name().c_str(), n, a.get("out").c_str());
  if (writer.otherCompared() == 0) {
    std::fprintf(stderr, "trocar view: warning: %s has no pose at any frame the replay placed\n",
                 a.get("est").c_str());
  } else if (writer.otherMaxMm() > kSameMm || writer.otherMaxDeg() > kSameDeg) {
    std::fprintf(stderr,
                 "trocar view: warning: %s is not this replay's estimate (up to %.3f mm at t_ns "
                 "%lld, %.4f deg): the tracks shown are this replay's (%s); its poses are drawn "
                 "beside them in magenta. Give the variant, --config and --calibration that made "
                 "it.\n",
                 a.get("est").c_str(), writer.otherMaxMm(),
                 static_cast<long long>(writer.otherMaxAtNs()), writer.otherMaxDeg(),
                 q.name().c_str());
  }
  return 0;
}

}  // namespace trocar::cli
