#include "drivers/metamotion/ble_link.h"

#include <poll.h>
#include <sdbus-c++/sdbus-c++.h>
#include <spdlog/spdlog.h>
#include <sys/eventfd.h>
#include <sys/socket.h>
#include <unistd.h>

#include <algorithm>
#include <array>
#include <atomic>
#include <cctype>
#include <cerrno>
#include <chrono>
#include <condition_variable>
#include <cstring>
#include <ctime>
#include <functional>
#include <map>
#include <mutex>
#include <optional>

namespace trocar {
namespace {

constexpr const char* kBluez = "org.bluez";
constexpr const char* kObjectManager = "org.freedesktop.DBus.ObjectManager";
constexpr const char* kAdapterIf = "org.bluez.Adapter1";
constexpr const char* kDeviceIf = "org.bluez.Device1";
constexpr const char* kServiceIf = "org.bluez.GattService1";
constexpr const char* kCharIf = "org.bluez.GattCharacteristic1";
constexpr const char* kMwService = "326a9000-85cb-9195-d9dd-464cfbbae75a";
constexpr const char* kMwCommand = "326a9001-85cb-9195-d9dd-464cfbbae75a";
constexpr const char* kMwNotify = "326a9006-85cb-9195-d9dd-464cfbbae75a";
constexpr const char* kDisService = "0000180a-0000-1000-8000-00805f9b34fb";

// BlueZ answers in milliseconds when healthy; these bound a stalled bluetoothd.
constexpr auto kQueryTimeout = std::chrono::seconds(5);
constexpr auto kWriteTimeout = std::chrono::seconds(2);
constexpr auto kTeardownTimeout = std::chrono::seconds(1);
constexpr size_t kQueueCapacity = 1024;  ///< PropertiesChanged notifications awaiting read()

using Props = std::map<std::string, sdbus::Variant>;
using Ifaces = std::map<std::string, Props>;
using Objects = std::map<sdbus::ObjectPath, Ifaces>;

int64_t monoNs() {
  timespec ts{};
  clock_gettime(CLOCK_MONOTONIC, &ts);
  return int64_t{ts.tv_sec} * 1'000'000'000 + ts.tv_nsec;
}

std::string lower(std::string s) {
  for (char& c : s) c = static_cast<char>(std::tolower(static_cast<unsigned char>(c)));
  return s;
}

std::string upper(std::string s) {
  for (char& c : s) c = static_cast<char>(std::toupper(static_cast<unsigned char>(c)));
  return s;
}

bool isMac(const std::string& s) {
  if (s.size() != 17) return false;
  for (size_t i = 0; i < s.size(); ++i) {
    if (i % 3 == 2 ? s[i] != ':' : !std::isxdigit(static_cast<unsigned char>(s[i]))) return false;
  }
  return true;
}

std::string leaf(const std::string& path) { return path.substr(path.rfind('/') + 1); }

// One line, whatever BlueZ put in its message.
std::string oneLine(std::string s) {
  std::replace(s.begin(), s.end(), '\n', ' ');
  return s;
}

const Props* findIface(const Ifaces& ifaces, const char* name) {
  auto it = ifaces.find(name);
  return it == ifaces.end() ? nullptr : &it->second;
}

template <typename T>
T prop(const Props& p, const char* name, T fallback = {}) {
  auto it = p.find(name);
  if (it == p.end() || !it->second.containsValueOfType<T>()) return fallback;
  return it->second.get<T>();
}

bool isTimeout(const std::string& name) {
  return name == "org.freedesktop.DBus.Error.Timeout" ||
         name == "org.freedesktop.DBus.Error.NoReply" ||
         name == "org.freedesktop.DBus.Error.TimedOut";
}

// The D-Bus-level faults every call can meet, as the LinkError naming what to do.
LinkError fromDbus(const sdbus::Error& e, const std::string& doing) {
  const std::string& n = e.getName();
  // Not running; on a real system also bus activation of bluetooth.service failing (unit
  // disabled or masked).
  if (n == "org.freedesktop.DBus.Error.ServiceUnknown" ||
      n == "org.freedesktop.DBus.Error.NameHasNoOwner" ||
      n.rfind("org.freedesktop.DBus.Error.Spawn", 0) == 0 ||
      n.rfind("org.freedesktop.systemd1.", 0) == 0) {
    return LinkError(LinkFault::kNoService,
                     "BlueZ is not running (nothing owns org.bluez on the system bus): "
                     "systemctl start bluetooth");
  }
  if (n == "org.freedesktop.DBus.Error.AccessDenied") {
    return LinkError(LinkFault::kPermission,
                     "D-Bus policy refuses us access to BlueZ (" + doing +
                         "): for the service install systemd/trocar-bluez.conf in "
                         "/etc/dbus-1/system.d/ (docs/hardware.md); for a person, add them to "
                         "the bluetooth group (usermod -aG bluetooth $USER)");
  }
  if (isTimeout(n)) {
    return LinkError(
        LinkFault::kTimeout,
        "BlueZ did not answer " + doing + " in time: check bluetoothd (journalctl -u bluetooth)");
  }
  return LinkError(LinkFault::kRefused,
                   "BlueZ refused " + doing + ": " + oneLine(e.getMessage()) + " (" + n + ")");
}

/// What the link hears from the bus thread: notifications of its characteristic, the device
/// going away. Called on sdbus-c++'s event loop thread.
class BusSink {
 public:
  virtual ~BusSink() = default;
  virtual void onValue(const std::vector<uint8_t>& value, int64_t t_ns) = 0;
  virtual void onDisconnected() = 0;
  std::string device_path, notify_path;
};

/// The system bus and BlueZ's objects as last heard: GetManagedObjects, then kept current from
/// InterfacesAdded/Removed and PropertiesChanged on sdbus-c++'s event loop thread.
class BluezClient {
 public:
  BluezClient();
  ~BluezClient();
  Objects snapshot() {
    std::lock_guard lock(m_);
    return objects_;
  }
  /// Waits until pred holds for the objects (re-checked at each change), up to timeout_ms or
  /// until *cancel is set (looked at every 50 ms: nobody notifies it).
  bool waitFor(const std::function<bool(const Objects&)>& pred, int timeout_ms,
               const std::atomic<bool>* cancel = nullptr);
  sdbus::IProxy& proxy(const std::string& path);
  void setSink(BusSink* sink) {
    std::lock_guard lock(m_);
    sink_ = sink;
  }
  /// Runs fn under the lock the bus thread holds while it calls the sink.
  void withSinkLocked(const std::function<void()>& fn) {
    std::lock_guard lock(m_);
    fn();
  }

