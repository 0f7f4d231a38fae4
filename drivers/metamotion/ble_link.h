#pragma once
// A MetaWear board over Bluetooth LE through BlueZ's D-Bus API (BlueZ 5.66, Debian 12), with
// sdbus-c++ on the system bus (DBUS_SYSTEM_BUS_ADDRESS when set, as sd-bus does):
//   Adapter1   SetDiscoveryFilter {Transport: le}, StartDiscovery / StopDiscovery (by name,
//              or a MAC not yet known to BlueZ), stopped when found or after scan_timeout
//   Device1    Connect, then wait for ServicesResolved
//   GATT       the MetaWear service 326a9000-85cb-9195-d9dd-464cfbbae75a, its command
//              characteristic 326a9001-... (WriteValue, type "command") and notify
//              characteristic 326a9006-... (AcquireNotify where offered: a SOCK_SEQPACKET fd
//              read here; else StartNotify and PropertiesChanged on Value); Device Information
//              0x180A read once
// BlueZ not running, no adapter, adapter off, board not found, D-Bus policy refusing us: a
// LinkError with one line naming what to do. A disconnect (Device1.Connected false, HUP on the
// notify fd) makes read() throw LinkError(kLost). Every D-Bus call has a timeout: a wedged
// bluetoothd gives kTimeout, never a hang.
// Stamps: AcquireNotify packets right after recv() in read(); PropertiesChanged ones in the
// signal handler on sdbus-c++'s thread, queued (1024, the oldest lost first and logged) for
// read(). The AcquireNotify socket holds what BlueZ's end of it buffers (about 280
// notifications at Linux's default wmem, ~0.9 s at 300/s, measured on the look-alike's
// socketpair): read() must keep up.
// write() and read() may be called from two threads; each from one thread at a time.
#include <atomic>
#include <memory>
#include <string>
#include <vector>

#include "drivers/metamotion/metawear_link.h"

namespace trocar {

struct BleLinkOptions {
  std::string address;  ///< "C8:4B:..." (any case), or a name to scan for ("MetaWear")
  std::string adapter;  ///< "hci0"; "": the first adapter BlueZ lists
  int scan_timeout_ms = 10'000;
  int connect_timeout_ms = 10'000;  ///< Device1.Connect, then ServicesResolved, each
  bool prefer_acquire_notify = true;  ///< false: StartNotify + PropertiesChanged even if offered
  /// Set (by a stopping owner): a scan or a wait for the services ends within 50 ms
  /// (LinkFault::kCancelled). BlueZ's Connect call itself still takes up to connect_timeout_ms.
  const std::atomic<bool>* cancel = nullptr;
};

/// Connects (discovering first when needed). Throws LinkError.
std::unique_ptr<MetaWearLink> connectBle(const BleLinkOptions& options);

/// A MetaWear board BlueZ knows or found in a scan of `seconds` (0: no scan, only known ones).
struct BleBoardSighting {
  std::string address, name, adapter;
  int rssi = 0;  ///< dBm; 0: unknown
  bool connected = false;
};
/// Boards advertising the MetaWear service (or named "MetaWear" / "MetaMotion..."), on adapter
/// ("": all adapters BlueZ has; the first one scans). Throws LinkError when BlueZ or an adapter
/// is missing, or (seconds > 0) the adapter is off.
std::vector<BleBoardSighting> scanBle(double seconds, const std::string& adapter = "");

}  // namespace trocar
