#include "core/publish/udp_publisher.h"

#include <arpa/inet.h>
#include <netdb.h>
#include <netinet/in.h>
#include <sys/socket.h>
#include <unistd.h>

#include <cerrno>
#include <cstring>
#include <stdexcept>

namespace trocar {
namespace {

[[noreturn]] void fail(const std::string& dest, const std::string& what, int err = 0) {
  std::string msg = "UDP destination '" + dest + "': " + what;
  if (err != 0) msg += ": " + std::string(std::strerror(err));
  throw std::runtime_error(msg);
}

sockaddr_in resolve(const std::string& dest) {
  const size_t colon = dest.rfind(':');
  if (colon == std::string::npos || colon == 0 || colon + 1 == dest.size())
    fail(dest, "expected host:port");
  const std::string host = dest.substr(0, colon);
  const std::string port_text = dest.substr(colon + 1);
  size_t used = 0;
  long port = 0;
  try {
    port = std::stol(port_text, &used);
  } catch (const std::exception&) {
    used = 0;
  }
  if (used != port_text.size() || port < 1 || port > 65535)
    fail(dest, "bad port '" + port_text + "'");

  addrinfo hints{};
  hints.ai_family = AF_INET;  // IPv4 only, as documented
  hints.ai_socktype = SOCK_DGRAM;
  addrinfo* res = nullptr;
  if (const int rc = getaddrinfo(host.c_str(), nullptr, &hints, &res); rc != 0 || !res)
    fail(dest, "cannot resolve '" + host + "': " + gai_strerror(rc));
  sockaddr_in addr{};
  std::memcpy(&addr, res->ai_addr, sizeof(addr));
  freeaddrinfo(res);
  addr.sin_port = htons(uint16_t(port));
  return addr;
}

std::string toText(const sockaddr_in& a) {
  char buf[INET_ADDRSTRLEN] = {};
  inet_ntop(AF_INET, &a.sin_addr, buf, sizeof(buf));
  return std::string(buf) + ":" + std::to_string(ntohs(a.sin_port));
}

void setOpt(int fd, int level, int name, const void* v, socklen_t len, const std::string& dest,
            const char* what) {
  if (setsockopt(fd, level, name, v, len) != 0)
    fail(dest, std::string("setsockopt ") + what, errno);
}

}  // namespace

UdpPublisher::UdpPublisher(const UdpPublisherOptions& o)
    : dests_(new Destination[o.destinations.size()]), n_(o.destinations.size()) {
  try {
    for (size_t i = 0; i < n_; ++i) {
      Destination& d = dests_[i];
      d.name = o.destinations[i];
      const sockaddr_in addr = resolve(d.name);
      d.address = toText(addr);
      d.fd = socket(AF_INET, SOCK_DGRAM | SOCK_NONBLOCK | SOCK_CLOEXEC, 0);
      if (d.fd < 0) fail(d.name, "socket", errno);
      if (IN_MULTICAST(ntohl(addr.sin_addr.s_addr))) {
        if (o.multicast_ttl < 0 || o.multicast_ttl > 255)
          fail(d.name, "multicast_ttl not in 0..255");
        const int ttl = o.multicast_ttl;
        const int loop = o.multicast_loopback ? 1 : 0;
        setOpt(d.fd, IPPROTO_IP, IP_MULTICAST_TTL, &ttl, sizeof(ttl), d.name, "IP_MULTICAST_TTL");
        setOpt(d.fd, IPPROTO_IP, IP_MULTICAST_LOOP, &loop, sizeof(loop), d.name,
               "IP_MULTICAST_LOOP");
        if (!o.multicast_interface.empty()) {
          in_addr ifaddr{};
          if (inet_pton(AF_INET, o.multicast_interface.c_str(), &ifaddr) != 1)
            fail(d.name,
                 "multicast_interface '" + o.multicast_interface + "' is not an IPv4 address");
          setOpt(d.fd, IPPROTO_IP, IP_MULTICAST_IF, &ifaddr, sizeof(ifaddr), d.name,
                 "IP_MULTICAST_IF");
        }
      }
      if (connect(d.fd, reinterpret_cast<const sockaddr*>(&addr), sizeof(addr)) != 0)
        fail(d.name, "connect to " + d.address, errno);
    }
  } catch (...) {
    for (size_t i = 0; i < n_; ++i)
      if (dests_[i].fd >= 0) close(dests_[i].fd);
    throw;
  }
}

UdpPublisher::~UdpPublisher() {
  for (size_t i = 0; i < n_; ++i)
    if (dests_[i].fd >= 0) close(dests_[i].fd);
}

size_t UdpPublisher::publish(std::span<const uint8_t> message) noexcept {
  size_t ok = 0;
  for (size_t i = 0; i < n_; ++i) {
    Destination& d = dests_[i];
    const ssize_t n = send(d.fd, message.data(), message.size(), MSG_DONTWAIT | MSG_NOSIGNAL);
    if (n == ssize_t(message.size())) {
      d.sent.fetch_add(1, std::memory_order_relaxed);
      ++ok;
    } else {
      // A pending ICMP error is reported (and cleared) by this send; the next one goes out.
      d.last_errno.store(n < 0 ? errno : EMSGSIZE, std::memory_order_relaxed);
      d.errors.fetch_add(1, std::memory_order_relaxed);
    }
  }
  return ok;
}

UdpPublisher::Counters UdpPublisher::counters(size_t i) const {
  const Destination& d = dests_[i];
  return {d.sent.load(std::memory_order_relaxed), d.errors.load(std::memory_order_relaxed),
          d.last_errno.load(std::memory_order_relaxed)};
}

}  // namespace trocar
