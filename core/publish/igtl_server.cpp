#include "core/publish/igtl_server.h"

#include <arpa/inet.h>
#include <linux/inet_diag.h>
#include <linux/netlink.h>
#include <linux/sock_diag.h>
#include <linux/sockios.h>
#include <netinet/in.h>
#include <netinet/tcp.h>
#include <spdlog/spdlog.h>
#include <sys/eventfd.h>
#include <sys/ioctl.h>
#include <sys/socket.h>
#include <unistd.h>

#include <algorithm>
#include <cerrno>
#include <cstdio>
#include <cstring>
#include <mutex>
#include <stdexcept>

#include "core/rt/clock.h"

namespace trocar {
namespace {

[[noreturn]] void fail(const std::string& what, int err = 0) {
  std::string msg = "OpenIGTLink server: " + what;
  if (err != 0) msg += ": " + std::string(std::strerror(err));
  throw std::runtime_error(msg);
}

constexpr size_t kScratchBytes = 4096;
constexpr int kMaxReadsPerService = 16;           // a chatty client cannot starve the others
constexpr int64_t kCheckNs = 100'000'000;         // stall checks at most this far apart
constexpr int64_t kLogWindowNs = 10'000'000'000;  // log_burst lines per window

std::string addressName(uint32_t addr_host_order, uint16_t port) {
  in_addr a{htonl(addr_host_order)};
  char ip[INET_ADDRSTRLEN] = {};
  inet_ntop(AF_INET, &a, ip, sizeof(ip));
  return std::string(ip) + ":" + std::to_string(port);
}

std::string seconds(int64_t ns) {
  char b[32];
  std::snprintf(b, sizeof(b), "%.1f s", double(ns) * 1e-9);
  return b;
}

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

  // Optional: without it (no AF_NETLINK), a local reader's unread bytes are not seen.
  diag_fd_ = socket(AF_NETLINK, SOCK_RAW | SOCK_CLOEXEC, NETLINK_SOCK_DIAG);

