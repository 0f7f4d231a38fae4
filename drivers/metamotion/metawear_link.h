#pragma once
// One connection to a MetaWear board, carrying the protocol's packets both ways and nothing
// else: BLE through BlueZ's D-Bus API (ble_link.h), the MetaMotion S's USB CDC serial port
// (usb_link.h), or the in-process look-alike (emulated_link.h). The board session
// (metamotion_board.h) speaks the protocol over it; a link knows packets, not registers.
#include <cstddef>
#include <cstdint>
#include <memory>
#include <stdexcept>
#include <string>

namespace trocar {

/// Why a link could not be made, or was lost. Each comes with one line naming what to do.
enum class LinkFault : uint8_t {
  kNone,
  kNoService,   ///< BlueZ not running (org.bluez not on the bus), no such serial port
  kNoAdapter,   ///< no Bluetooth adapter
  kAdapterOff,  ///< adapter powered off
  kNotFound,    ///< the board was not found (scan timed out, no such USB serial)
  kPermission,  ///< D-Bus policy or file permissions refused us
  kRefused,     ///< the board refused or dropped the connection attempt
  kLost,        ///< an established connection went away (disconnect, unplug, HUP)
  kTimeout,     ///< the board did not answer in time
  kProtocol,    ///< the board is not a MetaWear board (no MetaWear service, a bad reply)
  kCancelled,   ///< the caller gave up (a stop while connecting)
};
const char* toString(LinkFault f);

class LinkError : public std::runtime_error {
 public:
  LinkError(LinkFault f, const std::string& what) : std::runtime_error(what), fault_(f) {}
  LinkFault fault() const { return fault_; }

 private:
  LinkFault fault_;
};

/// The largest MetaWear packet: 20 bytes over BLE (MetaWear-SDK-Cpp metawearboard.cpp); USB
/// frames carry the same packets.
constexpr size_t kMaxPacket = 20;

/// One notification as it arrived, [module, register, (index), payload...], stamped with
/// CLOCK_MONOTONIC when the link read it (as close to the radio as user space gets).
struct LinkPacket {
  int64_t t_ns = 0;
  uint8_t size = 0;
  uint8_t data[kMaxPacket] = {};
};

/// What the transport knows of the board besides the protocol (BLE: the Device Information
/// service 0x180A; USB: the reply to "?\n"). Empty fields: not offered.
struct LinkDeviceInfo {
  std::string manufacturer, model_number, hardware, firmware, serial;
};

class MetaWearLink {
 public:
  virtual ~MetaWearLink() = default;
  /// Sends one command packet ([module, register, ...], at most kMaxPacket bytes).
  /// Throws LinkError (kLost when the connection is gone).
  virtual void write(const uint8_t* data, size_t size) = 0;
  /// Waits up to timeout_ms for the next notification: true with *p filled, false on timeout.
  /// Throws LinkError(kLost) once the connection is gone (the session reconnects).
  virtual bool read(LinkPacket* p, int timeout_ms) = 0;
  virtual LinkDeviceInfo deviceInfo() = 0;
  /// "BLE C8:4B:..:12 (hci0)", "USB /dev/ttyACM0 (serial C84B...)".
  virtual std::string describe() const = 0;
};

}  // namespace trocar
