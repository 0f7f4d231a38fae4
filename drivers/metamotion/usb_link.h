#pragma once
// The MetaMotion S over USB (the R and RL take only power through theirs): a CDC ACM serial
// port, VID:PID 1915:D978, iSerial = the board's MAC without colons (MetaWear-SDK-Python's
// MetaWearUSB.scan greps for that VID:PID and reads the MAC from the serial number). Found
// with libusb (sysfs `serial` where we may not open the device), mapped to its tty through
// sysfs; data through the kernel's tty (/dev/ttyACM*, termios raw, 1 000 000 baud 8N1), framed
// `0x1F len payload 0x0A` with no escaping (usb_framing.h). No hot-plug: after a loss the
// session reconnects by the same name (a /dev/serial/by-id link or the serial survives a
// re-plug; /dev/ttyACMn may not).
// The tty rather than libusb bulk transfers: the kernel's cdc_acm driver owns the interface
// (detaching it needs privileges, races with ModemManager and leaves the port unusable to
// everything else), the tty gives the same bytes with poll(), hang-up and permissions through
// the dialout group, and a pty stands in for it in tests.
// An unplug (read EOF / EIO / ENODEV, POLLHUP / POLLERR) makes read() throw LinkError(kLost).
// Access: the port belongs to group dialout; a udev rule names it and keeps ModemManager off:
//   SUBSYSTEM=="tty", ATTRS{idVendor}=="1915", ATTRS{idProduct}=="d978", GROUP="dialout",
//     MODE="0660", ENV{ID_MM_DEVICE_IGNORE}="1", SYMLINK+="metamotion-%s{serial}"
#include <atomic>
#include <functional>
#include <memory>
#include <thread>
#include <string>
#include <vector>

#include "drivers/metamotion/metawear_link.h"

struct libusb_context;  // <libusb.h>, kept out of this header

namespace trocar {

struct UsbLinkOptions {
  /// A tty path ("/dev/ttyACM0", "/dev/serial/by-id/...", a pty in tests) or the board's serial
  /// (its MAC without colons, any case; colons are ignored), looked up with libusb and sysfs.
  std::string device;
  int identify_timeout_ms = 1'000;  ///< for the "?\n" identity line
  int write_timeout_ms = 1'000;     ///< a write the port does not take in this long: kTimeout
};

/// Opens the port and identifies the board. Throws LinkError: kNoService (no such port),
/// kPermission (EACCES: the dialout group / the udev rule), kNotFound (no board with that
/// serial; the message lists what was found), kTimeout (no identity line), kProtocol (not a
/// tty, or a line that is not an identity).
/// The link's read() waits forever for a negative timeout_ms; its write() throws
/// std::invalid_argument for a size of 0 or above kMaxPacket.
std::unique_ptr<MetaWearLink> connectUsb(const UsbLinkOptions& options);

struct UsbBoardSighting {
  std::string serial, tty;  ///< tty "": no cdc_acm node bound (yet)
  int bus = 0, address = 0;
};
/// MetaMotion S boards on USB now. Never throws: no libusb context gives an empty list.
std::vector<UsbBoardSighting> listUsbBoards();

/// libusb's hot-plug: on_arrival runs (on the watcher's thread) whenever a MetaMotion S is
/// plugged in, so a board waiting out its reconnect back-off opens its port at once rather than
/// up to a back-off later. Inactive (never calls) where libusb has no hot-plug or no context;
/// the back-off alone then brings the board back. Never throws.
class UsbHotplugWatcher {
 public:
  explicit UsbHotplugWatcher(std::function<void()> on_arrival);
  ~UsbHotplugWatcher();
  UsbHotplugWatcher(const UsbHotplugWatcher&) = delete;
  UsbHotplugWatcher& operator=(const UsbHotplugWatcher&) = delete;
  bool active() const { return active_; }
  /// What libusb said when it could not watch ("" while active).
  const std::string& why() const { return why_; }

 private:
  friend struct UsbHotplugCallback;
  std::function<void()> on_arrival_;
  libusb_context* ctx_ = nullptr;
  int handle_ = 0;
  bool active_ = false;
  std::string why_;
  std::atomic<bool> stop_{false};
  std::thread thread_;
};

}  // namespace trocar
