#pragma once
// The daemon's side of the pose shared memory (layout and reader: core/publish/pose_shm.h,
// protocol and restart semantics: docs/shared-memory.md).
//
// Where: options.name is a path ("/run/trocar/poses", the default: a file in a directory that
// must exist and that only this daemon's user should be able to write, the unit's
// RuntimeDirectory=) or a POSIX shm name ("/trocar-poses", /dev/shm/trocar-poses).
//
// Lifetime: the constructor creates a fresh segment and takes flock(LOCK_EX) on it for its whole
// life (the kernel drops it when the process dies: that, not writer_pid, is how readers and the
// next writer tell a running writer from a dead one). A segment already under the name is
// replaced if it is ours and unlocked (a crashed daemon's), refused if locked ("already
// published by a running trocard (pid N)"), and, if another user's (an impostor), removed when
// we may (root) or refused at once naming its owner. It then sets the mode and group, reserves
// the space with posix_fallocate (a full tmpfs is an error here, not a SIGBUS later), maps
// and marks it ready. publish() is real-time safe: no allocation, lock, system call or
// exception (the clock is read through the vDSO). close() (or the destructor) marks the segment
// writer_alive = 0 and unlinks the name, so new readers get ENOENT until the daemon is back and
// mapped readers keep the last poses and learn that they are stale. systemd's RemoveIPC= would
// remove it at stop anyway; this makes a plain restart behave the same.
#include <Eigen/Core>
#include <cstddef>
#include <cstdint>
#include <string>

#include "core/geometry/se3.h"
#include "core/publish/pose_shm.h"

namespace trocar {

struct PoseShmOptions {
  std::string name = TROCAR_POSE_SHM_DEFAULT_NAME;
  uint32_t slot_count = 256;  ///< power of two: the history readers can catch up on
  uint32_t mode = 0640;       ///< applied with fchmod, so the umask does not narrow it
  std::string group;          ///< owning group (name or number); empty: the daemon's group
};

enum class PoseStatus : uint32_t {
  kInitialising = TROCAR_POSE_INITIALISING,
  kTracking = TROCAR_POSE_TRACKING,
  kDegraded = TROCAR_POSE_DEGRADED,
  kLost = TROCAR_POSE_LOST,
};

class PoseShmWriter {
 public:
  /// Throws std::runtime_error naming the segment and the errno text if it cannot be created.
  explicit PoseShmWriter(const PoseShmOptions& options = {});
  ~PoseShmWriter();
  PoseShmWriter(const PoseShmWriter&) = delete;
  PoseShmWriter& operator=(const PoseShmWriter&) = delete;

  /// Publishes `pose` (its seq and t_pub_ns are filled in here); returns its sequence number.
  uint64_t publish(const trocar_pose& pose) noexcept;
  uint64_t publish(int64_t t_ns, const SE3d& T_w_c, PoseStatus status, double quality,
                   const Eigen::Vector3d& p_w_trocar, bool trocar_trusted) noexcept;

  /// writer_alive = 0, unmap, unlink the name. Idempotent; publish() must not be called after.
  void close() noexcept;

  const std::string& name() const { return options_.name; }
  uint64_t published() const { return seq_; }
  uint64_t generation() const;

 private:
  PoseShmOptions options_;
  int fd_ = -1;
  unsigned char* base_ = nullptr;
  size_t size_ = 0;
  trocar_pose_shm_header* header_ = nullptr;
  uint64_t seq_ = 0;
  uint64_t mask_ = 0;
};

}  // namespace trocar
