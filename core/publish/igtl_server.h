#pragma once
// OpenIGTLink TCP server for 3D Slicer (OpenIGTLinkIF, client mode) and PLUS.
//
// Threading (two threads, no lock between them):
//   - publish(message) is called by ONE producer, the odometry thread. It copies the message
//     into a preallocated SPSC ring and writes a non-blocking eventfd to wake the service
//     thread: no allocation, lock, blocking or exception, whatever the clients do. If the
//     ring is full (service thread stalled), the message is dropped and counted.
//   - service(timeout_ms) is called in a loop by ONE low-priority publisher thread. It owns
//     every socket: poll() on the listener, the eventfd and the clients; accepts; moves queued
//     messages into each client's bounded send buffer (preallocated for max_clients); flushes
//     with non-blocking send(MSG_DONTWAIT | MSG_NOSIGNAL).
//   - wake() (any thread) makes a blocked service() return, e.g. to check a stop flag.
// Counters are atomics readable by any thread.
//
// Clients: accepted only from `allowlist` (IPv4 address or CIDR; an empty list admits nobody,
// "0.0.0.0/0" admits everyone) and only while fewer than `max_clients` are connected; a refused
// client is closed at accept and counted. A client whose send buffer cannot take the next
// message (slow or dead) is disconnected and counted, so it can never hold back the others.
// Idle policy (`idle_timeout_ms`, docs/openigtlink.md): a client whose backlog (our buffer, or
// bytes its closed receive window keeps in the kernel) has not cleared for the timeout is
// dropped as stalled; when every slot is taken, a newcomer takes the slot of a client that
// has never sent a byte and acknowledged none of ours for the timeout (a silent squatter).
// Each refusal and drop is logged once, with the peer's address, rate-limited, by the service
// thread. Nothing a client sends changes state: incoming bytes (Slicer's GET_/STT_/STP_
// queries, its own TRANSFORMs) are read and discarded; a client that closes is removed.
#include <poll.h>

#include <atomic>
#include <cstddef>
#include <cstdint>
#include <functional>
#include <memory>
#include <mutex>
#include <span>
#include <string>
#include <vector>

#include "core/publish/spsc_message_ring.h"

namespace trocar {

struct IgtlServerOptions {
  std::string bind_address = "127.0.0.1";  ///< IPv4; "0.0.0.0" for all interfaces
  uint16_t port = 18944;                   ///< 0 = ephemeral (tests); see IgtlServer::port()
  std::vector<std::string> allowlist = {"127.0.0.0/8"};
  int max_clients = 4;
  size_t client_buffer_bytes = 64 * 1024;  ///< per client, beyond the kernel's socket buffer
  int socket_send_buffer_bytes = 0;        ///< SO_SNDBUF per client; 0 = kernel default
  size_t queue_messages = 256;             ///< publish() -> service() ring (rounded to 2^k)
  /// Stalled / silent bound (see above); 0 = never (only a full buffer drops a client).
  int idle_timeout_ms = 10'000;
  /// Where refusal and drop lines go (service thread); empty = spdlog warn.
  std::function<void(const std::string&)> log;
  int log_burst = 10;  ///< lines per 10 s at most; the rest are counted in the next line
};

class IgtlServer {
 public:
  struct Counters {
    uint64_t published = 0;            ///< messages publish() queued
    uint64_t queue_full = 0;           ///< messages publish() dropped: ring full or too long
    uint64_t accepted = 0;             ///< clients admitted
    uint64_t refused_allowlist = 0;    ///< closed at accept: address not allowed
    uint64_t refused_limit = 0;        ///< closed at accept: max_clients reached
    uint64_t dropped_slow = 0;         ///< disconnected: send buffer full
    uint64_t dropped_stalled = 0;      ///< disconnected: backlog not cleared for idle_timeout
    uint64_t dropped_idle = 0;         ///< disconnected: silent, its slot given to a newcomer
    uint64_t disconnected = 0;         ///< closed by the client or a socket error
    uint64_t messages_to_clients = 0;  ///< message copies put into client buffers
    uint64_t bytes_sent = 0;
    int clients = 0;  ///< connected now
  };

  /// Binds and listens. Throws std::runtime_error naming the address on any failure.
  explicit IgtlServer(const IgtlServerOptions& options);
  ~IgtlServer();
  IgtlServer(const IgtlServer&) = delete;
  IgtlServer& operator=(const IgtlServer&) = delete;

