// trocar: the command-line tool (simulate, info, export, replay, view, eval, study, calibrate,
// listen, record, devices, imu-probe). Exit codes: 0 success, 2 bad input or usage, 1 anything
// else.
#include <cstdio>
#include <cstring>
#include <exception>
#include <string>

#include "core/util/error.h"
#include "tools/trocar/commands.h"

namespace {
void usage(FILE* f) {
  std::fprintf(f,
               "usage: trocar <command> [options]\n\n"
               "commands:\n"
               "  simulate  write a synthetic laparoscopy sequence (EuRoC layout)\n"
               "  info      read a sequence back and print its summary\n"
               "  export    a copy of a sequence for other VIO systems (offsets taken out)\n"
               "  eval      compare an estimated trajectory with a sequence's ground truth\n"
               "  replay    run the odometry over a sequence, write a TUM trajectory\n"
               "  view      the paper's debug view of an estimate: tracks, checks, shaft lines\n"
               "  study     the paper's studies on simulated sequences (variants)\n"
               "  calibrate a rig's calibration from recordings of it (time offsets, extrinsics)\n"
               "  listen    receive the daemon's poses (shm, UDP, OpenIGTLink) and check them\n"
               "  record    write trocard's live inputs as a sequence (EuRoC layout)\n"
               "  devices   list the V4L2 capture devices and the MetaMotion boards (BLE, USB)\n"
               "  imu-probe connect one MetaMotion board, stream, print rates, jitter, means\n\n"
               "`trocar <command> --help` shows a command's options.\n");
}
}  // namespace

int main(int argc, char** argv) {
  if (argc < 2 || !std::strcmp(argv[1], "--help") || !std::strcmp(argv[1], "-h")) {
    usage(argc < 2 ? stderr : stdout);
    return argc < 2 ? 2 : 0;
  }
  const std::string cmd = argv[1];
  try {
    if (cmd == "simulate") return trocar::cli::simulate(argc, argv);
    if (cmd == "info") return trocar::cli::info(argc, argv);
    if (cmd == "export") return trocar::cli::exportCommand(argc, argv);
    if (cmd == "eval") return trocar::cli::eval(argc, argv);
    if (cmd == "replay") return trocar::cli::replay(argc, argv);
    if (cmd == "view") return trocar::cli::view(argc, argv);
    if (cmd == "study") return trocar::cli::study(argc, argv);
    if (cmd == "calibrate") return trocar::cli::calibrate(argc, argv);
    if (cmd == "listen") return trocar::cli::listen(argc, argv);
    if (cmd == "record") return trocar::cli::record(argc, argv);
    if (cmd == "devices") return trocar::cli::devices(argc, argv);
    if (cmd == "imu-probe") return trocar::cli::imuProbe(argc, argv);
    std::fprintf(stderr, "trocar: unknown command '%s'\n", cmd.c_str());
    usage(stderr);
    return 2;
  } catch (const trocar::InputError& e) {
    std::fprintf(stderr, "trocar %s: error: %s\n", cmd.c_str(), e.what());
    return 2;
  } catch (const std::exception& e) {
    std::fprintf(stderr, "trocar %s: failed: %s\n", cmd.c_str(), e.what());
    return 1;
  }
}
