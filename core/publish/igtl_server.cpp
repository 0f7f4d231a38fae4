#include "core/publish/igtl_server.h"

#include <mutex>

#include <arpa/inet.h>
#include <netinet/in.h>
#include <netinet/tcp.h>
#include <sys/eventfd.h>
#include <sys/socket.h>
#include <unistd.h>

#include <cerrno>
#include <cstring>
#include <stdexcept>

namespace trocar {
namespace {

[[noreturn]] void fail(const std::string& what, int err = 0) {
  std::string msg = "OpenIGTLink server: " + what;
  if (err != 0) msg += ": " + std::string(std::strerror(err));
  throw std::runtime_error(msg);
}

constexpr size_t kScratchBytes = 4096;
constexpr int kMaxReadsPerService = 16;  // a chatty client cannot starve the others

}  // namespace

std::vector<IgtlServer::Cidr> IgtlServer::parseAllowlist(const std::vector<std::string>& list) {
  std::vector<Cidr> out;
  for (const std::string& entry : list) {
    const size_t slash = entry.find('/');
    const std::string ip = entry.substr(0, slash);
    int bits = 32;
    if (slash != std::string::npos) {
      const std::string b = entry.substr(slash + 1);
      if (b.empty() || b.size() > 2 || b.find_first_not_of("0123456789") != std::string::npos ||
          std::stoi(b) > 32)
        fail("allowlist entry '" + entry + "': prefix length must be 0..32");
      bits = std::stoi(b);
    }
    in_addr a{};
    if (inet_pton(AF_INET, ip.c_str(), &a) != 1)
      fail("allowlist entry '" + entry + "' is not an IPv4 address or CIDR");
    const uint32_t mask = bits == 0 ? 0 : ~uint32_t(0) << (32 - bits);
    out.push_back({ntohl(a.s_addr) & mask, mask});
  }
  return out;
}

void IgtlServer::setAllowlist(const std::vector<std::string>& allowlist) {
  std::vector<Cidr> parsed = parseAllowlist(allowlist);  // throws before anything changes
  std::lock_guard<std::mutex> lock(allow_mutex_);
  allowlist_.swap(parsed);
  recheck_.store(true, std::memory_order_release);
}

IgtlServer::IgtlServer(const IgtlServerOptions& o) : options_(o), ring_(o.queue_messages) {
  const std::string where = o.bind_address + ":" + std::to_string(o.port);
  if (o.max_clients < 1) fail("max_clients must be >= 1");
  if (o.client_buffer_bytes < SpscMessageRing::kSlotBytes)
    fail("client_buffer_bytes must be >= " + std::to_string(SpscMessageRing::kSlotBytes));
  allowlist_ = parseAllowlist(o.allowlist);

  sockaddr_in addr{};
  addr.sin_family = AF_INET;
  addr.sin_port = htons(o.port);
  if (inet_pton(AF_INET, o.bind_address.c_str(), &addr.sin_addr) != 1)
    fail("bind_address '" + o.bind_address + "' is not an IPv4 address");
  listen_fd_ = socket(AF_INET, SOCK_STREAM | SOCK_NONBLOCK | SOCK_CLOEXEC, 0);
  if (listen_fd_ < 0) fail("socket", errno);
  const int one = 1;
  setsockopt(listen_fd_, SOL_SOCKET, SO_REUSEADDR, &one, sizeof(one));
  if (bind(listen_fd_, reinterpret_cast<const sockaddr*>(&addr), sizeof(addr)) != 0 ||
      listen(listen_fd_, 16) != 0) {
    const int err = errno;
    close(listen_fd_);
    fail("cannot listen on " + where, err);
  }
  socklen_t len = sizeof(addr);
  getsockname(listen_fd_, reinterpret_cast<sockaddr*>(&addr), &len);
  port_ = ntohs(addr.sin_port);
  wake_fd_ = eventfd(0, EFD_NONBLOCK | EFD_CLOEXEC);
  if (wake_fd_ < 0) {
    const int err = errno;
    close(listen_fd_);
    fail("eventfd", err);
  }

  clients_.resize(size_t(o.max_clients));
  for (Client& c : clients_) c.buf.reset(new uint8_t[o.client_buffer_bytes]);
  pollfds_.resize(clients_.size() + 2);
  poll_client_.resize(clients_.size() + 2);
}

IgtlServer::~IgtlServer() {
  for (Client& c : clients_)
    if (c.fd >= 0) close(c.fd);
  close(wake_fd_);
  close(listen_fd_);
}

bool IgtlServer::publish(std::span<const uint8_t> message) noexcept {
  if (!ring_.push(message)) {
    queue_full_.fetch_add(1, std::memory_order_relaxed);
    return false;
  }
  published_.fetch_add(1, std::memory_order_relaxed);
  wake();
  return true;
}

void IgtlServer::wake() noexcept {
  const uint64_t one = 1;
  // EAGAIN only if the counter is saturated, and then service() is already woken.
  if (write(wake_fd_, &one, sizeof(one)) < 0) {
  }
}

void IgtlServer::service(int timeout_ms) {
  // A new allowlist also applies to the clients already connected.
  if (recheck_.exchange(false, std::memory_order_acq_rel)) {
    for (Client& c : clients_) {
      if (c.fd >= 0 && !allowed(c.addr)) {
        refused_allowlist_.fetch_add(1, std::memory_order_relaxed);
        closeClient(c);
      }
    }
  }
  size_t n = 0;
  pollfds_[n++] = {listen_fd_, POLLIN, 0};
  pollfds_[n++] = {wake_fd_, POLLIN, 0};
  for (size_t i = 0; i < clients_.size(); ++i) {
    const Client& c = clients_[i];
    if (c.fd < 0) continue;
    poll_client_[n] = int(i);
    pollfds_[n++] = {c.fd, short(POLLIN | (c.end > c.begin ? POLLOUT : 0)), 0};
  }
  if (poll(pollfds_.data(), nfds_t(n), timeout_ms) < 0) return;  // EINTR: next call

  if (pollfds_[1].revents & POLLIN) {
    uint64_t count = 0;
    if (read(wake_fd_, &count, sizeof(count)) < 0) {
    }
  }
  // Client events before accepting, so poll_client_ still maps to the clients that were polled.
  for (size_t k = 2; k < n; ++k) {
    Client& c = clients_[size_t(poll_client_[k])];
    const short ev = pollfds_[k].revents;
    if (ev & (POLLERR | POLLNVAL)) {
      disconnected_.fetch_add(1, std::memory_order_relaxed);
      closeClient(c);
    } else if (ev & (POLLIN | POLLHUP)) {
      drainIncoming(c);
    }
  }
  if (pollfds_[0].revents & POLLIN) acceptAll();

  uint8_t msg[SpscMessageRing::kSlotBytes];
  while (const size_t len = ring_.pop(msg)) {
    for (Client& c : clients_) {
      if (c.fd < 0) continue;
      // Make room by sending first; only a client that still cannot take it is dropped.
      if (!enqueue(c, {msg, len}) && (!flush(c) || !enqueue(c, {msg, len}))) {
        dropped_slow_.fetch_add(1, std::memory_order_relaxed);
        closeClient(c);
      }
    }
  }
  for (Client& c : clients_) {
    if (c.fd >= 0 && c.end > c.begin && !flush(c)) {
      disconnected_.fetch_add(1, std::memory_order_relaxed);
      closeClient(c);
    }
  }
}

void IgtlServer::acceptAll() {
  for (;;) {
    sockaddr_in peer{};
    socklen_t len = sizeof(peer);
    const int fd =
        accept4(listen_fd_, reinterpret_cast<sockaddr*>(&peer), &len, SOCK_NONBLOCK | SOCK_CLOEXEC);
    if (fd < 0) return;  // EAGAIN: none left; ECONNABORTED, EMFILE, ...: retried next call
    if (!allowed(ntohl(peer.sin_addr.s_addr))) {
      refused_allowlist_.fetch_add(1, std::memory_order_relaxed);  // counted before the peer
      close(fd);                                                   // can see the close
      continue;
    }
    Client* slot = nullptr;
    for (Client& c : clients_)
      if (c.fd < 0) {
        slot = &c;
        break;
      }
    if (!slot) {
      refused_limit_.fetch_add(1, std::memory_order_relaxed);
      close(fd);
      continue;
    }
    const int one = 1;
    setsockopt(fd, IPPROTO_TCP, TCP_NODELAY, &one, sizeof(one));  // 106-byte poses, now
    if (options_.socket_send_buffer_bytes > 0)
      setsockopt(fd, SOL_SOCKET, SO_SNDBUF, &options_.socket_send_buffer_bytes, sizeof(int));
    slot->fd = fd;
    slot->addr = ntohl(peer.sin_addr.s_addr);
    slot->begin = slot->end = 0;
    // clients before accepted (release; counters() loads accepted first, acquire): whoever
    // sees the admission counted also sees the client in `clients`.
    clients_now_.fetch_add(1, std::memory_order_relaxed);
    accepted_.fetch_add(1, std::memory_order_release);
  }
}

bool IgtlServer::allowed(uint32_t addr) const {
  std::lock_guard<std::mutex> lock(allow_mutex_);  // service thread vs setAllowlist only
  for (const Cidr& c : allowlist_)
    if ((addr & c.mask) == c.net) return true;
  return false;
}

bool IgtlServer::enqueue(Client& c, std::span<const uint8_t> m) {
  const size_t cap = options_.client_buffer_bytes;
  if (c.end + m.size() > cap && c.begin > 0) {  // compact: unsent bytes to the front
    std::memmove(c.buf.get(), c.buf.get() + c.begin, c.end - c.begin);
    c.end -= c.begin;
    c.begin = 0;
  }
  if (c.end + m.size() > cap) return false;
  std::memcpy(c.buf.get() + c.end, m.data(), m.size());
  c.end += m.size();
  messages_to_clients_.fetch_add(1, std::memory_order_relaxed);
  return true;
}

bool IgtlServer::flush(Client& c) {
  while (c.begin < c.end) {
    const ssize_t n =
        send(c.fd, c.buf.get() + c.begin, c.end - c.begin, MSG_DONTWAIT | MSG_NOSIGNAL);
    if (n > 0) {
      c.begin += size_t(n);
      bytes_sent_.fetch_add(uint64_t(n), std::memory_order_relaxed);
    } else if (n < 0 && errno == EINTR) {
      continue;
    } else if (n < 0 && (errno == EAGAIN || errno == EWOULDBLOCK)) {
      return true;  // kernel buffer full; the rest waits in ours
    } else {
      return false;  // EPIPE, ECONNRESET, ...
    }
  }
  c.begin = c.end = 0;
  return true;
}

void IgtlServer::drainIncoming(Client& c) {
  uint8_t scratch[kScratchBytes];
  for (int i = 0; i < kMaxReadsPerService; ++i) {
    const ssize_t n = recv(c.fd, scratch, sizeof(scratch), MSG_DONTWAIT);
    if (n > 0) continue;  // discarded: nothing a client sends changes our state
    if (n < 0 && (errno == EAGAIN || errno == EWOULDBLOCK || errno == EINTR)) return;
    disconnected_.fetch_add(1, std::memory_order_relaxed);
    closeClient(c);  // 0: orderly close; < 0: reset
    return;
  }
}

void IgtlServer::closeClient(Client& c) {
  close(c.fd);
  c.fd = -1;
  c.begin = c.end = 0;
  clients_now_.fetch_sub(1, std::memory_order_relaxed);
}

IgtlServer::Counters IgtlServer::counters() const {
  Counters k;
  k.published = published_.load(std::memory_order_relaxed);
  k.queue_full = queue_full_.load(std::memory_order_relaxed);
  k.accepted = accepted_.load(std::memory_order_acquire);
  k.refused_allowlist = refused_allowlist_.load(std::memory_order_relaxed);
  k.refused_limit = refused_limit_.load(std::memory_order_relaxed);
  k.dropped_slow = dropped_slow_.load(std::memory_order_relaxed);
  k.disconnected = disconnected_.load(std::memory_order_relaxed);
  k.messages_to_clients = messages_to_clients_.load(std::memory_order_relaxed);
  k.bytes_sent = bytes_sent_.load(std::memory_order_relaxed);
  k.clients = clients_now_.load(std::memory_order_relaxed);
  return k;
}

}  // namespace trocar