  clients_.resize(size_t(o.max_clients));
  for (Client& c : clients_) c.buf.reset(new uint8_t[o.client_buffer_bytes]);
  pollfds_.resize(clients_.size() + 2);
  poll_client_.resize(clients_.size() + 2);
}

IgtlServer::~IgtlServer() {
  if (log_suppressed_ > 0)
    emit("OpenIGTLink: " + std::to_string(log_suppressed_) + " more refusals/drops not logged");
  for (Client& c : clients_)
    if (c.fd >= 0) close(c.fd);
  if (diag_fd_ >= 0) close(diag_fd_);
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

void IgtlServer::recheckAllowlist() {
  // A new allowlist also applies to the clients already connected.
  if (!recheck_.exchange(false, std::memory_order_acq_rel)) return;
  for (Client& c : clients_)
    if (c.fd >= 0 && !allowed(c.addr)) drop(c, refused_allowlist_, "no longer in the allowlist");
}

int IgtlServer::pollTimeout(int timeout_ms) const {
  if (options_.idle_timeout_ms <= 0 || clients_now_.load(std::memory_order_relaxed) == 0)
    return timeout_ms;
  // Wake for the next stall check, which an idle stream would otherwise never reach.
  const int64_t left = std::max<int64_t>(0, next_check_ns_ - monotonicNs());
  const int until = int((left + 999'999) / 1'000'000);
  return timeout_ms < 0 ? until : std::min(timeout_ms, until);
}

void IgtlServer::service(int timeout_ms) {
  recheckAllowlist();
  size_t n = 0;
  pollfds_[n++] = {listen_fd_, POLLIN, 0};
  pollfds_[n++] = {wake_fd_, POLLIN, 0};
  for (size_t i = 0; i < clients_.size(); ++i) {
    const Client& c = clients_[i];
    if (c.fd < 0) continue;
    poll_client_[n] = int(i);
    pollfds_[n++] = {c.fd, short(POLLIN | (c.end > c.begin ? POLLOUT : 0)), 0};
  }
  if (poll(pollfds_.data(), nfds_t(n), pollTimeout(timeout_ms)) < 0) return;  // EINTR: next call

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
      if (!enqueue(c, {msg, len}) && (!flush(c) || !enqueue(c, {msg, len})))
        drop(c, dropped_slow_,
             "its send buffer is full (" + std::to_string(c.end - c.begin) + " bytes unsent)");
    }
  }
  for (Client& c : clients_) {
    if (c.fd >= 0 && c.end > c.begin && !flush(c)) {
      disconnected_.fetch_add(1, std::memory_order_relaxed);
      closeClient(c);
    }
  }
  if (options_.idle_timeout_ms > 0) {
    const int64_t now = monotonicNs();
    if (now >= next_check_ns_) {
      checkStalled(now);
      next_check_ns_ = now + std::min(kCheckNs, int64_t(options_.idle_timeout_ms) * 200'000);
    }
  }
}

size_t IgtlServer::probe(Client& c, int64_t now) {
  // SIOCOUTQ: bytes the kernel holds, sent or not, that the peer has not acknowledged.
  int outq = 0;
  if (ioctl(c.fd, SIOCOUTQ, &outq) == 0 && outq >= 0 && uint64_t(outq) <= c.handed) {
    const uint64_t acked = c.handed - uint64_t(outq);
    if (acked != c.acked) {
      c.acked = acked;
      c.active_ns = now;
    }
  }
  // SIOCOUTQNSD: of those, the bytes not sent yet (a closed receive window, a dead path).
  int notsent = 0;
  if (ioctl(c.fd, SIOCOUTQNSD, &notsent) != 0 || notsent < 0) notsent = 0;
  // A peer's kernel may acknowledge megabytes its program never reads (its receive buffer
  // grows): on this host, its receive queue says what it has not read.
  const int64_t unread = peerUnread(c);
  return (c.end - c.begin) + size_t(notsent) + size_t(std::max<int64_t>(0, unread));
}

int64_t IgtlServer::peerUnread(const Client& c) const {
  if (diag_fd_ < 0) return -1;
  alignas(nlmsghdr) uint8_t buf[4096];
  while (recv(diag_fd_, buf, sizeof(buf), MSG_DONTWAIT) > 0) {  // a late answer, if any
  }
  struct {
    nlmsghdr nlh;
    inet_diag_req_v2 req;
  } q{};
  q.nlh.nlmsg_len = sizeof(q);
  q.nlh.nlmsg_type = SOCK_DIAG_BY_FAMILY;
  q.nlh.nlmsg_flags = NLM_F_REQUEST;
  q.req.sdiag_family = AF_INET;
  q.req.sdiag_protocol = IPPROTO_TCP;
  q.req.idiag_states = ~0u;
  q.req.id.idiag_sport = htons(c.port);  // the peer's socket: its end is the source
  q.req.id.idiag_dport = htons(c.local_port);
  q.req.id.idiag_src[0] = htonl(c.addr);
  q.req.id.idiag_dst[0] = htonl(c.local_addr);
  q.req.id.idiag_cookie[0] = q.req.id.idiag_cookie[1] = INET_DIAG_NOCOOKIE;
  if (send(diag_fd_, &q, sizeof(q), 0) != ssize_t(sizeof(q))) return -1;
  // The kernel answers within send(); nothing to wait for.
  const ssize_t n = recv(diag_fd_, buf, sizeof(buf), MSG_DONTWAIT);
  const auto* h = reinterpret_cast<const nlmsghdr*>(buf);
  if (n <= 0 || !NLMSG_OK(h, size_t(n)) || h->nlmsg_type != SOCK_DIAG_BY_FAMILY ||
      h->nlmsg_len < NLMSG_LENGTH(sizeof(inet_diag_msg)))
    return -1;  // NLMSG_ERROR: not a socket of this host (a remote peer)
  return int64_t(reinterpret_cast<const inet_diag_msg*>(NLMSG_DATA(h))->idiag_rqueue);
}

void IgtlServer::checkStalled(int64_t now) {
  const int64_t limit = int64_t(options_.idle_timeout_ms) * 1'000'000;
  for (Client& c : clients_) {
    if (c.fd < 0) continue;
    const size_t backlog = probe(c, now);
    const bool shrank = backlog == 0 || backlog < c.last_backlog;  // it consumed some
    c.last_backlog = backlog;
    if (shrank) {
      c.backlog_since_ns = 0;
    } else if (c.backlog_since_ns == 0) {
      c.backlog_since_ns = now;
    } else if (now - c.backlog_since_ns >= limit) {
      drop(c, dropped_stalled_,
           "stalled: its backlog (" + std::to_string(backlog) + " bytes) did not shrink for " +
               seconds(now - c.backlog_since_ns) + " (it stopped reading)");
    }
  }
}

IgtlServer::Client* IgtlServer::evictSilent(const std::string& newcomer) {
  if (options_.idle_timeout_ms <= 0) return nullptr;
  const int64_t now = monotonicNs();
  const int64_t limit = int64_t(options_.idle_timeout_ms) * 1'000'000;
  Client* victim = nullptr;
  for (Client& c : clients_) {
    if (c.fd < 0 || c.heard) continue;
    probe(c, now);
    if (now - c.active_ns >= limit && (!victim || c.active_ns < victim->active_ns)) victim = &c;
  }
  if (!victim) return nullptr;
  drop(*victim, dropped_idle_,
       "silent for " + seconds(now - victim->active_ns) +
           " (sent nothing, acknowledged nothing); its slot goes to " + newcomer);
  return victim;
}

void IgtlServer::drop(Client& c, std::atomic<uint64_t>& counter, const std::string& why) {
  counter.fetch_add(1, std::memory_order_relaxed);  // counted and logged before the peer
  note("OpenIGTLink: dropped " + addressName(c.addr, c.port) + ": " + why);  // sees the close
  closeClient(c);
}

void IgtlServer::note(const std::string& line) {
  const int64_t now = monotonicNs();
  if (now - log_window_ns_ >= kLogWindowNs) {
    if (log_suppressed_ > 0)
      emit("OpenIGTLink: " + std::to_string(log_suppressed_) +
           " more refusals/drops not logged (the counters have them all)");
    log_window_ns_ = now;
    log_lines_ = 0;
    log_suppressed_ = 0;
  }
  if (log_lines_ >= options_.log_burst) {
    ++log_suppressed_;
    return;
  }
  ++log_lines_;
  emit(line);
}

void IgtlServer::emit(const std::string& line) const {
  if (options_.log)
    options_.log(line);
  else
    spdlog::warn("{}", line);
}

void IgtlServer::acceptAll() {
  for (;;) {
    sockaddr_in peer{};
    socklen_t len = sizeof(peer);
    const int fd =
        accept4(listen_fd_, reinterpret_cast<sockaddr*>(&peer), &len, SOCK_NONBLOCK | SOCK_CLOEXEC);
    if (fd < 0) return;  // EAGAIN: none left; ECONNABORTED, EMFILE, ...: retried next call
    const std::string name = addressName(ntohl(peer.sin_addr.s_addr), ntohs(peer.sin_port));
    if (!allowed(ntohl(peer.sin_addr.s_addr))) {
      refused_allowlist_.fetch_add(1, std::memory_order_relaxed);       // counted and logged
      note("OpenIGTLink: refused " + name + ": not in the allowlist");  // before the peer
      close(fd);                                                        // can see the close
      continue;
    }
    Client* slot = nullptr;
    for (Client& c : clients_)
      if (c.fd < 0) {
        slot = &c;
        break;
      }
    if (!slot) slot = evictSilent(name);
    if (!slot) {
      refused_limit_.fetch_add(1, std::memory_order_relaxed);
      note("OpenIGTLink: refused " + name + ": max_clients (" +
           std::to_string(options_.max_clients) + ") connected, none of them silent");
      close(fd);
      continue;
    }
    admit(*slot, fd, ntohl(peer.sin_addr.s_addr), ntohs(peer.sin_port));
  }
}

void IgtlServer::admit(Client& slot, int fd, uint32_t addr, uint16_t port) {
  const int one = 1;
  setsockopt(fd, IPPROTO_TCP, TCP_NODELAY, &one, sizeof(one));  // 106-byte poses, now
  // A fixed SO_SNDBUF also stops the kernel's autotuning (up to MBs of stale poses).
  if (options_.socket_send_buffer_bytes > 0)
    setsockopt(fd, SOL_SOCKET, SO_SNDBUF, &options_.socket_send_buffer_bytes, sizeof(int));
  slot.fd = fd;
  slot.addr = addr;
  slot.port = port;
  slot.begin = slot.end = 0;
  slot.heard = false;
  slot.handed = slot.acked = 0;
  slot.active_ns = monotonicNs();
  slot.backlog_since_ns = 0;
  slot.last_backlog = 0;
  sockaddr_in local{};
  socklen_t len = sizeof(local);
  getsockname(fd, reinterpret_cast<sockaddr*>(&local), &len);
  slot.local_addr = ntohl(local.sin_addr.s_addr);
  slot.local_port = ntohs(local.sin_port);
  // clients before accepted (release; counters() loads accepted first, acquire): whoever
  // sees the admission counted also sees the client in `clients`.
  clients_now_.fetch_add(1, std::memory_order_relaxed);
  accepted_.fetch_add(1, std::memory_order_release);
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
      c.handed += uint64_t(n);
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
    if (n > 0) {  // discarded: nothing a client sends changes our state
      c.heard = true;
      continue;
    }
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
  k.dropped_stalled = dropped_stalled_.load(std::memory_order_relaxed);
  k.dropped_idle = dropped_idle_.load(std::memory_order_relaxed);
  k.disconnected = disconnected_.load(std::memory_order_relaxed);
  k.messages_to_clients = messages_to_clients_.load(std::memory_order_relaxed);
  k.bytes_sent = bytes_sent_.load(std::memory_order_relaxed);
  k.clients = clients_now_.load(std::memory_order_relaxed);
  return k;
}

}  // namespace trocar
