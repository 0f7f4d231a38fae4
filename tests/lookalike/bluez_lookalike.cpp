#include "tests/lookalike/bluez_lookalike.h"

#include <poll.h>
#include <sdbus-c++/sdbus-c++.h>
#include <sys/eventfd.h>
#include <sys/socket.h>
#include <unistd.h>

#include <algorithm>
#include <atomic>
#include <cctype>
#include <chrono>
#include <condition_variable>
#include <ctime>
#include <deque>
#include <future>
#include <map>
#include <mutex>
#include <thread>
#include <vector>

namespace trocar {
namespace {

constexpr const char* kAdapterIf = "org.bluez.Adapter1";
constexpr const char* kDeviceIf = "org.bluez.Device1";
constexpr const char* kServiceIf = "org.bluez.GattService1";
constexpr const char* kCharIf = "org.bluez.GattCharacteristic1";
constexpr const char* kMwService = "326a9000-85cb-9195-d9dd-464cfbbae75a";
constexpr const char* kMwCommand = "326a9001-85cb-9195-d9dd-464cfbbae75a";
constexpr const char* kMwNotify = "326a9006-85cb-9195-d9dd-464cfbbae75a";
constexpr const char* kDisService = "0000180a-0000-1000-8000-00805f9b34fb";
constexpr uint16_t kAttMtu = 23;

using VariantMap = std::map<std::string, sdbus::Variant>;

int64_t nowNs() {
  timespec ts{};
  clock_gettime(CLOCK_MONOTONIC, &ts);
  return int64_t{ts.tv_sec} * 1'000'000'000 + ts.tv_nsec;
}

std::string devicePath(const std::string& mac) {
  std::string p = std::string(BluezLookalike::kAdapterPath) + "/dev_";
  for (char c : mac) p += c == ':' ? '_' : static_cast<char>(std::toupper(c));
  return p;
}

std::string disUuid(uint16_t short_uuid) {
  char buf[40];
  std::snprintf(buf, sizeof buf, "0000%04x-0000-1000-8000-00805f9b34fb", short_uuid);
  return buf;
}

std::vector<uint8_t> bytes(const std::string& s) { return {s.begin(), s.end()}; }

sdbus::Error bluezError(const char* name, const char* message) {
  return sdbus::Error(std::string("org.bluez.Error.") + name, message);
}

// One statement per registration: the registrators register when they go out of scope.
template <typename Getter>
void addProp(sdbus::IObject& o, const char* iface, const std::string& name, Getter&& getter) {
  o.registerProperty(name).onInterface(iface).withGetter(std::forward<Getter>(getter));
}

template <typename Fn>
void addMethod(sdbus::IObject& o, const char* iface, const std::string& name, Fn&& fn) {
  o.registerMethod(name).onInterface(iface).implementedAs(std::forward<Fn>(fn));
}

struct Characteristic {
  std::string path, uuid;
  std::vector<std::string> flags;
  std::vector<uint8_t> value;
  bool notifying = false, acquired = false, offer_acquire = false;
  int fd = -1;  ///< our end of the acquired socketpair
  std::unique_ptr<sdbus::IObject> obj;
};

struct Device {
  LookalikeDeviceSpec spec;
  std::string mac, name, path;
  bool exported = false, connected = false, resolved = false, refuse_next = false;
  uint64_t epoch = 0;  ///< bumped at each disconnect: stale timers do nothing
  std::unique_ptr<sdbus::IObject> obj;
  std::vector<std::unique_ptr<sdbus::IObject>> services;
  std::vector<std::unique_ptr<Characteristic>> chars;
  Characteristic* notify = nullptr;
};

}  // namespace

struct BluezLookalike::Impl {
  explicit Impl(BluezLookalikeOptions o);
  ~Impl();
  void run();
  void post(std::function<void()> fn);
  void at(int64_t t_ns, std::function<void()> fn) { timers.emplace_back(t_ns, std::move(fn)); }
  int pollTimeoutMs(int bus_timeout_ms, int64_t now);
  void runDue(int64_t now);
  void deliver(Device& d, int64_t now);
  void sendFd(Characteristic& c, const MwPacket& p);
  void checkAcquired(const std::vector<pollfd>& fds);
  void publish();

