#pragma once
// BlueZ 5.66 as the BLE link sees it, as our own sdbus-c++ service owning org.bluez on the
// (private) system bus: the ObjectManager at "/", /org/bluez/hci0 (Adapter1), devices under it
// (Device1) and, once connected, their GATT objects laid out as BlueZ does
// (dev_XX/service000c/char000d ...): the MetaWear service with its command and notify
// characteristics (WriteValue, StartNotify/PropertiesChanged, AcquireNotify on a SOCK_SEQPACKET
// socketpair) and Device Information. Each device hosts an EmulatedPeripheral
// (drivers/metamotion/board_emulator.h): writes go to command(), and the look-alike's thread
// calls advance() when nextEventNs() is due and sends what comes out as notifications.
// All D-Bus and peripheral work runs on one thread; the test's calls are posted to it and
// wait for it. Time is CLOCK_MONOTONIC.
#include <cstdint>
#include <functional>
#include <memory>
#include <string>

#include "drivers/metamotion/board_emulator.h"

namespace trocar {

struct LookalikeDeviceSpec {
  std::shared_ptr<EmulatedPeripheral> peripheral;  ///< its mac() and name() name the device
  bool known = true;  ///< in BlueZ's objects from the start; false: at StartDiscovery
  int16_t rssi = -60;
  bool metawear_service = true;           ///< false: a BLE device that is no MetaWear board
  bool offer_acquire_notify = true;       ///< the notify characteristic has NotifyAcquired
  int64_t resolve_delay_ns = 20'000'000;  ///< Connect -> ServicesResolved
  int stall_connect_ms = 0;  ///< Connect wedges the whole service this long (a stuck bluetoothd)
  std::string manufacturer = "MbientLab Inc", hardware = "0.4", serial = "0C1A2B";
};

struct BluezLookalikeOptions {
  bool adapter = true;  ///< false: BlueZ runs but lists no adapter
  bool powered = true;
  std::string adapter_address = "00:1A:7D:DA:71:13";
  int64_t discovery_delay_ns = 50'000'000;  ///< StartDiscovery -> unknown devices appear
};

/// What the look-alike saw, for tests to check.
struct BluezLookalikeStats {
  std::string discovery_transport;  ///< the last SetDiscoveryFilter's Transport
  int start_discovery = 0, stop_discovery = 0, connects = 0, refused = 0;
  bool discovering = false;
  uint64_t sent_fd = 0, sent_signal = 0;  ///< notifications through AcquireNotify / Value
  uint64_t dropped = 0;                   ///< notifications with nobody to take them
};

class BluezLookalike {
 public:
  /// Connects to DBUS_SYSTEM_BUS_ADDRESS and owns org.bluez. Throws sdbus::Error.
  explicit BluezLookalike(BluezLookalikeOptions options = {});
  ~BluezLookalike();
  BluezLookalike(const BluezLookalike&) = delete;
  BluezLookalike& operator=(const BluezLookalike&) = delete;

  void addDevice(LookalikeDeviceSpec spec);
  void removeDevice(const std::string& mac);
  /// The board went away: Connected/ServicesResolved false, HUP on an acquired fd, the
  /// peripheral forgets the connection.
  void disconnect(const std::string& mac);
  void refuseNextConnect(const std::string& mac);
  void setPowered(bool powered);
  bool connected(const std::string& mac);
  BluezLookalikeStats stats();
  /// Waits (bounded) until pred holds for the stats.
  bool waitFor(const std::function<bool(const BluezLookalikeStats&)>& pred, int timeout_ms);

  static constexpr const char* kAdapterPath = "/org/bluez/hci0";

 private:
  struct Impl;
  std::unique_ptr<Impl> impl_;
};

}  // namespace trocar
