#include "core/publish/pose_listener.h"

#include <arpa/inet.h>
#include <netdb.h>
#include <netinet/in.h>
#include <poll.h>
#include <pwd.h>
#include <sys/socket.h>
#include <time.h>
#include <unistd.h>

#include <algorithm>
#include <cerrno>
#include <cmath>
#include <cstring>
#include <stdexcept>

#include "core/publish/igtl_codec.h"
#include "core/util/error.h"

namespace trocar {
namespace {

constexpr int64_t kMs = 1'000'000;
constexpr size_t kMaxIgtlBody = 1 << 20;  // larger is a framing error, not a pose
constexpr size_t kRxBytes = 64 * 1024;

void sleepNs(int64_t ns) {
  const timespec ts{time_t(ns / 1'000'000'000), long(ns % 1'000'000'000)};
  clock_nanosleep(CLOCK_MONOTONIC, 0, &ts, nullptr);  // EINTR: just poll again sooner
}

int pollMs(int64_t ns) { return int(std::clamp<int64_t>((ns + kMs - 1) / kMs, 0, 1000)); }

std::string errnoText(int err) { return std::strerror(err); }

/// "PORT" or "ADDR:PORT"; ADDR may be empty for kUdp (any address).
void splitHostPort(const std::string& what, const std::string& text, bool host_required,
                   std::string* host, uint16_t* port) {
  const size_t colon = text.rfind(':');
  std::string port_text = colon == std::string::npos ? text : text.substr(colon + 1);
  *host = colon == std::string::npos ? "" : text.substr(0, colon);
  if (host_required && host->empty())
    throw InputError(what + " '" + text + "': expected HOST:PORT");
  if (port_text.empty() || port_text.size() > 5 ||
      port_text.find_first_not_of("0123456789") != std::string::npos ||
      std::stol(port_text) > 65535)
    throw InputError(what + " '" + text + "': bad port '" + port_text + "' (expected 0..65535)");
  *port = uint16_t(std::stol(port_text));
}

in_addr resolve(const std::string& what, const std::string& text, const std::string& host,
                int socktype) {
  addrinfo hints{};
  hints.ai_family = AF_INET;  // the daemon publishes IPv4 only
  hints.ai_socktype = socktype;
  addrinfo* res = nullptr;
  if (const int rc = getaddrinfo(host.c_str(), nullptr, &hints, &res); rc != 0 || !res)
    throw InputError(what + " '" + text + "': cannot resolve '" + host + "': " + gai_strerror(rc));
  const in_addr a = reinterpret_cast<const sockaddr_in*>(res->ai_addr)->sin_addr;
  freeaddrinfo(res);
  return a;
}

void fromShm(const trocar_pose& p, ReceivedPose* r) {
  r->seq = p.seq;
  r->t_ns = p.t_ns;
  r->t_recv_ns = PoseListener::nowNs();
  r->t_pub_ns = p.t_pub_ns;
  const Eigen::Quaterniond q(p.q_w_c[3], p.q_w_c[0], p.q_w_c[1], p.q_w_c[2]);  // (w, x, y, z)
  r->T_w_c = SE3d(SO3d(q), Eigen::Vector3d(p.t_w_c[0], p.t_w_c[1], p.t_w_c[2]));
  r->has_status = true;
  r->status = p.status;
  r->quality = p.quality;
  r->p_w_trocar = Eigen::Vector3d(p.p_w_trocar[0], p.p_w_trocar[1], p.p_w_trocar[2]);
}

std::string uidText(uid_t uid) {
  std::vector<char> buf(4096);
  passwd pw;
  passwd* found = nullptr;
  std::string s = "uid " + std::to_string(uid);
  if (getpwuid_r(uid, &pw, buf.data(), buf.size(), &found) == 0 && found)
    s += std::string(" (") + found->pw_name + ")";
  return s;
}

/// A user name or number; the default (the service user) falls back to our own uid.
uid_t resolveOwner(const std::string& owner) {
  if (!owner.empty() && owner.find_first_not_of("0123456789") == std::string::npos &&
      owner.size() <= 10 && std::stoull(owner) < uint64_t(uid_t(-1)))
    return uid_t(std::stoull(owner));
  if (owner == TROCAR_POSE_SHM_SERVICE_USER) return trocar_pose_shm_default_owner();
  std::vector<char> buf(4096);
  passwd pw;
  passwd* found = nullptr;
  if (owner.empty() || getpwnam_r(owner.c_str(), &pw, buf.data(), buf.size(), &found) != 0 ||
      !found)
    throw InputError("owner '" + owner + "': no such user (expected a user name or uid)");
  return found->pw_uid;
}

std::string toText(in_addr a, uint16_t port) {
  char buf[INET_ADDRSTRLEN] = {};
  inet_ntop(AF_INET, &a, buf, sizeof(buf));
  return std::string(buf) + ":" + std::to_string(port);
}

}  // namespace

int64_t PoseListener::nowNs() {
  timespec ts{};
  clock_gettime(CLOCK_MONOTONIC, &ts);
  return int64_t(ts.tv_sec) * 1'000'000'000 + ts.tv_nsec;
}

double PoseListenerStats::rateHz() const {
  if (received < 2 || last_recv_ns <= first_recv_ns) return 0;
  return double(received - 1) / (double(last_recv_ns - first_recv_ns) * 1e-9);
}

PoseListener::PoseListener(const PoseListenerOptions& options) : options_(options) {
  stats_.latency_ms.reserve(options_.reserve_samples);
  using Source = PoseListenerOptions::Source;
  if (options_.source == Source::kShm) {
    startShm();
    return;
  }
  const bool udp = options_.source == Source::kUdp;
  const std::string what = udp ? "UDP address" : "OpenIGTLink server";
  std::string host;
  uint16_t port = 0;
  splitHostPort(what, options_.address, !udp, &host, &port);
  if (!udp && port == 0) throw InputError(what + " '" + options_.address + "': port 0");
  in_addr addr{};
  addr.s_addr = htonl(INADDR_ANY);
  if (!host.empty()) addr = resolve(what, options_.address, host, udp ? SOCK_DGRAM : SOCK_STREAM);
  rx_.resize(kRxBytes);
  scratch_.device.reserve(kIgtlDeviceNameSize);
  fd_ = socket(AF_INET, (udp ? SOCK_DGRAM : SOCK_STREAM) | SOCK_NONBLOCK | SOCK_CLOEXEC, 0);
  if (fd_ < 0) throw std::runtime_error(what + ": socket: " + errnoText(errno));
  if (udp)
    bindUdp(what, addr.s_addr, port);
  else
    connectTcp(what, addr.s_addr, port);
  setState(State::kReceiving, "");
}

void PoseListener::startShm() {
  std::string& name = options_.address;
  if (name.empty()) name = TROCAR_POSE_SHM_DEFAULT_NAME;
  if (name[0] != '/') name = "/" + name;
  if (!trocar_pose_shm_name_valid(name.c_str()))
    throw InputError("shared memory name '" + name +
                     "': expected /NAME (POSIX shm, e.g. /trocar-poses) or an absolute path "
                     "(e.g. " TROCAR_POSE_SHM_DEFAULT_NAME ")");
  stats_.publish_latency_ms.reserve(options_.reserve_samples);
  owner_uid_ = resolveOwner(options_.owner);
  last_progress_ns_ = nowNs();
  openShm(false);
}

void PoseListener::failSocket(const std::string& what, const std::string& msg, int err) {
  ::close(fd_);
  fd_ = -1;
  throw InputError(what + " '" + options_.address + "': " + msg + ": " + errnoText(err));
}

// A multicast group is joined on any interface, its port bound on any address.
void PoseListener::bindUdp(const std::string& what, uint32_t addr_be, uint16_t port) {
  sockaddr_in addr{};
  addr.sin_family = AF_INET;
  addr.sin_port = htons(port);
  addr.sin_addr.s_addr = addr_be;
  const bool multicast = IN_MULTICAST(ntohl(addr.sin_addr.s_addr));
  const int one = 1, rcvbuf = 1 << 20;  // a burst of poses must not overflow the default
  setsockopt(fd_, SOL_SOCKET, SO_RCVBUF, &rcvbuf, sizeof(rcvbuf));
  if (multicast) setsockopt(fd_, SOL_SOCKET, SO_REUSEADDR, &one, sizeof(one));
  sockaddr_in bind_addr = addr;
  if (multicast) bind_addr.sin_addr.s_addr = htonl(INADDR_ANY);  // receive the group's
  if (bind(fd_, reinterpret_cast<const sockaddr*>(&bind_addr), sizeof(bind_addr)) != 0)
    failSocket(what, "cannot bind " + toText(bind_addr.sin_addr, port), errno);
  if (multicast) {
    ip_mreq m{};
    m.imr_multiaddr = addr.sin_addr;
    m.imr_interface.s_addr = htonl(INADDR_ANY);
    if (setsockopt(fd_, IPPROTO_IP, IP_ADD_MEMBERSHIP, &m, sizeof(m)) != 0)
      failSocket(what, "cannot join multicast group", errno);
  }
  socklen_t len = sizeof(bind_addr);
  getsockname(fd_, reinterpret_cast<sockaddr*>(&bind_addr), &len);
  port_ = ntohs(bind_addr.sin_port);
}

// Non-blocking connect bounded by connect_timeout_ms, so a black-holed host fails too.
void PoseListener::connectTcp(const std::string& what, uint32_t addr_be, uint16_t port) {
  sockaddr_in addr{};
  addr.sin_family = AF_INET;
  addr.sin_port = htons(port);
  addr.sin_addr.s_addr = addr_be;
  const std::string target = toText(addr.sin_addr, port);
  if (connect(fd_, reinterpret_cast<const sockaddr*>(&addr), sizeof(addr)) != 0) {
    if (errno != EINPROGRESS) failSocket(what, "connect to " + target, errno);
    pollfd p{fd_, POLLOUT, 0};
    const int n = ::poll(&p, 1, options_.connect_timeout_ms);
    if (n == 0) failSocket(what, "connect to " + target, ETIMEDOUT);
    int err = 0;
    socklen_t len = sizeof(err);
    if (n < 0)
      err = errno;
    else
      getsockopt(fd_, SOL_SOCKET, SO_ERROR, &err, &len);
    if (err != 0) failSocket(what, "connect to " + target, err);
  }
  port_ = port;
}

PoseListener::~PoseListener() {
  closeShm();
  if (fd_ >= 0) ::close(fd_);
}

void PoseListener::setState(State s, std::string message) {
  state_ = s;
  state_message_ = std::move(message);
}

size_t PoseListener::poll(int64_t timeout_ns, const Callback& on_pose) {
  switch (options_.source) {
    case PoseListenerOptions::Source::kShm:
      return pollShm(timeout_ns, on_pose);
    case PoseListenerOptions::Source::kUdp:
      return pollUdp(timeout_ns, on_pose);
    case PoseListenerOptions::Source::kIgtl:
      return pollIgtl(timeout_ns, on_pose);
  }
  return 0;
}

void PoseListener::deliver(ReceivedPose& p, const Callback& cb) {
  PoseListenerStats& s = stats_;
  if (s.received++ == 0) s.first_recv_ns = p.t_recv_ns;
  s.last_recv_ns = p.t_recv_ns;
  if (p.t_ns != 0) s.latency_ms.add(p.latencyMs());
  if (p.has_status) {
    s.publish_latency_ms.add(double(p.t_pub_ns - p.t_ns) * 1e-6);
    if (p.status < s.status.size())
      ++s.status[p.status];
    else
      ++s.status_unknown;
  }
  if (cb) cb(p);
}

// ---------------------------------------------------------------- shared memory

bool PoseListener::openShm(bool reopen) {
  const std::string& name = options_.address;
  const int rc = trocar_pose_reader_open_owned(&reader_, name.c_str(), owner_uid_);
  if (rc != TROCAR_SHM_OK) {
    if (rc == TROCAR_SHM_EOWNER || rc == TROCAR_SHM_EMODE) {
      const std::string why =
          "shared memory " + name + ": " +
          (rc == TROCAR_SHM_EOWNER
               ? "owned by " + uidText(reader_.owner) + ", expected " + uidText(owner_uid_) +
                     ": not trocard's segment (an impostor?), refused"
               : "mode " + std::to_string((reader_.mode >> 6) & 7) +
                     std::to_string((reader_.mode >> 3) & 7) + std::to_string(reader_.mode & 7) +
                     ": writable by others than its owner, refused");
      if (!shm_opened_once_) throw InputError(why);
      setState(State::kWaiting, why);  // after a restart: the real one may yet come back
      return false;
    }
    // Absent, being set up, or its writer dead: wait. Anything else will not fix itself.
    if (rc == -ENOENT || rc == TROCAR_SHM_ENOTREADY || rc == TROCAR_SHM_ENOWRITER) {
      setState(State::kWaiting, "waiting for " + name + ": " + trocar_pose_shm_strerror(rc));
      return false;
    }
    if (shm_opened_once_) {  // e.g. replaced by something else mid-run: keep retrying
      setState(State::kWaiting, "cannot reopen " + name + ": " + trocar_pose_shm_strerror(rc));
      return false;
    }
    throw InputError("shared memory " + name + ": " + trocar_pose_shm_strerror(rc));
  }
  shm_open_ = true;
  const uint64_t latest = trocar_pose_latest_seq(&reader_);
  if (!reopen) {
    next_seq_ = latest ? latest : 1;  // from the newest pose on, not the history
  } else {
    // A new writer: continue with the oldest pose its ring still holds; poses it published
    // before that are missed (they went by while we noticed the restart).
    const uint64_t n = reader_.slot_count;
    next_seq_ = latest > n ? latest - n + 2 : 1;
    stats_.missed += next_seq_ - 1;
    ++stats_.reopens;
  }
  shm_opened_once_ = true;
  last_t_ns_ = 0;
  last_progress_ns_ = last_stale_check_ns_ = nowNs();
  setState(State::kReceiving, "");
  return true;
}

void PoseListener::closeShm() {
  if (shm_open_) trocar_pose_reader_close(&reader_);
  shm_open_ = false;
}

// The writer never shrinks the segment; if it did shrink, the next read would raise SIGBUS:
// stop first. One fstat per read (a read every pose or every 1 ms idle).
bool PoseListener::shmIntact() {
  const int rc = trocar_pose_reader_check(&reader_);
  if (rc == TROCAR_SHM_OK) return true;
  closeShm();
  setState(State::kClosed, "shared memory " + options_.address +
                               (rc == TROCAR_SHM_ETRUNCATED
                                    ? " truncated under the reader (replaced or tampered with)"
                                    : ": " + std::string(trocar_pose_shm_strerror(rc))) +
                               "; stopped reading");
  return false;
}

// A valid pose (trocar_pose_read_seq checked it) must also not go back in time.
bool PoseListener::takeShm(const trocar_pose& p) {
  if (p.t_ns < last_t_ns_) {
    ++stats_.invalid;
    return false;
  }
  last_t_ns_ = p.t_ns;
  return true;
}

// The writer stopped, died or restarted. It may have published its last poses just before:
// take them, then close and wait for the next segment. Returns how many were delivered.
size_t PoseListener::leaveStale(const Callback& cb) {
  size_t n = 0;
  trocar_pose p;
  while (shmIntact() && trocar_pose_read_seq(&reader_, next_seq_, &p) == TROCAR_POSE_READ_OK) {
    ++next_seq_;
    if (!takeShm(p)) continue;
    ReceivedPose& r = scratch_;
    fromShm(p, &r);
    ++n;
    deliver(r, cb);
  }
  if (!shm_open_) return n;  // truncated: closed by shmIntact
  const char* what = !trocar_pose_writer_alive(&reader_)          ? " stopped"
                     : !trocar_pose_shm_writer_locked(reader_.fd) ? " died"
                                                                  : " restarted";
  closeShm();
  setState(State::kWaiting, "writer of " + options_.address + what + "; reopening");
  return n;
}

size_t PoseListener::pollShm(int64_t timeout_ns, const Callback& cb) {
  const int64_t deadline = nowNs() + timeout_ns;
  size_t n = 0;
  trocar_pose p;
  for (;;) {
    const int64_t now = nowNs();
    if (state_ == State::kClosed) {
      sleepNs(std::min<int64_t>(timeout_ns, 10 * kMs));  // callers looping on us must not spin
      return n;
    }
    if (!shm_open_) {
      if (openShm(shm_opened_once_)) continue;
      if (now >= deadline) return n;
      sleepNs(std::min<int64_t>(10 * kMs, deadline - now));
      continue;
    }
    if (!shmIntact()) return n;
    const int rc = trocar_pose_read_seq(&reader_, next_seq_, &p);
    if (rc == TROCAR_POSE_INVALID || (rc == TROCAR_POSE_READ_OK && !takeShm(p))) {
      stats_.invalid += rc == TROCAR_POSE_INVALID;
      ++next_seq_;
      continue;
    }
    if (rc == TROCAR_POSE_READ_OK) {
      ReceivedPose& r = scratch_;
      fromShm(p, &r);
      ++next_seq_;
      ++n;
      last_progress_ns_ = r.t_recv_ns;
      deliver(r, cb);
      continue;  // drain everything that is ready before returning
    }
    if (rc == TROCAR_POSE_OVERRUN) {
      // Lapped: skip to the oldest slot that is (probably) still intact, one spare for the
      // writer's next pose, and count what was skipped.
      const uint64_t latest = trocar_pose_latest_seq(&reader_);
      const uint64_t oldest = latest >= reader_.slot_count ? latest - reader_.slot_count + 2 : 1;
      const uint64_t to = std::max(next_seq_ + 1, oldest);
      stats_.missed += to - next_seq_;
      ++stats_.overruns;
      next_seq_ = to;
      continue;
    }
    // NOT_YET.
    if (n > 0) return n;
    if (now - last_progress_ns_ >= options_.stale_check_ns &&
        now - last_stale_check_ns_ >= options_.stale_check_ns) {
      last_stale_check_ns_ = now;
      if (trocar_pose_reader_stale(&reader_)) {
        n += leaveStale(cb);
        if (state_ == State::kClosed) return n;  // truncated
        continue;
      }
    }
    if (now >= deadline) return n;
    sleepNs(std::min<int64_t>(kMs, deadline - now));
  }
}

// ---------------------------------------------------------------- OpenIGTLink

void PoseListener::countStampGap(int64_t t_ns) {
  const int64_t prev = last_stamp_ns_;
  last_stamp_ns_ = t_ns;
  if (prev == 0 || t_ns <= prev) return;  // first, duplicate or reordered: no interval
  const int64_t iv = t_ns - prev;
  const size_t filled = std::min(n_intervals_, intervals_.size());
  if (filled >= 5) {
    std::array<int64_t, 31> sorted;
    std::copy_n(intervals_.begin(), filled, sorted.begin());
    std::nth_element(sorted.begin(), sorted.begin() + filled / 2, sorted.begin() + filled);
    const double period = double(sorted[filled / 2]);
    if (double(iv) > 1.5 * period) {
      stats_.missed += uint64_t(std::llround(double(iv) / period)) - 1;
      return;  // a gap is not a period: keep it out of the estimate
    }
  }
  intervals_[n_intervals_++ % intervals_.size()] = iv;
}

void PoseListener::handleIgtlMessage(const uint8_t* data, size_t size, const Callback& cb) {
  const std::span<const uint8_t> msg(data, size);
  IgtlHeader h;
  if (decodeIgtlHeader(msg, &h) != IgtlDecodeError::kOk) {
    ++stats_.decode_errors;
    return;
  }
  if (std::strcmp(h.type, "TRANSFORM") != 0) {
    // Still check it is one well-formed message (a datagram must be exactly one).
    if (size == kIgtlHeaderSize + h.body_size &&
        h.crc == crc64Ecma182(msg.subspan(kIgtlHeaderSize)))
      ++stats_.other_messages;
    else
      ++stats_.decode_errors;
    return;
  }
  IgtlTransform t;
  if (decodeIgtlTransform(msg, &t) != IgtlDecodeError::kOk) {
    ++stats_.decode_errors;
    return;
  }
  ReceivedPose& r = scratch_;
  r.seq = ++arrivals_;
  r.t_recv_ns = nowNs();
  r.t_ns = t.header.timestamp ? clock_.fromIgtl(t.header.timestamp) : 0;
  if (r.t_ns == 0)
    ++stats_.no_timestamp;
  else
    countStampGap(r.t_ns);
  r.T_w_c = t.T_a_b;
  r.device.assign(t.header.device_name);
  deliver(r, cb);
}

size_t PoseListener::pollUdp(int64_t timeout_ns, const Callback& cb) {
  const uint64_t before = stats_.received;
  pollfd p{fd_, POLLIN, 0};
  if (::poll(&p, 1, pollMs(timeout_ns)) <= 0) return 0;
  for (;;) {
    // MSG_TRUNC: the datagram's real length, so an oversized one is rejected, not cut.
    const ssize_t n = recv(fd_, rx_.data(), rx_.size(), MSG_DONTWAIT | MSG_TRUNC);
    if (n < 0) break;  // EAGAIN: drained
    if (size_t(n) > rx_.size()) {
      ++stats_.decode_errors;
      continue;
    }
    handleIgtlMessage(rx_.data(), size_t(n), cb);
  }
  return size_t(stats_.received - before);
}

size_t PoseListener::pollIgtl(int64_t timeout_ns, const Callback& cb) {
  if (state_ == State::kClosed) {
    sleepNs(std::min<int64_t>(timeout_ns, 10 * kMs));  // callers looping on us must not spin
    return 0;
  }
  const uint64_t before = stats_.received;
  pollfd p{fd_, POLLIN, 0};
  if (::poll(&p, 1, pollMs(timeout_ns)) <= 0) return 0;
  for (;;) {
    const ssize_t n = recv(fd_, rx_.data() + rx_len_, rx_.size() - rx_len_, MSG_DONTWAIT);
    if (n == 0 || (n < 0 && errno != EAGAIN && errno != EWOULDBLOCK && errno != EINTR)) {
      setState(State::kClosed, n == 0 ? std::string("server closed the connection")
                                      : "connection lost: " + errnoText(errno));
      break;
    }
    if (n < 0) break;
    rx_len_ += size_t(n);
    // Frame: header, then body_size bytes; consume whole messages, keep a partial one.
    size_t off = 0;
    while (rx_len_ - off >= kIgtlHeaderSize) {
      IgtlHeader h;
      if (decodeIgtlHeader({rx_.data() + off, kIgtlHeaderSize}, &h) != IgtlDecodeError::kOk ||
          h.body_size > kMaxIgtlBody) {
        ++stats_.decode_errors;
        setState(State::kClosed, "stream out of step (not OpenIGTLink version 1?)");
        rx_len_ = 0;
        return size_t(stats_.received - before);
      }
      const size_t total = kIgtlHeaderSize + size_t(h.body_size);
      if (total > rx_.size()) rx_.resize(total);
      if (rx_len_ - off < total) break;
      handleIgtlMessage(rx_.data() + off, total, cb);
      off += total;
    }
    std::memmove(rx_.data(), rx_.data() + off, rx_len_ - off);
    rx_len_ -= off;
  }
  if (state_ == State::kClosed) {
    ::close(fd_);
    fd_ = -1;
  }
  return size_t(stats_.received - before);
}

}  // namespace trocar