  /// Producer thread only. False if dropped (ring full, message empty or > 256 bytes).
  bool publish(std::span<const uint8_t> message) noexcept;

  /// Service thread only. Waits up to `timeout_ms` (0 = don't wait, -1 = forever) for
  /// a message, a connection or client I/O, then handles everything ready.
  void service(int timeout_ms);

  /// Any thread: makes a blocked service() return.
  void wake() noexcept;

  uint16_t port() const { return port_; }
  /// SIGHUP: a new allowlist (std::runtime_error on a bad entry, nothing changed). Connected
  /// clients it no longer admits are closed by the next service(). Any thread.
  void setAllowlist(const std::vector<std::string>& allowlist);
  Counters counters() const;

 private:
  struct Client {
    int fd = -1;
    uint32_t addr = 0;               ///< peer IPv4, host byte order
    std::unique_ptr<uint8_t[]> buf;  ///< client_buffer_bytes, allocated once
    size_t begin = 0;                ///< unsent bytes are buf[begin, end)
    size_t end = 0;
    uint16_t port = 0;             ///< peer port, host byte order (for the log)
    bool heard = false;            ///< it has sent us at least one byte
    uint64_t handed = 0;           ///< bytes given to its socket by send()
    uint64_t acked = 0;            ///< of those, acknowledged by its kernel (last probe)
    int64_t active_ns = 0;         ///< connected, or last seen acknowledging (monotonic)
    int64_t backlog_since_ns = 0;  ///< first check whose backlog did not shrink; 0 = none
    size_t last_backlog = 0;       ///< at the previous check
    uint32_t local_addr = 0;       ///< our end, host byte order (the peer's diag lookup)
    uint16_t local_port = 0;
  };
  struct Cidr {
    uint32_t net = 0;  ///< host byte order
    uint32_t mask = 0;
  };

  void acceptAll();
  void admit(Client& slot, int fd, uint32_t addr_host_order, uint16_t port);
  bool allowed(uint32_t addr_host_order) const;
  void recheckAllowlist();
  int pollTimeout(int timeout_ms) const;
  size_t probe(Client& c, int64_t now);       ///< bytes it has not consumed; updates acked/active
  int64_t peerUnread(const Client& c) const;  ///< a local peer's unread bytes; -1 unknown
  void checkStalled(int64_t now);
  Client* evictSilent(const std::string& newcomer);
  void drop(Client& c, std::atomic<uint64_t>& counter, const std::string& why);
  void note(const std::string& line);  ///< rate-limited log (service thread)
  void emit(const std::string& line) const;
  static std::vector<Cidr> parseAllowlist(const std::vector<std::string>& list);
  bool enqueue(Client& c, std::span<const uint8_t> message);
  bool flush(Client& c);  ///< false if the client must be closed
  void drainIncoming(Client& c);
  void closeClient(Client& c);

  IgtlServerOptions options_;
  std::vector<Cidr> allowlist_;  ///< guarded by allow_mutex_ (never the odometry's lock)
  mutable std::mutex allow_mutex_;
  std::atomic<bool> recheck_{false};
  int listen_fd_ = -1;
  int wake_fd_ = -1;
  int diag_fd_ = -1;  ///< NETLINK_SOCK_DIAG (local peers' receive queues); -1 = unavailable
  uint16_t port_ = 0;
  SpscMessageRing ring_;
  std::vector<Client> clients_;   ///< max_clients slots; fd < 0 = free
  std::vector<pollfd> pollfds_;   ///< reused by service()
  std::vector<int> poll_client_;  ///< pollfds_[k] -> clients_ index (or -1)
  int64_t next_check_ns_ = 0;     ///< next stall check (service thread)
  int64_t log_window_ns_ = 0;     ///< start of the current 10 s log window
  int log_lines_ = 0;             ///< lines logged in it
  uint64_t log_suppressed_ = 0;   ///< lines not logged in it

  std::atomic<uint64_t> published_{0}, queue_full_{0}, accepted_{0}, refused_allowlist_{0},
      refused_limit_{0}, dropped_slow_{0}, dropped_stalled_{0}, dropped_idle_{0}, disconnected_{0},
      messages_to_clients_{0}, bytes_sent_{0};
  std::atomic<int> clients_now_{0};
};

}  // namespace trocar
