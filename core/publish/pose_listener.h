#pragma once
// Receives the daemon's poses the way a client would and keeps statistics; no printing.
// Used by `trocar listen`, the tests and benchmarks. Synchronous: the caller loops on poll().
//
// Sources (docs/shared-memory.md, docs/openigtlink.md):
//   kShm  - the pose ring, every sequence number in order (read_seq on the next expected one).
//           Between polls of an empty ring it sleeps 1 ms (CLOCK_MONOTONIC), far below one
//           60 Hz period and well within the ring's history (256 slots = 4 s by default), so no
//           pose is lost and no core is loaded. Overruns are detected and counted as missed.
//           A missing segment is waited for (state kWaiting); a stale one (writer stopped or
//           restarted) is reopened, continuing from the oldest pose the new ring still holds.
//           Trust (docs/shared-memory.md): a segment of another owner than `owner`, or that
//           others may write, is refused (InputError); poses that fail trocar_pose_valid or go
//           back in time are counted as `invalid`, never delivered; a segment truncated under
//           us ends the stream (kClosed) before a read could raise SIGBUS.
//   kUdp  - OpenIGTLink datagrams on a bound [ADDR:]PORT (ADDR multicast: the group is joined).
//   kIgtl - an OpenIGTLink TCP client of HOST:PORT; the stream is framed by the header.
// OpenIGTLink has no sequence number and no status: poses are numbered by arrival, and missed
// ones are estimated from gaps between timestamps (an interval > 1.5 x the recent median one).
// That also counts poses the daemon chose not to send (initialising, lost).
//
// Latency = receive time - pose time, both CLOCK_MONOTONIC of this host. OpenIGTLink stamps
// (32.32 Unix time) are mapped back with an IgtlClock sampled at construction, so on the same
// host the result is exact; across hosts it is only as good as the clocks' agreement.
//
// Errors: bad addresses, refused connections, unreadable segments throw InputError (one line).
#include <array>
#include <cstdint>
#include <functional>
#include <string>
#include <vector>

#include "core/geometry/se3.h"
#include "core/publish/igtl_clock.h"
#include "core/publish/latency_stats.h"
#include "core/publish/pose_shm.h"

namespace trocar {

struct PoseListenerOptions {
  enum class Source { kShm, kUdp, kIgtl };
  Source source = Source::kShm;
  /// kShm: segment name (the service's /run/trocar/poses, or POSIX shm "/trocar-poses"; a
  /// missing leading '/' is added);
  /// kUdp: "[ADDR:]PORT" (PORT 0: ephemeral, see port()); kIgtl: "HOST:PORT".
  std::string address = TROCAR_POSE_SHM_DEFAULT_NAME;
  int connect_timeout_ms = 2000;         ///< kIgtl
  int64_t stale_check_ns = 100'000'000;  ///< kShm: check for a restart after this long idle
  /// kShm: the user (name or uid) the segment must belong to; the default, the service user,
  /// means this process's own uid on a host without that user.
  std::string owner = TROCAR_POSE_SHM_SERVICE_USER;
  size_t reserve_samples = 1 << 16;  ///< latency samples preallocated (18 min at 60 Hz)
};

/// One received pose. Times on this host's CLOCK_MONOTONIC.
struct ReceivedPose {
  uint64_t seq = 0;         ///< kShm: the writer's; OpenIGTLink: 1, 2, ... in arrival order
  int64_t t_ns = 0;         ///< the pose's time (OpenIGTLink: from its stamp; 0 if none)
  int64_t t_recv_ns = 0;    ///< when it was read
  int64_t t_pub_ns = 0;     ///< kShm: when the writer published it; else 0
  SE3d T_w_c;               ///< metres (OpenIGTLink's mm converted back)
  bool has_status = false;  ///< only the shm carries status, quality and the trocar point
  uint32_t status = 0;      ///< TROCAR_POSE_*
  double quality = 0;
  Eigen::Vector3d p_w_trocar = Eigen::Vector3d::Zero();
  std::string device;  ///< OpenIGTLink device name
  double latencyMs() const { return double(t_recv_ns - t_ns) * 1e-6; }
};

struct PoseListenerStats {
  uint64_t received = 0;
  uint64_t missed = 0;          ///< kShm: skipped sequence numbers; OpenIGTLink: from stamp gaps
  uint64_t overruns = 0;        ///< kShm: times the writer lapped us (their poses are in `missed`)
  uint64_t reopens = 0;         ///< kShm: segments reopened after a writer restart
  uint64_t invalid = 0;         ///< kShm: poses refused (trocar_pose_valid, time going back)
  uint64_t decode_errors = 0;   ///< OpenIGTLink: malformed messages (bad CRC, size, ...)
  uint64_t other_messages = 0;  ///< OpenIGTLink: well-formed, not TRANSFORM (e.g. POSITION)
  uint64_t no_timestamp = 0;    ///< OpenIGTLink: TRANSFORMs with stamp 0 (no latency sample)
  std::array<uint64_t, 4> status{};  ///< kShm: count per TROCAR_POSE_* status
  uint64_t status_unknown = 0;       ///< kShm: a status beyond TROCAR_POSE_LOST
  int64_t first_recv_ns = 0, last_recv_ns = 0;
  LatencyStats latency_ms;          ///< receive time - pose time, one sample per pose
  LatencyStats publish_latency_ms;  ///< kShm: t_pub_ns - t_ns (the daemon's own latency)

