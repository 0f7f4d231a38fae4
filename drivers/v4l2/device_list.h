#pragma once
// What `trocar devices` shows for each V4L2 node: who it is (driver, card, bus), whether it can
// stream video capture, and every format with its sizes and rates — the first thing a person
// checks when setting up a rig. Probing only reads (QUERYCAP and the ENUM_* ioctls); it never
// sets a format, so it does not disturb a device another process streams from.
#include <cstdint>
#include <string>
#include <vector>

#include "drivers/v4l2/v4l2_sys.h"

namespace trocar {

struct DeviceListing {
  std::string path;
  std::vector<std::string> aliases;  ///< /dev/v4l/by-id and by-path links to it
  std::string error;                 ///< why it could not be probed ("" when it could)
  std::string driver, card, bus;
  bool capture = false, streaming = false;
  struct Size {
    int width = 0, height = 0;
    std::vector<double> fps;  ///< discrete rates; empty when the driver lists none
  };
  struct Format {
    uint32_t fourcc = 0;
    std::string description;
    bool supported = false;  ///< a format trocar converts
    std::vector<Size> sizes;
  };
  std::vector<Format> formats;
  /// Capture, streaming, and at least one supported format.
  bool usable() const;
};

/// Probes one node through `sys`.
DeviceListing probeDevice(V4l2Sys& sys, const std::string& path);
/// The V4L2 nodes of this machine: /dev/video* in numeric order.
std::vector<std::string> videoNodes();
/// Fills each listing's aliases from /dev/v4l/by-id and /dev/v4l/by-path.
void findAliases(std::vector<DeviceListing>* listings);
/// Human-readable, several lines per device.
std::string describe(const DeviceListing& d);
/// One JSON object.
std::string toJson(const DeviceListing& d);

}  // namespace trocar
