// trocar devices: the V4L2 capture devices of this machine (the first command a person runs
// when setting up a rig): path and stable aliases, driver, card, bus, every format with its
// sizes and rates, and whether trocard can stream from it. --emulated lists the devices of
// config/trocard-live-emulated.yaml's emulator instead (for a look without hardware). Then the
// MetaMotion boards: those BlueZ knows or finds in a scan of --scan-seconds, and those on USB.
#include <cstdio>
#include <memory>
#include <string>
#include <vector>

#include "drivers/metamotion/ble_link.h"
#include "drivers/metamotion/usb_link.h"
#include "drivers/v4l2/device_list.h"
#include "drivers/v4l2/emulator_feed.h"
#include "drivers/v4l2/v4l2_emulator.h"
#include "tools/trocar/args.h"
#include "tools/trocar/commands.h"

namespace trocar::cli {
namespace {

struct Boards {
  std::vector<BleBoardSighting> ble;
  std::string ble_error;  ///< why BLE could not be asked (no BlueZ, no adapter, ...)
  std::vector<UsbBoardSighting> usb;
};

Boards findBoards(double scan_seconds, const std::string& adapter) {
  Boards b;
  try {
    b.ble = scanBle(scan_seconds, adapter);
  } catch (const LinkError& e) {
    b.ble_error = e.what();
  }
  b.usb = listUsbBoards();
  return b;
}

std::string quoted(const std::string& s) {
  std::string o = "\"";
  for (char c : s) {
    if (c == '"' || c == '\\') o += '\\';
    if (static_cast<unsigned char>(c) >= 0x20) o += c;
  }
  return o + "\"";
}

std::string toJson(const Boards& b) {
  std::string s = "{\"ble\": [";
  for (size_t i = 0; i < b.ble.size(); ++i) {
    const BleBoardSighting& x = b.ble[i];
    s += (i ? ", " : "") + std::string("{\"address\": ") + quoted(x.address) +
         ", \"name\": " + quoted(x.name) + ", \"adapter\": " + quoted(x.adapter) +
         ", \"rssi\": " + std::to_string(x.rssi) +
         ", \"connected\": " + (x.connected ? "true" : "false") + "}";
  }
  s += "], \"ble_error\": " + quoted(b.ble_error) + ", \"usb\": [";
  for (size_t i = 0; i < b.usb.size(); ++i) {
    const UsbBoardSighting& x = b.usb[i];
    s += (i ? ", " : "") + std::string("{\"serial\": ") + quoted(x.serial) +
         ", \"tty\": " + quoted(x.tty) + ", \"bus\": " + std::to_string(x.bus) +
         ", \"address\": " + std::to_string(x.address) + "}";
  }
  return s + "]}";
}

std::string describe(const Boards& b) {
  std::string s = "MetaMotion boards over BLE:";
  if (!b.ble_error.empty()) {
    s += " " + b.ble_error + "\n";
  } else if (b.ble.empty()) {
    s += " none known (--scan-seconds 5 to look for advertising boards)\n";
  } else {
    s += "\n";
    for (const BleBoardSighting& x : b.ble)
      s += "  " + x.address + "  " + x.name + "  (" + x.adapter + ")" +
           (x.rssi ? "  " + std::to_string(x.rssi) + " dBm" : "") +
           (x.connected ? "  connected" : "") + "\n";
  }
  s += "MetaMotion S on USB:";
  if (b.usb.empty()) return s + " none\n";
  s += "\n";
  for (const UsbBoardSighting& x : b.usb)
    s += "  serial " + x.serial + "  " + (x.tty.empty() ? "(no tty bound yet)" : x.tty) +
         "  bus " + std::to_string(x.bus) + " address " + std::to_string(x.address) + "\n";
  return s;
}

}  // namespace

int devices(int argc, char** argv) {
  const Args a(argc, argv, 2, {"scan-seconds", "adapter"}, {"json", "emulated", "help"});
  if (a.has("help")) {
    std::printf(
        "usage: trocar devices [--json] [--emulated] [--scan-seconds S] [--adapter hciN]\n"
        "Lists the V4L2 video devices (/dev/video*): driver, card, bus, formats with sizes and\n"
        "rates, and whether trocard can stream from each (VIDEO_CAPTURE + STREAMING and a format\n"
        "it converts: YUYV, UYVY, NV12, GREY, MJPEG). Probing only reads; it never changes a\n"
        "device's format. --emulated: the in-process emulator's two grabbers instead.\n"
        "Then the MetaMotion boards: over BLE those BlueZ knows, and those a scan of\n"
        "--scan-seconds (default 0: none) finds; on USB every MetaMotion S (1915:D978).\n"
        "--json: {\"video\": [...], \"metamotion\": {\"ble\": [...], \"usb\": [...]}}.\n"
        "Exit 0 when at least one video device can stream, 1 when none can.\n");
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
  const Boards boards = findBoards(a.number("scan-seconds", 0.0), a.get("adapter"));
  if (a.has("json")) {
    std::printf("{\"video\": [");
    for (size_t i = 0; i < list.size(); ++i)
      std::printf("%s%s", i ? "," : "", toJson(list[i]).c_str());
    std::printf("], \"metamotion\": %s}\n", toJson(boards).c_str());
    return usable > 0 ? 0 : 1;
  }
  if (list.empty()) {
    std::printf(
        "no V4L2 devices (/dev/video* is empty): is the grabber plugged in, its driver "
        "loaded (lsmod | grep uvcvideo)?\n");
  } else {
    for (const DeviceListing& d : list) std::printf("%s", describe(d).c_str());
    std::printf("%d of %zu devices can stream\n", usable, list.size());
  }
  std::printf("%s", describe(boards).c_str());
  return usable > 0 ? 0 : 1;
}

}  // namespace trocar::cli
