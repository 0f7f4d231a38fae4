#include "drivers/metamotion/usb_link.h"

#include <dirent.h>
#include <fcntl.h>
#include <libusb.h>
#include <poll.h>
#include <sys/ioctl.h>
#include <termios.h>
#include <unistd.h>

#include <algorithm>
#include <cctype>
#include <cerrno>
#include <cstring>
#include <ctime>
#include <fstream>
#include <stdexcept>

#include "drivers/metamotion/usb_framing.h"

namespace trocar {
namespace {

constexpr uint16_t kVendorId = 0x1915, kProductId = 0xD978;
constexpr const char* kSysUsb = "/sys/bus/usb/devices";

int64_t monotonicNs() {
  timespec ts{};
  clock_gettime(CLOCK_MONOTONIC, &ts);
  return int64_t{ts.tv_sec} * 1'000'000'000 + ts.tv_nsec;
}

int64_t monotonicMs() { return monotonicNs() / 1'000'000; }

std::string errnoText(int e) { return std::string(std::strerror(e)); }

bool looksLikePath(const std::string& device) {
  return device.find('/') != std::string::npos || device.rfind("tty", 0) == 0;
}

std::string normaliseSerial(const std::string& s) {
  std::string out;
  for (char c : s) {
    if (c != ':') out += static_cast<char>(std::toupper(static_cast<unsigned char>(c)));
  }
  return out;
}

std::string readSysfsLine(const std::string& path) {
  std::ifstream in(path);
  std::string line;
  std::getline(in, line);
  return line;
}

/// The ttyACM node cdc_acm made for the device `sysname` ("1-2.3"): its interfaces are
/// "<sysname>:<cfg>.<intf>", the node sits in their tty/ folder.
std::string ttyOfUsbDevice(const std::string& sysname) {
  std::string tty;
  DIR* dir = opendir(kSysUsb);
  if (dir == nullptr) return tty;
  const std::string prefix = sysname + ":";
  while (dirent* e = readdir(dir)) {
    if (std::string(e->d_name).rfind(prefix, 0) != 0) continue;
    DIR* ttys = opendir((std::string(kSysUsb) + "/" + e->d_name + "/tty").c_str());
    if (ttys == nullptr) continue;
    while (dirent* t = readdir(ttys)) {
      if (std::string(t->d_name).rfind("ttyACM", 0) == 0) tty = std::string("/dev/") + t->d_name;
    }
    closedir(ttys);
    if (!tty.empty()) break;
  }
  closedir(dir);
  return tty;
}

/// sysfs's name of a USB device: "<bus>-<port>.<port>...".
std::string usbSysName(libusb_device* dev) {
  uint8_t ports[8];
  const int n = libusb_get_port_numbers(dev, ports, sizeof ports);
  std::string name = std::to_string(libusb_get_bus_number(dev));
  for (int i = 0; i < n; ++i) name += (i == 0 ? "-" : ".") + std::to_string(ports[i]);
  return name;
}

/// iSerialNumber through libusb; without permission to open the device, sysfs's copy.
std::string usbSerial(libusb_device* dev, const libusb_device_descriptor& desc,
                      const std::string& sysname) {
  libusb_device_handle* h = nullptr;
  if (desc.iSerialNumber != 0 && libusb_open(dev, &h) == 0) {
    unsigned char s[128] = {};
    const int n = libusb_get_string_descriptor_ascii(h, desc.iSerialNumber, s, sizeof s);
    libusb_close(h);
    if (n > 0) return std::string(reinterpret_cast<char*>(s), static_cast<size_t>(n));
  }
  return readSysfsLine(std::string(kSysUsb) + "/" + sysname + "/serial");
}

std::string describeSightings(const std::vector<UsbBoardSighting>& boards) {
  if (boards.empty()) return "no MetaMotion S (1915:d978) on USB";
  std::string s = "found:";
  for (const auto& b : boards) {
    s += " " + (b.serial.empty() ? std::string("(no serial)") : b.serial) + " on " +
         (b.tty.empty() ? "no tty (cdc_acm not bound?)" : b.tty) + ";";
  }
  s.pop_back();
  return s;
}

/// The tty to open for options.device: itself, or the node of the board with that serial.
std::string resolveTty(const std::string& device) {
  if (device.empty()) throw LinkError(LinkFault::kNoService, "USB: no device given");
  if (looksLikePath(device)) return device[0] == '/' ? device : "/dev/" + device;
  const std::string want = normaliseSerial(device);
  const auto boards = listUsbBoards();
  for (const auto& b : boards) {
    if (normaliseSerial(b.serial) != want) continue;
    if (b.tty.empty()) {
      throw LinkError(LinkFault::kNotFound,
                      "USB: MetaMotion S " + want + " (bus " + std::to_string(b.bus) +
                          ", address " + std::to_string(b.address) +
                          ") has no ttyACM node (is the cdc_acm module loaded?)");
    }
    return b.tty;
  }
  throw LinkError(LinkFault::kNotFound, "USB: no MetaMotion S with serial " + want + " (" +
                                            describeSightings(boards) + ")");
}

int openTty(const std::string& path) {
  const int fd = ::open(path.c_str(), O_RDWR | O_NOCTTY | O_NONBLOCK | O_CLOEXEC);
  if (fd >= 0) return fd;
  const int e = errno;
  if (e == ENOENT || e == ENOTDIR || e == ENXIO || e == ENODEV) {
    throw LinkError(LinkFault::kNoService, "USB: no such serial port " + path + " (" +
                                               errnoText(e) + "; is the board plugged in?)");
  }
  if (e == EACCES || e == EPERM) {
    throw LinkError(LinkFault::kPermission,
                    "USB: permission denied opening " + path +
                        " (add the user to group dialout, or install the udev rule for "
                        "1915:d978, see docs/hardware.md)");
  }
  if (e == EBUSY) {
    throw LinkError(LinkFault::kRefused, "USB: " + path +
                                             " is busy (opened exclusively by "
                                             "another process: ModemManager, a second trocard?)");
  }
  throw LinkError(LinkFault::kNoService, "USB: cannot open " + path + ": " + errnoText(e));
}

/// Raw 1 000 000 baud 8N1, no flow control, reads that never block (poll() waits).
void configureTty(int fd, const std::string& path) {
  termios tio{};
  if (tcgetattr(fd, &tio) != 0) {
    throw LinkError(LinkFault::kProtocol,
                    "USB: " + path + " is not a serial port (" + errnoText(errno) + ")");
  }
  cfmakeraw(&tio);
  tio.c_cflag &= ~(CSIZE | PARENB | CSTOPB | CRTSCTS);
  tio.c_cflag |= CS8 | CLOCAL | CREAD;
  tio.c_iflag &= ~(IXON | IXOFF | IXANY);
  tio.c_cc[VMIN] = 0;
  tio.c_cc[VTIME] = 0;
  if (cfsetispeed(&tio, B1000000) != 0 || cfsetospeed(&tio, B1000000) != 0 ||
      tcsetattr(fd, TCSANOW, &tio) != 0) {
    throw LinkError(LinkFault::kProtocol,
                    "USB: cannot set " + path + " to raw 1000000 8N1: " + errnoText(errno));
  }
  // Keep other openers (ModemManager probing a new ACM port) out; root is not kept out.
  (void)ioctl(fd, TIOCEXCL);
  tcflush(fd, TCIOFLUSH);
}

/// The identity line in what arrived so far: the printable run before a '\n' that follows the
/// last earlier '\n' (frames end in 0x0A too, and a board still streaming may send some).
bool findIdentityLine(const std::string& rx, size_t* line_end, std::string* line,
                      MwUsbIdentity* id) {
  size_t start = 0;
  for (size_t i = 0; i < rx.size(); ++i) {
    if (rx[i] != '\n') continue;
    const size_t e = (i > start && rx[i - 1] == '\r') ? i - 1 : i;  // "\r\n" too
    size_t b = e;
    while (b > start && rx[b - 1] >= 0x20 && rx[b - 1] <= 0x7E) --b;
    const std::string candidate = rx.substr(b, e - b);
    if (!candidate.empty()) *line = candidate;
    if (parseUsbIdentity(candidate, id)) {
      *line_end = i + 1;
      return true;
    }
    start = i + 1;
  }
  return false;
}

class UsbLink final : public MetaWearLink {
 public:
  UsbLink(int fd, std::string path, int write_timeout_ms)
      : fd_(fd), path_(std::move(path)), write_timeout_ms_(write_timeout_ms) {}
  ~UsbLink() override { ::close(fd_); }
  UsbLink(const UsbLink&) = delete;
  UsbLink& operator=(const UsbLink&) = delete;