 private:
  void loadObjects();
  void onPropertiesChanged(sdbus::Message& msg);
  void onInterfacesAdded(sdbus::Message& msg);
  void onInterfacesRemoved(sdbus::Message& msg);

  std::unique_ptr<sdbus::IConnection> conn_;
  std::vector<sdbus::Slot> matches_;
  std::mutex m_;
  std::condition_variable cv_;
  Objects objects_;
  BusSink* sink_ = nullptr;
  std::mutex proxies_m_;
  std::map<std::string, std::unique_ptr<sdbus::IProxy>> proxies_;
};

BluezClient::BluezClient() {
  try {
    conn_ = sdbus::createSystemBusConnection();
  } catch (const sdbus::Error& e) {
    throw LinkError(LinkFault::kNoService, "cannot reach the system D-Bus (" +
                                               oneLine(e.getMessage()) +
                                               "): is dbus running? (systemctl status dbus)");
  }
  const std::string from = "type='signal',sender='org.bluez',";
  matches_.push_back(conn_->addMatch(
      from + "interface='org.freedesktop.DBus.Properties',member='PropertiesChanged'",
      [this](sdbus::Message& m) { onPropertiesChanged(m); }));
  matches_.push_back(
      conn_->addMatch(from + "interface='" + kObjectManager + "',member='InterfacesAdded'",
                      [this](sdbus::Message& m) { onInterfacesAdded(m); }));
  matches_.push_back(
      conn_->addMatch(from + "interface='" + kObjectManager + "',member='InterfacesRemoved'",
                      [this](sdbus::Message& m) { onInterfacesRemoved(m); }));
  loadObjects();
  conn_->enterEventLoopAsync();
}

BluezClient::~BluezClient() {
  try {
    conn_->leaveEventLoop();
  } catch (...) {  // never throws from a destructor
  }
  matches_.clear();
  proxies_.clear();
}

// Called before the event loop runs: the signals our matches catch meanwhile wait in sd-bus's
// queue and apply on top of this snapshot, in order, once the loop starts.
void BluezClient::loadObjects() {
  Objects objects;
  try {
    proxy("/")
        .callMethod("GetManagedObjects")
        .onInterface(kObjectManager)
        .withTimeout(kQueryTimeout)
        .storeResultsTo(objects);
  } catch (const sdbus::Error& e) {
    throw fromDbus(e, "listing its objects");
  }
  std::lock_guard lock(m_);
  objects_ = std::move(objects);
}

bool BluezClient::waitFor(const std::function<bool(const Objects&)>& pred, int timeout_ms,
                          const std::atomic<bool>* cancel) {
  using Clock = std::chrono::steady_clock;
  const Clock::time_point deadline =
      Clock::now() + std::chrono::milliseconds(std::max(timeout_ms, 0));
  std::unique_lock lock(m_);
  while (!pred(objects_)) {
    const Clock::time_point now = Clock::now();
    if (now >= deadline || (cancel && cancel->load(std::memory_order_relaxed))) return false;
    cv_.wait_until(lock, std::min(deadline, now + std::chrono::milliseconds(50)));
  }
  return true;
}

sdbus::IProxy& BluezClient::proxy(const std::string& path) {
  std::lock_guard lock(proxies_m_);
  auto& p = proxies_[path];
  if (!p) p = sdbus::createProxy(*conn_, kBluez, path);
  return *p;
}

void BluezClient::onPropertiesChanged(sdbus::Message& msg) {
  const int64_t t_ns = monoNs();  // a notification's stamp: as soon as the bus hands it over
  const std::string path = msg.getPath();
  std::string iface;
  Props changed;
  std::vector<std::string> invalidated;
  msg >> iface >> changed >> invalidated;
  std::lock_guard lock(m_);
  if (sink_ && iface == kCharIf && path == sink_->notify_path) {
    auto v = changed.find("Value");
    if (v != changed.end() && v->second.containsValueOfType<std::vector<uint8_t>>()) {
      sink_->onValue(v->second.get<std::vector<uint8_t>>(), t_ns);
      changed.erase(v);  // not cached: the queue holds it
    }
  }
  if (sink_ && iface == kDeviceIf && path == sink_->device_path &&
      !prop<bool>(changed, "Connected", true)) {
    sink_->onDisconnected();
  }
  auto& props = objects_[sdbus::ObjectPath(path)][iface];
  for (auto& [name, value] : changed) props[name] = std::move(value);
  for (const auto& name : invalidated) props.erase(name);
  cv_.notify_all();
}

void BluezClient::onInterfacesAdded(sdbus::Message& msg) {
  sdbus::ObjectPath path;
  Ifaces ifaces;
  msg >> path >> ifaces;
  std::lock_guard lock(m_);
  auto& known = objects_[path];
  for (auto& [name, props] : ifaces) {
    for (auto& [prop_name, value] : props) known[name][prop_name] = std::move(value);
  }
  cv_.notify_all();
}

void BluezClient::onInterfacesRemoved(sdbus::Message& msg) {
  sdbus::ObjectPath path;
  std::vector<std::string> ifaces;
  msg >> path >> ifaces;
  std::lock_guard lock(m_);
  auto it = objects_.find(path);
  if (it == objects_.end()) return;
  for (const auto& name : ifaces) it->second.erase(name);
  if (it->second.empty()) objects_.erase(it);
  cv_.notify_all();
}

// ---------------------------------------------------------------------------------------------
// Adapter and device look-up, discovery.

std::string pickAdapter(const Objects& objects, const std::string& wanted, bool need_power) {
  for (const auto& [path, ifaces] : objects) {
    const Props* a = findIface(ifaces, kAdapterIf);
    if (!a || (!wanted.empty() && leaf(path) != wanted)) continue;
    if (need_power && !prop<bool>(*a, "Powered")) {
      throw LinkError(LinkFault::kAdapterOff,
                      "Bluetooth adapter " + leaf(path) +
                          " is powered off: power it on: bluetoothctl power on "
                          "(and rfkill unblock bluetooth if it is blocked)");
    }
    return path;
  }
  if (!wanted.empty()) {
    throw LinkError(LinkFault::kNoAdapter, "BlueZ has no Bluetooth adapter " + wanted +
                                               ": check the adapter name with bluetoothctl list");
  }
  throw LinkError(LinkFault::kNoAdapter,
                  "BlueZ has no Bluetooth adapter: plug one in and check it "
                  "with bluetoothctl list");
}

bool isUnder(const std::string& path, const std::string& parent) {
  return path.size() > parent.size() && path.compare(0, parent.size(), parent) == 0 &&
         path[parent.size()] == '/';
}

bool isMetaWear(const Props& dev) {
  const auto uuids = prop<std::vector<std::string>>(dev, "UUIDs");
  const std::string name = prop<std::string>(dev, "Name");
  return std::any_of(uuids.begin(), uuids.end(),
                     [](const std::string& u) { return lower(u) == kMwService; }) ||
         name == "MetaWear" || name.rfind("MetaMotion", 0) == 0;
}

/// The device object BlueZ has for options.address (a MAC or a name), "" if none yet.
std::string matchDevice(const Objects& objects, const std::string& adapter,
                        const std::string& address) {
  if (isMac(address)) {
    std::string path = adapter + "/dev_" + upper(address);
    std::replace(path.begin() + static_cast<long>(adapter.size()), path.end(), ':', '_');
    auto it = objects.find(sdbus::ObjectPath(path));
    return it != objects.end() && findIface(it->second, kDeviceIf) ? path : "";
  }
  std::string best;
  int16_t best_rssi = INT16_MIN;
  for (const auto& [path, ifaces] : objects) {
    const Props* d = findIface(ifaces, kDeviceIf);
    if (!d || !isUnder(path, adapter)) continue;
    if (prop<std::string>(*d, "Name") != address && prop<std::string>(*d, "Alias") != address)
      continue;
    const auto rssi = prop<int16_t>(*d, "RSSI", INT16_MIN + 1);  // the strongest advertiser wins
    if (rssi > best_rssi) {
      best = path;
      best_rssi = rssi;
    }
  }
  return best;
}

/// An LE discovery session: filter, start, and stop on scope exit, however it ends.
class Discovery {
 public:
  Discovery(BluezClient& bus, const std::string& adapter) : bus_(bus), adapter_(adapter) {
    try {
      auto& a = bus_.proxy(adapter_);
      a.callMethod("SetDiscoveryFilter")
          .onInterface(kAdapterIf)
          .withTimeout(kQueryTimeout)
          .withArguments(Props{{"Transport", sdbus::Variant(std::string("le"))}});
      a.callMethod("StartDiscovery").onInterface(kAdapterIf).withTimeout(kQueryTimeout);
    } catch (const sdbus::Error& e) {
      if (e.getName() == "org.bluez.Error.NotReady") {
        throw LinkError(LinkFault::kAdapterOff,
                        "Bluetooth adapter " + leaf(adapter_) +
                            " is not ready to scan: power it on: bluetoothctl power on");
      }
      if (e.getName() != "org.bluez.Error.InProgress") throw fromDbus(e, "starting LE discovery");
    }
  }
  ~Discovery() {
    try {
      bus_.proxy(adapter_)
          .callMethod("StopDiscovery")
          .onInterface(kAdapterIf)
          .withTimeout(kTeardownTimeout);
    } catch (...) {  // best effort: BlueZ also ends our session when we leave the bus
    }
  }
  Discovery(const Discovery&) = delete;
  Discovery& operator=(const Discovery&) = delete;