  void registerAdapter();
  void exportDevice(Device& d);
  void unexportDevice(Device& d);
  void exportGatt(Device& d);
  void unexportGatt(Device& d);
  void addService(Device& d, const std::string& path, const char* uuid);
  Characteristic& addChar(Device& d, const std::string& service_path, int handle,
                          const std::string& uuid, std::vector<std::string> flags);
  void registerCharMethods(Device& d, Characteristic& c);
  void connect(Device& d);
  void drop(Device& d);
  void releaseAcquired(Characteristic& c);
  Device* find(const std::string& mac);
  void emitDevice(Device& d, std::vector<std::string> props) {
    d.obj->emitPropertiesChangedSignal(kDeviceIf, props);
  }

  BluezLookalikeOptions opt;
  bool powered, discovering = false;
  BluezLookalikeStats st;
  std::unique_ptr<sdbus::IConnection> conn;
  std::unique_ptr<sdbus::IObject> root, adapter;
  std::vector<std::unique_ptr<Device>> devices;
  std::vector<std::pair<int64_t, std::function<void()>>> timers;

  int wake_fd = -1;
  std::atomic<bool> stop{false};
  std::mutex m;
  std::condition_variable cv;
  std::deque<std::packaged_task<void()>> posted;
  BluezLookalikeStats snapshot;
  std::thread::id loop_id;
  std::thread thread;
};

BluezLookalike::Impl::Impl(BluezLookalikeOptions o) : opt(std::move(o)), powered(opt.powered) {
  conn = sdbus::createSystemBusConnection();
  root = sdbus::createObject(*conn, "/");
  root->addObjectManager();
  root->finishRegistration();
  if (opt.adapter) registerAdapter();
  conn->requestName("org.bluez");
  wake_fd = ::eventfd(0, EFD_NONBLOCK | EFD_CLOEXEC);
  thread = std::thread([this] { run(); });
  loop_id = thread.get_id();  // read by post() on the callers' threads, never by the loop
}

BluezLookalike::Impl::~Impl() {
  stop = true;
  uint64_t one = 1;
  (void)!::write(wake_fd, &one, sizeof one);
  thread.join();
  for (auto& d : devices) {
    for (auto& c : d->chars) {
      if (c->fd >= 0) ::close(c->fd);
    }
  }
  devices.clear();
  adapter.reset();
  root.reset();
  conn.reset();
  ::close(wake_fd);
}

void BluezLookalike::Impl::registerAdapter() {
  adapter = sdbus::createObject(*conn, kAdapterPath);
  adapter->registerProperty("Address").onInterface(kAdapterIf).withGetter([this] {
    return opt.adapter_address;
  });
  adapter->registerProperty("Name").onInterface(kAdapterIf).withGetter([] {
    return std::string("trocar-lookalike");
  });
  adapter->registerProperty("Powered")
      .onInterface(kAdapterIf)
      .withGetter([this] { return powered; })
      .withSetter([this](const bool& on) { powered = on; });
  adapter->registerProperty("Discovering").onInterface(kAdapterIf).withGetter([this] {
    return discovering;
  });
  adapter->registerMethod("SetDiscoveryFilter")
      .onInterface(kAdapterIf)
      .implementedAs([this](const VariantMap& filter) {
        auto it = filter.find("Transport");
        st.discovery_transport = it == filter.end() ? "" : it->second.get<std::string>();
      });
  adapter->registerMethod("StartDiscovery").onInterface(kAdapterIf).implementedAs([this] {
    if (!powered) throw bluezError("NotReady", "Resource Not Ready");
    discovering = true;
    ++st.start_discovery;
    adapter->emitPropertiesChangedSignal(kAdapterIf, {"Discovering"});
    at(nowNs() + opt.discovery_delay_ns, [this] {
      if (!discovering) return;
      for (auto& d : devices) {
        if (!d->exported) exportDevice(*d);
      }
    });
  });
  adapter->registerMethod("StopDiscovery").onInterface(kAdapterIf).implementedAs([this] {
    if (!discovering) throw bluezError("Failed", "No discovery started");
    discovering = false;
    ++st.stop_discovery;
    adapter->emitPropertiesChangedSignal(kAdapterIf, {"Discovering"});
  });
  adapter->finishRegistration();
}

void BluezLookalike::Impl::exportDevice(Device& d) {
  d.obj = sdbus::createObject(*conn, d.path);
  auto prop = [&d](const char* name, auto getter) { addProp(*d.obj, kDeviceIf, name, getter); };
  prop("Address", [&d] { return d.mac; });
  prop("AddressType", [] { return std::string("random"); });
  prop("Name", [&d] { return d.name; });
  prop("Alias", [&d] { return d.name; });
  prop("Adapter", [] { return sdbus::ObjectPath(kAdapterPath); });
  prop("Paired", [] { return false; });
  prop("Connected", [&d] { return d.connected; });
  prop("ServicesResolved", [&d] { return d.resolved; });
  prop("RSSI", [&d] { return d.spec.rssi; });
  prop("UUIDs", [&d] {
    std::vector<std::string> uuids{"00001800-0000-1000-8000-00805f9b34fb", kDisService};
    if (d.spec.metawear_service) uuids.emplace_back(kMwService);
    return uuids;
  });
  d.obj->registerMethod("Connect").onInterface(kDeviceIf).implementedAs([this, &d] { connect(d); });
  d.obj->registerMethod("Disconnect").onInterface(kDeviceIf).implementedAs([this, &d] { drop(d); });
  d.obj->finishRegistration();
  d.obj->emitInterfacesAddedSignal();
  d.exported = true;
}

void BluezLookalike::Impl::unexportDevice(Device& d) {
  if (!d.exported) return;
  drop(d);
  d.obj->emitInterfacesRemovedSignal();
  d.obj.reset();
  d.exported = false;
}

void BluezLookalike::Impl::connect(Device& d) {
  if (!powered) throw bluezError("NotReady", "Resource Not Ready");
  if (d.refuse_next) {
    d.refuse_next = false;
    ++st.refused;
    throw bluezError("Failed", "le-connection-abort-by-local");
  }
  ++st.connects;
  if (d.spec.stall_connect_ms > 0) {  // the fault itself, not synchronisation
    std::this_thread::sleep_for(std::chrono::milliseconds(d.spec.stall_connect_ms));
  }
  if (d.connected) return;  // BlueZ answers an LE Connect on a connected device with success
  d.connected = true;
  emitDevice(d, {"Connected"});
  const uint64_t epoch = d.epoch;
  at(nowNs() + d.spec.resolve_delay_ns, [this, &d, epoch] {
    if (d.epoch != epoch || !d.connected) return;
    exportGatt(d);
    d.resolved = true;
    emitDevice(d, {"ServicesResolved"});
  });
}

// What BlueZ does when the link goes (Disconnect, supervision timeout, power off).
void BluezLookalike::Impl::drop(Device& d) {
  if (!d.connected) return;
  ++d.epoch;
  unexportGatt(d);
  d.resolved = false;
  emitDevice(d, {"ServicesResolved"});
  d.connected = false;
  emitDevice(d, {"Connected"});
  d.spec.peripheral->disconnect();
}

// A primary GattService1 object, as BlueZ exports one per discovered service.
void BluezLookalike::Impl::addService(Device& d, const std::string& path, const char* uuid) {
  auto s = sdbus::createObject(*conn, path);
  s->registerProperty("UUID").onInterface(kServiceIf).withGetter([uuid] {
    return std::string(uuid);
  });
  s->registerProperty("Primary").onInterface(kServiceIf).withGetter([] { return true; });
  s->registerProperty("Device").onInterface(kServiceIf).withGetter([&d] {
    return sdbus::ObjectPath(d.path);
  });
  s->finishRegistration();
  s->emitInterfacesAddedSignal();
  d.services.push_back(std::move(s));
}

void BluezLookalike::Impl::exportGatt(Device& d) {
  if (d.spec.metawear_service) {
    const std::string svc = d.path + "/service000c";
    addService(d, svc, kMwService);
    addChar(d, svc, 0x0d, kMwCommand, {"write-without-response", "write"});
    d.notify = &addChar(d, svc, 0x0f, kMwNotify, {"notify"});
  }
  const std::string dis = d.path + "/service0020";
  addService(d, dis, kDisService);
  const std::pair<uint16_t, std::string> dis_values[] = {{0x2a29, d.spec.manufacturer},
                                                         {0x2a24, d.spec.peripheral->modelNumber()},
                                                         {0x2a27, d.spec.hardware},
                                                         {0x2a26, d.spec.peripheral->firmware()},
                                                         {0x2a25, d.spec.serial}};
  int handle = 0x21;
  for (const auto& [uuid, value] : dis_values) {
    if (value.empty()) continue;  // a board without that field: no characteristic
    addChar(d, dis, handle, disUuid(uuid), {"read"}).value = bytes(value);
    handle += 2;
  }
}

void BluezLookalike::Impl::unexportGatt(Device& d) {
  for (auto& c : d.chars) {
    if (c->fd >= 0) ::close(c->fd);  // the client sees HUP
    c->obj->emitInterfacesRemovedSignal();
  }
  for (auto& s : d.services) s->emitInterfacesRemovedSignal();
  d.chars.clear();
  d.services.clear();
  d.notify = nullptr;
}

Characteristic& BluezLookalike::Impl::addChar(Device& d, const std::string& service_path,
                                              int handle, const std::string& uuid,
                                              std::vector<std::string> flags) {
  auto c = std::make_unique<Characteristic>();
  char suffix[16];
  std::snprintf(suffix, sizeof suffix, "/char%04x", handle);
  c->path = service_path + suffix;
  c->uuid = uuid;
  c->flags = std::move(flags);
  c->offer_acquire = uuid == kMwNotify && d.spec.offer_acquire_notify;
  c->obj = sdbus::createObject(*conn, c->path);
  Characteristic* cp = c.get();
  auto prop = [cp](const char* name, auto getter) { addProp(*cp->obj, kCharIf, name, getter); };
  prop("UUID", [cp] { return cp->uuid; });
  prop("Service", [service_path] { return sdbus::ObjectPath(service_path); });
  prop("Flags", [cp] { return cp->flags; });
  prop("Value", [cp] { return cp->value; });
  prop("Notifying", [cp] { return cp->notifying; });
  if (cp->offer_acquire) prop("NotifyAcquired", [cp] { return cp->acquired; });
  registerCharMethods(d, *cp);
  cp->obj->finishRegistration();
  cp->obj->emitInterfacesAddedSignal();
  d.chars.push_back(std::move(c));
  return *cp;
}

void BluezLookalike::Impl::registerCharMethods(Device& d, Characteristic& c) {
  auto method = [&c](const char* name, auto fn) { addMethod(*c.obj, kCharIf, name, fn); };
  Characteristic* cp = &c;
  method("ReadValue", [cp](const VariantMap&) { return cp->value; });
  method("WriteValue", [cp, &d](const std::vector<uint8_t>& v, const VariantMap&) {
    if (cp->uuid != kMwCommand) throw bluezError("NotPermitted", "Write not permitted");
    d.spec.peripheral->command(v.data(), v.size(), nowNs());
  });
  method("StartNotify", [cp] {
    if (cp->acquired) throw bluezError("NotPermitted", "Notify acquired");
    cp->notifying = true;
    cp->obj->emitPropertiesChangedSignal(kCharIf, {"Notifying"});
  });
  method("StopNotify", [cp] {
    if (!cp->notifying) throw bluezError("Failed", "No notify session started");
    cp->notifying = false;
    cp->obj->emitPropertiesChangedSignal(kCharIf, {"Notifying"});
  });
  method("AcquireNotify", [cp](const VariantMap&) {
    if (!cp->offer_acquire) throw bluezError("NotSupported", "Operation is not supported");
    if (cp->acquired || cp->notifying) throw bluezError("NotPermitted", "Notify acquired");
    int sv[2];
    if (::socketpair(AF_UNIX, SOCK_SEQPACKET | SOCK_CLOEXEC, 0, sv) != 0) {
      throw bluezError("Failed", "socketpair failed");
    }
    cp->fd = sv[0];
    cp->acquired = true;
    cp->obj->emitPropertiesChangedSignal(kCharIf, {"NotifyAcquired"});
    return std::make_tuple(sdbus::UnixFd(sv[1], sdbus::adopt_fd), kAttMtu);
  });
}

void BluezLookalike::Impl::releaseAcquired(Characteristic& c) {
  if (c.fd >= 0) ::close(c.fd);
  c.fd = -1;
  c.acquired = false;
  c.obj->emitPropertiesChangedSignal(kCharIf, {"NotifyAcquired"});
}

Device* BluezLookalike::Impl::find(const std::string& mac) {
  for (auto& d : devices) {
    if (d->mac == mac) return d.get();
  }
  return nullptr;
}

// One notification to the acquired fd. BlueZ's notify socket is non-blocking: when the reader
// is so far behind that the socket is full, the notification is dropped.
void BluezLookalike::Impl::sendFd(Characteristic& c, const MwPacket& p) {
  if (::send(c.fd, p.data.data(), p.size, MSG_DONTWAIT | MSG_NOSIGNAL) == p.size) {
    ++st.sent_fd;
  } else {
    ++st.dropped;
  }
}

void BluezLookalike::Impl::deliver(Device& d, int64_t now) {
  if (!d.resolved || d.spec.peripheral->nextEventNs() > now) return;
  std::vector<MwPacket> out;
  d.spec.peripheral->advance(now, &out);
  Characteristic* c = d.notify;
  for (const MwPacket& p : out) {
    if (c && c->acquired) {
      sendFd(*c, p);
    } else if (c && c->notifying) {
      c->value.assign(p.data.begin(), p.data.begin() + p.size);
      c->obj->emitPropertiesChangedSignal(kCharIf, {"Value"});
      ++st.sent_signal;
    } else {
      ++st.dropped;
    }
  }
}

void BluezLookalike::Impl::runDue(int64_t now) {
  std::deque<std::packaged_task<void()>> tasks;
  {
    std::lock_guard lock(m);
    tasks.swap(posted);
  }
  for (auto& t : tasks) t();
  std::vector<std::function<void()>> due;
  for (auto it = timers.begin(); it != timers.end();) {
    if (it->first <= now) {
      due.push_back(std::move(it->second));
      it = timers.erase(it);
    } else {
      ++it;
    }
  }
  for (auto& fn : due) fn();
  for (auto& d : devices) deliver(*d, now);
}

int BluezLookalike::Impl::pollTimeoutMs(int bus_timeout_ms, int64_t now) {
  int64_t next = now + 100'000'000;  // re-check at least every 100 ms
  for (const auto& t : timers) next = std::min(next, t.first);
  for (const auto& d : devices) {
    if (d->resolved) next = std::min(next, d->spec.peripheral->nextEventNs());
  }
  int ms = next <= now ? 0 : static_cast<int>((next - now + 999'999) / 1'000'000);
  return bus_timeout_ms < 0 ? ms : std::min(ms, bus_timeout_ms);
}

// A client that closed its acquired fd has stopped notifications (BlueZ watches for HUP).
void BluezLookalike::Impl::checkAcquired(const std::vector<pollfd>& fds) {
  for (size_t i = 2; i < fds.size(); ++i) {
    if (!(fds[i].revents & (POLLHUP | POLLERR))) continue;
    for (auto& d : devices) {
      for (auto& c : d->chars) {
        if (c->fd == fds[i].fd) releaseAcquired(*c);
      }
    }
  }
}

void BluezLookalike::Impl::publish() {
  st.discovering = discovering;
  {
    std::lock_guard lock(m);
    snapshot = st;
  }
  cv.notify_all();
}

void BluezLookalike::Impl::run() {
  while (!stop) {
    while (conn->processPendingRequest()) {
    }
    runDue(nowNs());
    while (conn->processPendingRequest()) {
    }
    publish();
    auto pd = conn->getEventLoopPollData();
    std::vector<pollfd> fds{{pd.fd, pd.events, 0}, {wake_fd, POLLIN, 0}};
    for (auto& d : devices) {
      for (auto& c : d->chars) {
        if (c->fd >= 0) fds.push_back({c->fd, 0, 0});
      }
    }
    ::poll(fds.data(), fds.size(), pollTimeoutMs(pd.getPollTimeout(), nowNs()));
    uint64_t n;
    (void)!::read(wake_fd, &n, sizeof n);
    checkAcquired(fds);
  }
}

void BluezLookalike::Impl::post(std::function<void()> fn) {
  if (std::this_thread::get_id() == loop_id) {
    fn();
    return;
  }
  std::packaged_task<void()> task(std::move(fn));
  auto done = task.get_future();
  {
    std::lock_guard lock(m);
    posted.push_back(std::move(task));
  }
  uint64_t one = 1;
  (void)!::write(wake_fd, &one, sizeof one);
  done.get();
}

BluezLookalike::BluezLookalike(BluezLookalikeOptions options)
    : impl_(std::make_unique<Impl>(std::move(options))) {}

BluezLookalike::~BluezLookalike() = default;

void BluezLookalike::addDevice(LookalikeDeviceSpec spec) {
  impl_->post([this, &spec] {
    auto d = std::make_unique<Device>();
    d->mac = spec.peripheral->mac();
    d->name = spec.peripheral->name();
    d->path = devicePath(d->mac);
    d->spec = std::move(spec);
    Device& dev = *d;
    impl_->devices.push_back(std::move(d));
    if (impl_->adapter && (dev.spec.known || impl_->discovering)) impl_->exportDevice(dev);
  });
}

void BluezLookalike::removeDevice(const std::string& mac) {
  impl_->post([this, &mac] {
    auto& devs = impl_->devices;
    for (auto it = devs.begin(); it != devs.end(); ++it) {
      if ((*it)->mac != mac) continue;
      impl_->unexportDevice(**it);
      devs.erase(it);
      return;
    }
  });
}

void BluezLookalike::disconnect(const std::string& mac) {
  impl_->post([this, &mac] {
    if (Device* d = impl_->find(mac)) impl_->drop(*d);
  });
}

void BluezLookalike::refuseNextConnect(const std::string& mac) {
  impl_->post([this, &mac] {
    if (Device* d = impl_->find(mac)) d->refuse_next = true;
  });
}

void BluezLookalike::setPowered(bool powered) {
  impl_->post([this, powered] {
    if (!powered) {
      for (auto& d : impl_->devices) impl_->drop(*d);
    }
    impl_->powered = powered;
    if (impl_->adapter) impl_->adapter->emitPropertiesChangedSignal(kAdapterIf, {"Powered"});
  });
}

bool BluezLookalike::connected(const std::string& mac) {
  bool yes = false;
  impl_->post([this, &mac, &yes] {
    Device* d = impl_->find(mac);
    yes = d && d->connected;
  });
  return yes;
}

BluezLookalikeStats BluezLookalike::stats() {
  BluezLookalikeStats s;
  impl_->post([this, &s] {
    impl_->st.discovering = impl_->discovering;
    s = impl_->st;
  });
  return s;
}

bool BluezLookalike::waitFor(const std::function<bool(const BluezLookalikeStats&)>& pred,
                             int timeout_ms) {
  std::unique_lock lock(impl_->m);
  return impl_->cv.wait_for(lock, std::chrono::milliseconds(timeout_ms),
                            [&] { return pred(impl_->snapshot); });
}

}  // namespace trocar
