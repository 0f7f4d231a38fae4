// trocar devices: the V4L2 capture devices of this machine (the first command a person runs
// when setting up a rig): path and stable aliases, driver, card, bus, every format with its
// sizes and rates, and whether trocard can stream from it. --emulated lists the devices of
// config/trocard-live-emulated.yaml's emulator instead (for a look without hardware).
#include <cstdio>
#include <memory>
#include <string>
#include <vector>

#include "drivers/v4l2/device_list.h"
#include "drivers/v4l2/emulator_feed.h"
#include "drivers/v4l2/v4l2_emulator.h"
#include "tools/trocar/args.h"
#include "tools/trocar/commands.h"

namespace trocar::cli {

int devices(int argc, char** argv) {
  const Args a(argc, argv, 2, {}, {"json", "emulated", "help"});
  if (a.has("help")) {
    std::printf(
        "usage: trocar devices [--json] [--emulated]\n"
        "Lists the V4L2 video devices (/dev/video*): driver, card, bus, formats with sizes and\n"
        "rates, and whether trocard can stream from each (VIDEO_CAPTURE + STREAMING and a format\n"
        "it converts: YUYV, UYVY, NV12, GREY, MJPEG). Probing only reads; it never changes a\n"
        "device's format. --emulated: the in-process emulator's two grabbers instead.\n"
        "Exit 0 when at least one device can stream, 1 when none can.\n");
    return 0;
  }
  std::unique_ptr<V4l2Emulator> emu;
  V4l2Sys* sys = &kernelV4l2();
  std::vector<std::string> paths;
  if (a.has("emulated")) {
    ClipSpec spec;
    spec.width = 640;
    spec.height = 360;
    spec.seconds = 0.1;
    emu = std::make_unique<V4l2Emulator>(std::shared_ptr<const EmulatorFeed>(simulatorFeed(spec)));
    for (const char* p : {"emulator:left", "emulator:right"}) {
      EmulatedDeviceSpec d;
      d.path = p;
      d.view = std::string(p) == "emulator:left" ? EmulatedView::kLeft : EmulatedView::kRight;
      emu->addDevice(d);
    }
    sys = emu.get();
    paths = emu->paths();
  } else {
    paths = videoNodes();
  }
  std::vector<DeviceListing> list;
  for (const std::string& p : paths) list.push_back(probeDevice(*sys, p));
  if (!emu) findAliases(&list);
  int usable = 0;
  for (const DeviceListing& d : list) usable += d.usable() ? 1 : 0;
  if (a.has("json")) {
    std::printf("[");
    for (size_t i = 0; i < list.size(); ++i)
      std::printf("%s%s", i ? "," : "", toJson(list[i]).c_str());
    std::printf("]\n");
  } else if (list.empty()) {
    std::printf(
        "no V4L2 devices (/dev/video* is empty): is the grabber plugged in, its driver "
        "loaded (lsmod | grep uvcvideo)?\n");
  } else {
    for (const DeviceListing& d : list) std::printf("%s", describe(d).c_str());
    std::printf("%d of %zu devices can stream\n", usable, list.size());
  }
  return usable > 0 ? 0 : 1;
}

}  // namespace trocar::cli