 private:
  BluezClient& bus_;
  std::string adapter_;
};

std::string findDevice(BluezClient& bus, const std::string& adapter, const BleLinkOptions& o) {
  if (std::string known = matchDevice(bus.snapshot(), adapter, o.address); !known.empty())
    return known;
  std::string found;
  {
    Discovery scan(bus, adapter);
    bus.waitFor(
        [&](const Objects& objects) {
          return !(found = matchDevice(objects, adapter, o.address)).empty();
        },
        o.scan_timeout_ms, o.cancel);
  }
  if (found.empty() && o.cancel && o.cancel->load())
    throw LinkError(LinkFault::kCancelled, "scan for " + o.address + " cancelled");
  if (found.empty()) {
    char secs[32];
    std::snprintf(secs, sizeof secs, "%.1f", o.scan_timeout_ms / 1000.0);
    throw LinkError(LinkFault::kNotFound, "MetaWear board " + o.address + " not found on " +
                                              leaf(adapter) + " after " + secs +
                                              " s of LE scanning: wake it (press its "
                                              "button), bring it closer, or check the address");
  }
  return found;
}

// ---------------------------------------------------------------------------------------------
// The link.

struct GattPaths {
  std::string command, notify;
  bool notify_acquirable = false;
  std::map<std::string, std::string> dis;  ///< Device Information: uuid -> characteristic path
};

std::string macOf(const std::string& device_path) {
  std::string mac = leaf(device_path).substr(4);  // dev_C8_4B_...
  std::replace(mac.begin(), mac.end(), '_', ':');
  return mac;
}

/// The MetaWear and Device Information characteristics of device, or kProtocol.
GattPaths findGatt(const Objects& objects, const std::string& device) {
  std::string mw, dis;
  for (const auto& [path, ifaces] : objects) {
    const Props* s = findIface(ifaces, kServiceIf);
    if (!s || prop<sdbus::ObjectPath>(*s, "Device") != device) continue;
    const std::string uuid = lower(prop<std::string>(*s, "UUID"));
    if (uuid == kMwService) mw = path;
    if (uuid == kDisService) dis = path;
  }
  GattPaths g;
  for (const auto& [path, ifaces] : objects) {
    const Props* c = findIface(ifaces, kCharIf);
    if (!c) continue;
    const std::string service = prop<sdbus::ObjectPath>(*c, "Service");
    const std::string uuid = lower(prop<std::string>(*c, "UUID"));
    if (!mw.empty() && service == mw && uuid == kMwCommand) g.command = path;
    if (!mw.empty() && service == mw && uuid == kMwNotify) {
      g.notify = path;
      g.notify_acquirable =
          c->count("NotifyAcquired") > 0;  // BlueZ lists it where AcquireNotify works
    }
    if (!dis.empty() && service == dis) g.dis[uuid] = path;
  }
  if (g.command.empty() || g.notify.empty()) {
    throw LinkError(LinkFault::kProtocol,
                    macOf(device) + " has no MetaWear service (" + std::string(kMwService) +
                        " with its command and notify characteristics): not a "
                        "MetaWear board, or BlueZ's GATT cache is stale (bluetoothctl "
                        "remove the device and retry)");
  }
  return g;
}

class BleLink final : public MetaWearLink, private BusSink {
 public:
  BleLink(std::unique_ptr<BluezClient> bus, std::string adapter, std::string device,
          BleLinkOptions o);
  ~BleLink() override;
  void open();
  void write(const uint8_t* data, size_t size) override;
  bool read(LinkPacket* p, int timeout_ms) override;
  LinkDeviceInfo deviceInfo() override { return info_; }
  std::string describe() const override { return "BLE " + mac_ + " (" + leaf(adapter_) + ")"; }

