#pragma once
// Sends each OpenIGTLink message as one UDP datagram to every configured IPv4 destination,
// unicast or multicast (224.0.0.0/4, detected from the address).
//
// One connected, non-blocking socket per destination: the kernel then reports ICMP errors
// (ECONNREFUSED: nobody listens) on that destination's socket, so each error is counted where
// it belongs. Connecting binds an ephemeral source port and nothing else; we never receive.
//
// Threading: construction may allocate and throws std::runtime_error naming the destination.
// publish() is for one thread (the odometry thread): it makes one send(MSG_DONTWAIT |
// MSG_NOSIGNAL) per destination and does not allocate, block, lock or throw. A failed send
// (EAGAIN, ENOBUFS, ECONNREFUSED, ENETUNREACH, ...) is counted and the message is dropped for
// that destination: UDP poses are best-effort and the next pose supersedes it.
// The counters are atomics: any thread may read them.
#include <atomic>
#include <cstddef>
#include <cstdint>
#include <memory>
#include <span>
#include <string>
#include <vector>

namespace trocar {

struct UdpPublisherOptions {
  /// "host:port"; host an IPv4 address or a name resolved once at construction.
  std::vector<std::string> destinations;
  int multicast_ttl = 1;            ///< IP_MULTICAST_TTL; 1 = this subnet only
  bool multicast_loopback = true;   ///< IP_MULTICAST_LOOP: also deliver to listeners on this host
  std::string multicast_interface;  ///< IPv4 address of the sending interface; empty = routing
};

class UdpPublisher {
 public:
  struct Counters {
    uint64_t sent = 0;    ///< datagrams the kernel accepted
    uint64_t errors = 0;  ///< datagrams dropped on an error
    int last_errno = 0;   ///< errno of the latest error, 0 if none
  };

  explicit UdpPublisher(const UdpPublisherOptions& options);
  ~UdpPublisher();
  UdpPublisher(const UdpPublisher&) = delete;
  UdpPublisher& operator=(const UdpPublisher&) = delete;

  /// One datagram per destination. Returns how many destinations accepted it.
  size_t publish(std::span<const uint8_t> message) noexcept;

  size_t destinationCount() const { return n_; }
  /// "host:port" as configured, and the resolved "a.b.c.d:port".
  const std::string& destinationName(size_t i) const { return dests_[i].name; }
  const std::string& destinationAddress(size_t i) const { return dests_[i].address; }
  Counters counters(size_t i) const;

 private:
  struct Destination {
    std::string name;
    std::string address;
    int fd = -1;
    std::atomic<uint64_t> sent{0};
    std::atomic<uint64_t> errors{0};
    std::atomic<int> last_errno{0};
  };
  std::unique_ptr<Destination[]> dests_;
  size_t n_ = 0;
};

}  // namespace trocar