  /// Poses per second between the first and the last receive (0 with fewer than two).
  double rateHz() const;
};

class PoseListener {
 public:
  enum class State { kWaiting, kReceiving, kClosed };
  using Callback = std::function<void(const ReceivedPose&)>;

  /// Opens the source: binds (kUdp), connects (kIgtl), or opens the segment (kShm; a missing
  /// one is not an error, state() is kWaiting). Throws InputError naming the address.
  explicit PoseListener(const PoseListenerOptions& options);
  ~PoseListener();
  PoseListener(const PoseListener&) = delete;
  PoseListener& operator=(const PoseListener&) = delete;

  /// Waits up to `timeout_ns` for poses, hands each to `on_pose` (may be empty) in order and
  /// returns how many arrived; returns as soon as some arrived and none is pending.
  size_t poll(int64_t timeout_ns, const Callback& on_pose = {});

  State state() const { return state_; }
  /// Why the state is what it is ("waiting for /trocar-poses: No such file or directory",
  /// "server closed the connection"); empty while receiving.
  const std::string& stateMessage() const { return state_message_; }
  const PoseListenerStats& stats() const { return stats_; }
  const PoseListenerOptions& options() const { return options_; }
  /// kUdp: the bound port; kIgtl: the server's port; 0 for kShm.
  uint16_t port() const { return port_; }

  static int64_t nowNs();

 private:
  size_t pollShm(int64_t timeout_ns, const Callback& cb);
  size_t pollUdp(int64_t timeout_ns, const Callback& cb);
  size_t pollIgtl(int64_t timeout_ns, const Callback& cb);
  bool openShm(bool reopen);
  bool shmIntact();
  bool takeShm(const trocar_pose& p);
  size_t leaveStale(const Callback& cb);
  void closeShm();
  void handleIgtlMessage(const uint8_t* data, size_t size, const Callback& cb);
  void deliver(ReceivedPose& p, const Callback& cb);
  void countStampGap(int64_t t_ns);
  void setState(State s, std::string message);
  // The constructor's three ways of opening a source (addresses in network byte order).
  void startShm();
  void bindUdp(const std::string& what, uint32_t addr_be, uint16_t port);
  void connectTcp(const std::string& what, uint32_t addr_be, uint16_t port);
  /// Closes the socket and throws InputError naming the address.
  [[noreturn]] void failSocket(const std::string& what, const std::string& msg, int err);

  PoseListenerOptions options_;
  State state_ = State::kWaiting;
  std::string state_message_;
  PoseListenerStats stats_;
  uint16_t port_ = 0;

  // kShm
  trocar_pose_reader reader_{};
  bool shm_open_ = false;
  bool shm_opened_once_ = false;
  uid_t owner_uid_ = 0;
  uint64_t next_seq_ = 1;
  int64_t last_t_ns_ = 0;  ///< the newest delivered pose's time: poses must not go back
  int64_t last_progress_ns_ = 0;
  int64_t last_stale_check_ns_ = 0;

  // OpenIGTLink
  int fd_ = -1;
  IgtlClock clock_;
  uint64_t arrivals_ = 0;
  std::vector<uint8_t> rx_;  ///< kIgtl: bytes received, not yet framed; kUdp: one datagram
  size_t rx_len_ = 0;
  int64_t last_stamp_ns_ = 0;
  std::array<int64_t, 31> intervals_{};  ///< recent stamp intervals, a ring
  size_t n_intervals_ = 0;
  ReceivedPose scratch_;  ///< reused so the device string does not reallocate per pose
};

}  // namespace trocar