 private:
  void onValue(const std::vector<uint8_t>& value, int64_t t_ns) override;
  void onDisconnected() override;
  void connectDevice();
  void callConnect();
  void connectFailed(const sdbus::Error& e) const;
  void readDeviceInfo(const GattPaths& g);
  void startNotifications(const GattPaths& g);
  bool popQueued(LinkPacket* p);
  bool recvOne(LinkPacket* p);
  void wake();
  LinkError lost(const std::string& why) const {
    return LinkError(LinkFault::kLost, "lost the BLE connection to " + mac_ + " (" + why +
                                           "): reconnect; keep the board in range and charged");
  }

  BleLinkOptions opt_;
  std::string adapter_, device_, mac_, command_path_;
  LinkDeviceInfo info_;
  int event_fd_ = -1;   ///< written by the bus thread: a notification queued, or the device gone
  int notify_fd_ = -1;  ///< AcquireNotify's socket, one notification per packet
  bool notifying_ = false;
  std::atomic<bool> lost_{false};
  std::mutex qm_;
  std::array<LinkPacket, kQueueCapacity>
      queue_{};  ///< preallocated: the bus thread never allocates
  size_t q_head_ = 0, q_size_ = 0;
  uint64_t q_overflow_ = 0, q_overflow_logged_ = 0;
  std::unique_ptr<BluezClient> bus_;  ///< last member: its event loop stops before the rest goes
};

BleLink::BleLink(std::unique_ptr<BluezClient> bus, std::string adapter, std::string device,
                 BleLinkOptions o)
    : opt_(std::move(o)),
      adapter_(std::move(adapter)),
      device_(std::move(device)),
      mac_(macOf(device_)),
      bus_(std::move(bus)) {
  event_fd_ = ::eventfd(0, EFD_NONBLOCK | EFD_CLOEXEC);
  if (event_fd_ < 0)
    throw LinkError(LinkFault::kProtocol, std::string("eventfd: ") + std::strerror(errno));
  device_path = device_;
}

void BleLink::open() {
  connectDevice();
  const GattPaths g = findGatt(bus_->snapshot(), device_);
  command_path_ = g.command;
  readDeviceInfo(g);
  startNotifications(g);
}

// What a failed Device1.Connect means (AlreadyConnected is no failure: returns).
void BleLink::connectFailed(const sdbus::Error& e) const {
  const std::string& n = e.getName();
  if (isTimeout(n)) {
    throw LinkError(LinkFault::kTimeout,
                    "connecting to " + mac_ + " timed out after " +
                        std::to_string(opt_.connect_timeout_ms) +
                        " ms: is the board in range and awake (press its button)?");
  }
  if (n.rfind("org.bluez.Error.", 0) == 0 && n != "org.bluez.Error.AlreadyConnected") {
    throw LinkError(LinkFault::kRefused, "BlueZ could not connect to " + mac_ + ": " +
                                             oneLine(e.getMessage()) + " (" + n +
                                             "); retry, or reset the board (press its button)");
  }
  if (n != "org.bluez.Error.AlreadyConnected") throw fromDbus(e, "connecting to " + mac_);
}

// Device1.Connect, asynchronously: a cancel (a stop) need not wait out connect_timeout_ms
// while BlueZ tries, or sits on the call. The reply is shared with the bus thread's callback,
// which may still run after a cancel.
void BleLink::callConnect() {
  struct Reply {
    std::mutex m;
    std::condition_variable cv;
    bool done = false;
    std::optional<sdbus::Error> error;
  };
  auto reply = std::make_shared<Reply>();
  sdbus::PendingAsyncCall call;
  try {
    call = bus_->proxy(device_)
               .callMethodAsync("Connect")
               .onInterface(kDeviceIf)
               .withTimeout(std::chrono::milliseconds(opt_.connect_timeout_ms))
               .uponReplyInvoke([reply](const sdbus::Error* e) {
                 std::lock_guard lock(reply->m);
                 if (e) reply->error = *e;
                 reply->done = true;
                 reply->cv.notify_all();
               });
  } catch (const sdbus::Error& e) {  // not even sent
    connectFailed(e);
    return;
  }
  std::unique_lock lock(reply->m);
  while (!reply->done) {
    if (opt_.cancel && opt_.cancel->load()) {
      lock.unlock();
      call.cancel();
      throw LinkError(LinkFault::kCancelled, "connecting to " + mac_ + " cancelled");
    }
    reply->cv.wait_for(lock, std::chrono::milliseconds(50));
  }
  if (reply->error) connectFailed(*reply->error);
}

void BleLink::connectDevice() {
  bus_->setSink(this);
  callConnect();
  const bool resolved = bus_->waitFor(
      [this](const Objects& objects) {
        auto it = objects.find(sdbus::ObjectPath(device_));
        const Props* d = it == objects.end() ? nullptr : findIface(it->second, kDeviceIf);
        return lost_ || (d && prop<bool>(*d, "ServicesResolved"));
      },
      opt_.connect_timeout_ms, opt_.cancel);
  if (lost_) {
    throw LinkError(LinkFault::kRefused,
                    mac_ +
                        " dropped the connection while BlueZ resolved its services: "
                        "retry, or reset the board (press its button)");
  }
  if (!resolved && opt_.cancel && opt_.cancel->load())
    throw LinkError(LinkFault::kCancelled, "connecting to " + mac_ + " cancelled");
  if (!resolved) {
    throw LinkError(LinkFault::kTimeout,
                    mac_ + " connected but BlueZ did not resolve its GATT services within " +
                        std::to_string(opt_.connect_timeout_ms) + " ms: retry");
  }
}

void BleLink::readDeviceInfo(const GattPaths& g) {
  auto read = [&](uint16_t short_uuid) -> std::string {
    char uuid[40];
    std::snprintf(uuid, sizeof uuid, "0000%04x-0000-1000-8000-00805f9b34fb", short_uuid);
    auto it = g.dis.find(uuid);
    if (it == g.dis.end()) return {};
    std::vector<uint8_t> v;
    try {
      bus_->proxy(it->second)
          .callMethod("ReadValue")
          .onInterface(kCharIf)
          .withTimeout(kQueryTimeout)
          .withArguments(Props{})
          .storeResultsTo(v);
    } catch (const sdbus::Error&) {  // a field the board does not give: left empty
      return {};
    }
    return {v.begin(), v.end()};
  };
  info_.manufacturer = read(0x2a29);
  info_.model_number = read(0x2a24);
  info_.hardware = read(0x2a27);
  info_.firmware = read(0x2a26);
  info_.serial = read(0x2a25);
}

// AcquireNotify gives one socket packet per notification, past D-Bus; StartNotify sends each as
// a PropertiesChanged signal, which BlueZ users report merging or dropping at rate.
void BleLink::startNotifications(const GattPaths& g) {
  bus_->withSinkLocked([&] { notify_path = g.notify; });  // the bus thread reads it
  auto& ch = bus_->proxy(g.notify);
  if (opt_.prefer_acquire_notify && g.notify_acquirable) {
    try {
      sdbus::UnixFd fd;
      uint16_t mtu = 0;
      ch.callMethod("AcquireNotify")
          .onInterface(kCharIf)
          .withTimeout(kQueryTimeout)
          .withArguments(Props{})
          .storeResultsTo(fd, mtu);
      notify_fd_ = fd.release();
      return;
    } catch (const sdbus::Error& e) {
      if (e.getName().rfind("org.bluez.Error.", 0) != 0)
        throw fromDbus(e, "acquiring notifications");
    }  // NotPermitted (someone else holds it), NotSupported: StartNotify instead
  }
  try {
    ch.callMethod("StartNotify").onInterface(kCharIf).withTimeout(kQueryTimeout);
    notifying_ = true;
  } catch (const sdbus::Error& e) {
    throw fromDbus(e, "starting notifications from " + mac_);
  }
}

BleLink::~BleLink() {
  bus_->setSink(nullptr);
  if (notify_fd_ >= 0) ::close(notify_fd_);  // BlueZ sees the HUP and stops notifying
  try {
    if (notifying_) {
      bus_->proxy(notify_path)
          .callMethod("StopNotify")
          .onInterface(kCharIf)
          .withTimeout(kTeardownTimeout);
    }
  } catch (...) {  // best effort: the board may be gone already
  }
  try {
    bus_->proxy(device_)
        .callMethod("Disconnect")
        .onInterface(kDeviceIf)
        .withTimeout(kTeardownTimeout);
  } catch (...) {
  }
  ::close(event_fd_);
}

void BleLink::wake() {
  const uint64_t one = 1;
  (void)!::write(event_fd_, &one, sizeof one);
}

void BleLink::onValue(const std::vector<uint8_t>& value, int64_t t_ns) {
  {
    std::lock_guard lock(qm_);
    if (q_size_ == queue_.size()) {  // read() is behind: the oldest goes, as on the board
      q_head_ = (q_head_ + 1) % queue_.size();
      --q_size_;
      ++q_overflow_;
    }
    LinkPacket& p = queue_[(q_head_ + q_size_) % queue_.size()];
    p.t_ns = t_ns;
    p.size = static_cast<uint8_t>(std::min(value.size(), kMaxPacket));
    std::copy_n(value.begin(), p.size, p.data);
    ++q_size_;
  }
  wake();
}

void BleLink::onDisconnected() {
  lost_ = true;
  wake();
}

bool BleLink::popQueued(LinkPacket* p) {
  std::lock_guard lock(qm_);
  if (q_overflow_ != q_overflow_logged_) {
    spdlog::warn("{}: {} notifications lost: read() fell {} behind", describe(),
                 q_overflow_ - q_overflow_logged_, kQueueCapacity);
    q_overflow_logged_ = q_overflow_;
  }
  if (q_size_ == 0) return false;
  *p = queue_[q_head_];
  q_head_ = (q_head_ + 1) % queue_.size();
  --q_size_;
  return true;
}

bool BleLink::recvOne(LinkPacket* p) {
  uint8_t buf[256];  // bigger than any notification: a longer one is cut, never split
  const ssize_t n = ::recv(notify_fd_, buf, sizeof buf, MSG_DONTWAIT);
  const int64_t t_ns = monoNs();
  if (n > 0) {
    p->t_ns = t_ns;
    p->size = static_cast<uint8_t>(std::min(static_cast<size_t>(n), kMaxPacket));
    std::memcpy(p->data, buf, p->size);
    return true;
  }
  if (n == 0) throw lost("BlueZ closed the notification socket");
  if (errno == EAGAIN || errno == EINTR) return false;
  throw lost(std::string("notification socket: ") + std::strerror(errno));
}

bool BleLink::read(LinkPacket* p, int timeout_ms) {
  const int64_t deadline = monoNs() + int64_t{timeout_ms} * 1'000'000;
  for (;;) {
    if (popQueued(p)) return true;
    if (notify_fd_ >= 0 && recvOne(p)) return true;
    if (lost_) throw lost("the board disconnected");
    pollfd fds[2] = {{event_fd_, POLLIN, 0}, {notify_fd_, POLLIN, 0}};
    const int64_t left_ms = (deadline - monoNs() + 999'999) / 1'000'000;
    if (timeout_ms >= 0 && left_ms <= 0) return false;
    const int r =
        ::poll(fds, notify_fd_ >= 0 ? 2 : 1, timeout_ms < 0 ? -1 : static_cast<int>(left_ms));
    if (r < 0 && errno != EINTR) throw lost(std::string("poll: ") + std::strerror(errno));
    uint64_t n;
    (void)!::read(event_fd_, &n, sizeof n);
  }
}

void BleLink::write(const uint8_t* data, size_t size) {
  if (size == 0 || size > kMaxPacket) {
    throw LinkError(LinkFault::kProtocol, "a MetaWear command is 1.." + std::to_string(kMaxPacket) +
                                              " bytes, not " + std::to_string(size) +
                                              ": a bug in the caller");
  }
  if (lost_) throw lost("the board disconnected");
  try {
    bus_->proxy(command_path_)
        .callMethod("WriteValue")
        .onInterface(kCharIf)
        .withTimeout(kWriteTimeout)
        .withArguments(std::vector<uint8_t>(data, data + size),
                       Props{{"type", sdbus::Variant(std::string("command"))}});
  } catch (const sdbus::Error& e) {
    const std::string& n = e.getName();
    // After a disconnect BlueZ removes the GATT objects or answers "Not connected".
    if (lost_ || n == "org.freedesktop.DBus.Error.UnknownObject" ||
        n == "org.freedesktop.DBus.Error.UnknownMethod" || n == "org.bluez.Error.NotConnected" ||
        e.getMessage() == "Not connected") {
      throw lost("writing a command: " + oneLine(e.getMessage()));
    }
    throw fromDbus(e, "a command write to " + mac_);
  }
}

}  // namespace

std::unique_ptr<MetaWearLink> connectBle(const BleLinkOptions& options) {
  auto bus = std::make_unique<BluezClient>();
  const std::string adapter = pickAdapter(bus->snapshot(), options.adapter, true);
  const std::string device = findDevice(*bus, adapter, options);
  auto link = std::make_unique<BleLink>(std::move(bus), adapter, device, options);
  link->open();  // on failure, ~BleLink disconnects what it connected
  return link;
}

std::vector<BleBoardSighting> scanBle(double seconds, const std::string& adapter) {
  BluezClient bus;
  const std::string scanned = pickAdapter(bus.snapshot(), adapter, seconds > 0);
  if (seconds > 0) {
    Discovery scan(bus, scanned);
    bus.waitFor([](const Objects&) { return false; }, static_cast<int>(seconds * 1000));
  }
  std::vector<BleBoardSighting> boards;
  for (const auto& [path, ifaces] : bus.snapshot()) {
    const Props* d = findIface(ifaces, kDeviceIf);
    if (!d || !isMetaWear(*d)) continue;
    const std::string on = leaf(prop<sdbus::ObjectPath>(*d, "Adapter"));
    if (!adapter.empty() && on != adapter) continue;
    BleBoardSighting b;
    b.address = prop<std::string>(*d, "Address");
    b.name = prop<std::string>(*d, "Name");
    b.adapter = on;
    b.rssi = prop<int16_t>(*d, "RSSI");
    b.connected = prop<bool>(*d, "Connected");
    boards.push_back(b);
  }
  return boards;
}

}  // namespace trocar
