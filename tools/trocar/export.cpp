// trocar export: a copy of a sequence that tools reading only the EuRoC/Kalibr files read
// right (core/io/sequence_export.h, docs/benchmark.md).
#include <cstdio>
#include <string>

#include "core/io/sequence_export.h"
#include "tools/trocar/args.h"
#include "tools/trocar/commands.h"

namespace trocar::cli {

int exportCommand(int argc, char** argv) {
  const Args a(argc, argv, 2, {"out"}, {"help", "synced", "raw", "force"});
  if (a.has("help") || a.positional().size() != 1 || !a.has("out") || !a.has("synced")) {
    std::fputs(
        "usage: trocar export SEQUENCE_DIR --synced --out DIR [--raw] [--force]\n\n"
        "Writes a copy of a sequence for systems that read the EuRoC and Kalibr files alone:\n"
        "every IMU, magnetometer and IR stamp moved back by its calibrated time offset\n"
        "(mav0/trocar.yaml), so that all streams are on the cameras' clock, and the IMU and\n"
        "magnetometer readings with each board's calibrated biases and scale taken out, so\n"
        "that imu.yaml's `model: calibrated` holds. Images are linked, not copied; ground\n"
        "truth is copied. See docs/benchmark.md.\n\n"
        "  --synced   move the stamps (required: the one kind of export there is)\n"
        "  --raw      keep the readings as recorded (biases and scale stay in trocar.yaml)\n"
        "  --out DIR  the copy (refused if it exists, unless --force)\n",
        a.has("help") ? stdout : stderr);
    return a.has("help") ? 0 : 2;
  }
  ExportOptions o;
  o.corrected = !a.has("raw");
  o.overwrite = a.has("force");
  const std::string out = a.get("out");
  const ExportSummary s = exportSequence(a.positional()[0], out, o);
  std::printf("exported %s -> %s (%s)\n", a.positional()[0].c_str(), out.c_str(),
              o.corrected ? "synced, readings corrected" : "synced, readings raw");
  std::printf(
      "  %lld frames (%lld hard-linked, %lld symbolic links), %lld IMU samples, %lld "
      "magnetometer samples, %lld IR poses, %lld ground-truth rows\n",
      static_cast<long long>(s.frames), static_cast<long long>(s.hard_links),
      static_cast<long long>(s.symbolic_links), static_cast<long long>(s.imu_samples),
      static_cast<long long>(s.mag_samples), static_cast<long long>(s.ir_poses),
      static_cast<long long>(s.ground_truth));
  return 0;
}

}  // namespace trocar::cli