  void identify(int timeout_ms);
  void write(const uint8_t* data, size_t size) override;
  bool read(LinkPacket* p, int timeout_ms) override;
  LinkDeviceInfo deviceInfo() override { return info_; }
  std::string describe() const override {
    return "USB " + path_ + " (serial " + (info_.serial.empty() ? "?" : info_.serial) + ")";
  }

 private:
  // Ring of complete packets. One read() takes at most kReadChunk bytes, which complete at
  // most kReadChunk / 4 + kQueueSlack frames (the slack: frames revealed by a false start).
  static constexpr size_t kQueue = 256, kQueueSlack = 16, kReadChunk = 4 * (kQueue - kQueueSlack);

  [[noreturn]] void lost(const std::string& why) const {
    throw LinkError(LinkFault::kLost, "USB: lost " + path_ + " (" + why + ")");
  }
  void writeAll(const uint8_t* bytes, size_t n);
  /// Waits up to timeout_ms (< 0: forever) for bytes; returns how many were read (0: none).
  size_t readSome(int timeout_ms);
  void enqueue(const uint8_t* bytes, size_t n, int64_t t_ns);

  int fd_;
  std::string path_;
  int write_timeout_ms_;
  LinkDeviceInfo info_;
  UsbDeframer deframer_;
  uint8_t rx_[kReadChunk] = {};
  LinkPacket queue_[kQueue];
  size_t head_ = 0, count_ = 0;
  uint64_t overflow_ = 0;
};

void UsbLink::identify(int timeout_ms) {
  // Asked again every kRetryMs: a board may miss a query that comes right after the open
  // raised DTR (MetaWear-SDK-Python waits 100 ms before its one query). A second reply that
  // comes late is skipped by the deframer as bytes outside frames.
  static const uint8_t kQuery[] = {'?', '\n'};
  constexpr int64_t kRetryMs = 250;
  const int64_t deadline = monotonicMs() + timeout_ms;
  int64_t next_query = 0;
  std::string rx, last_line;
  for (int64_t now = monotonicMs(); now < deadline; now = monotonicMs()) {
    if (now >= next_query) {
      writeAll(kQuery, sizeof kQuery);
      next_query = now + kRetryMs;
    }
    const size_t n = readSome(static_cast<int>(std::min(deadline, next_query) - now));
    rx.append(reinterpret_cast<const char*>(rx_), n);
    size_t end = 0;
    MwUsbIdentity id;
    if (findIdentityLine(rx, &end, &last_line, &id)) {
      info_ = LinkDeviceInfo{id.manufacturer, id.model_number, id.hardware, id.firmware, id.serial};
      // What followed the line is already the board's traffic.
      enqueue(reinterpret_cast<const uint8_t*>(rx.data()) + end, rx.size() - end, monotonicNs());
      return;
    }
    if (rx.size() > 4096) rx.erase(0, rx.size() - 256);  // a board streaming, no line yet
  }
  if (!last_line.empty()) {
    throw LinkError(LinkFault::kProtocol, "USB: " + path_ + " answered \"?\" with \"" + last_line +
                                              "\", not a MetaWear identity "
                                              "(not a MetaMotion S?)");
  }
  throw LinkError(LinkFault::kTimeout, "USB: no reply to \"?\" from " + path_ + " within " +
                                           std::to_string(timeout_ms) +
                                           " ms (not a MetaMotion S?)");
}

void UsbLink::write(const uint8_t* data, size_t size) {
  uint8_t frame[kUsbMaxFrame];
  const size_t n = usbFrame(data, size, frame);
  if (n == 0) {
    throw std::invalid_argument("USB write: a packet has 1.." + std::to_string(kMaxPacket) +
                                " bytes, not " + std::to_string(size));
  }
  writeAll(frame, n);
}

void UsbLink::writeAll(const uint8_t* bytes, size_t n) {
  const int64_t deadline = monotonicMs() + write_timeout_ms_;
  size_t done = 0;
  while (done < n) {
    const ssize_t w = ::write(fd_, bytes + done, n - done);
    if (w > 0) {
      done += static_cast<size_t>(w);
      continue;
    }
    const int e = w < 0 ? errno : EAGAIN;
    if (e == EINTR) continue;
    if (e != EAGAIN) lost("write: " + errnoText(e));
    const int64_t left = deadline - monotonicMs();
    if (left <= 0) {
      throw LinkError(LinkFault::kTimeout, "USB: " + path_ + " did not take a write within " +
                                               std::to_string(write_timeout_ms_) + " ms");
    }
    pollfd pfd{fd_, POLLOUT, 0};
    if (::poll(&pfd, 1, static_cast<int>(left)) > 0 && (pfd.revents & (POLLHUP | POLLERR))) {
      lost("hang-up while writing");
    }
  }
}

size_t UsbLink::readSome(int timeout_ms) {
  pollfd pfd{fd_, POLLIN, 0};
  const int r = ::poll(&pfd, 1, timeout_ms);
  if (r < 0) {
    if (errno == EINTR) return 0;
    lost("poll: " + errnoText(errno));
  }
  if (r == 0) return 0;
  if (pfd.revents & POLLNVAL) lost("descriptor closed");
  // Data first (a hang-up with bytes still queued gives them), then the hang-up.
  if (pfd.revents & POLLIN) {
    const ssize_t n = ::read(fd_, rx_, sizeof rx_);
    if (n > 0) return static_cast<size_t>(n);
    if (n == 0) lost("end of file");
    if (errno == EAGAIN || errno == EINTR) return 0;
    lost("read: " + errnoText(errno));  // EIO, ENODEV: unplugged
  }
  if (pfd.revents & POLLHUP) lost("hang-up");
  lost("poll error");
}

void UsbLink::enqueue(const uint8_t* bytes, size_t n, int64_t t_ns) {
  deframer_.feed(bytes, n, [&](const uint8_t* payload, uint8_t size) {
    if (count_ == kQueue) {
      ++overflow_;  // cannot happen with kReadChunk; counted rather than overwritten
      return;
    }
    LinkPacket& p = queue_[(head_ + count_++) % kQueue];
    p.t_ns = t_ns;
    p.size = size;
    std::memcpy(p.data, payload, size);
  });
}

bool UsbLink::read(LinkPacket* p, int timeout_ms) {
  const int64_t deadline = monotonicMs() + std::max(timeout_ms, 0);
  while (count_ == 0) {
    const int64_t left = deadline - monotonicMs();
    const int wait = timeout_ms < 0 ? -1 : static_cast<int>(std::max<int64_t>(left, 0));
    const size_t n = readSome(wait);
    if (n > 0) enqueue(rx_, n, monotonicNs());
    if (count_ == 0 && timeout_ms >= 0 && monotonicMs() >= deadline) return false;
  }
  *p = queue_[head_];
  head_ = (head_ + 1) % kQueue;
  --count_;
  return true;
}

}  // namespace

std::unique_ptr<MetaWearLink> connectUsb(const UsbLinkOptions& options) {
  const std::string path = resolveTty(options.device);
  const int fd = openTty(path);
  auto link = std::make_unique<UsbLink>(fd, path, options.write_timeout_ms);
  configureTty(fd, path);
  link->identify(options.identify_timeout_ms);
  return link;
}

std::vector<UsbBoardSighting> listUsbBoards() {
  std::vector<UsbBoardSighting> boards;
  try {
    libusb_context* ctx = nullptr;
    if (libusb_init(&ctx) != 0) return boards;
    libusb_set_option(ctx, LIBUSB_OPTION_LOG_LEVEL, LIBUSB_LOG_LEVEL_NONE);
    libusb_device** list = nullptr;
    const ssize_t n = libusb_get_device_list(ctx, &list);
    for (ssize_t i = 0; i < n; ++i) {
      libusb_device_descriptor desc{};
      if (libusb_get_device_descriptor(list[i], &desc) != 0) continue;
      if (desc.idVendor != kVendorId || desc.idProduct != kProductId) continue;
      const std::string sysname = usbSysName(list[i]);
      boards.push_back(UsbBoardSighting{usbSerial(list[i], desc, sysname), ttyOfUsbDevice(sysname),
                                        libusb_get_bus_number(list[i]),
                                        libusb_get_device_address(list[i])});
    }
    if (n >= 0) libusb_free_device_list(list, 1);
    libusb_exit(ctx);
  } catch (...) {
    // Out of memory while listing: "never throws" wins; what was found so far stands.
  }
  return boards;
}

// ---- hot-plug ----------------------------------------------------------------------------

struct UsbHotplugCallback {
  // The tty appears a moment after the USB device (cdc_acm binds, udev names it): the board's
  // thread retries its open on its own back-off if this one comes too early.
  static int LIBUSB_CALL arrived(libusb_context*, libusb_device*, libusb_hotplug_event,
                                 void* self) {
    static_cast<UsbHotplugWatcher*>(self)->on_arrival_();
    return 0;  // stay registered
  }
};

UsbHotplugWatcher::UsbHotplugWatcher(std::function<void()> on_arrival)
    : on_arrival_(std::move(on_arrival)) {
  if (libusb_init(&ctx_) != 0) {
    ctx_ = nullptr;
    why_ = "no libusb context";
    return;
  }
  if (!libusb_has_capability(LIBUSB_CAP_HAS_HOTPLUG)) {
    why_ = "libusb offers no hot-plug here";
    return;
  }
  // 1915:D978: the MetaMotion S's CDC serial (MetaWear-SDK-Python metawear.py, MetaWearUSB).
  const int rc = libusb_hotplug_register_callback(
      ctx_, LIBUSB_HOTPLUG_EVENT_DEVICE_ARRIVED, LIBUSB_HOTPLUG_NO_FLAGS, 0x1915, 0xD978,
      LIBUSB_HOTPLUG_MATCH_ANY, &UsbHotplugCallback::arrived, this, &handle_);
  if (rc != LIBUSB_SUCCESS) {
    why_ = std::string("libusb_hotplug_register_callback: ") + libusb_error_name(rc);
    return;
  }
  active_ = true;
  thread_ = std::thread([this] {
    while (!stop_.load()) {
      timeval tv{0, 200'000};  // wakes to see stop_ (deregistering wakes it too)
      libusb_handle_events_timeout_completed(ctx_, &tv, nullptr);
    }
  });
}

UsbHotplugWatcher::~UsbHotplugWatcher() {
  stop_ = true;
  if (active_) libusb_hotplug_deregister_callback(ctx_, handle_);
  if (thread_.joinable()) thread_.join();
  if (ctx_) libusb_exit(ctx_);
}


}  // namespace trocar
