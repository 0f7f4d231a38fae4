#pragma once
// The MetaMotion S over USB (the R and RL take only power through theirs): a CDC ACM serial
// port, VID:PID 1915:D978, iSerial = the board's MAC without colons. Found with libusb (and
// hot-plug where libusb offers it); data through the kernel's tty (/dev/ttyACM*, termios raw,
// 1 000 000 baud 8N1), framed `0x1F len payload 0x0A` with no escaping (usb_framing.h).
// The tty rather than libusb bulk transfers: the kernel's cdc_acm driver owns the interface
// (detaching it needs privileges and races with ModemManager), and a pty stands in for it in
// tests. An unplug (read EOF / EIO, ENODEV) makes read() throw LinkError(kLost).
#include <memory>
#include <string>
#include <vector>

#include "drivers/metamotion/metawear_link.h"

namespace trocar {

struct UsbLinkOptions {
  /// A tty path ("/dev/ttyACM0", "/dev/serial/by-id/...", a pty in tests) or the board's serial
  /// (its MAC without colons, any case), looked up with libusb and sysfs.
  std::string device;
  int identify_timeout_ms = 1'000;  ///< for the "?\n" identity line
};

/// Opens the port and identifies the board. Throws LinkError.
std::unique_ptr<MetaWearLink> connectUsb(const UsbLinkOptions& options);

struct UsbBoardSighting {
  std::string serial, tty;  ///< tty "": no cdc_acm node bound (yet)
  int bus = 0, address = 0;
};
/// MetaMotion S boards on USB now. Never throws: no libusb context gives an empty list.
std::vector<UsbBoardSighting> listUsbBoards();

}  // namespace trocar
