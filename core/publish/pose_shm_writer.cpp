#include "core/publish/pose_shm_writer.h"

#include <fcntl.h>
#include <grp.h>
#include <pwd.h>
#include <sys/file.h>
#include <sys/mman.h>
#include <sys/stat.h>
#include <time.h>
#include <unistd.h>

#include <atomic>
#include <cerrno>
#include <cstdlib>
#include <cstring>
#include <stdexcept>
#include <vector>

namespace trocar {
namespace {

[[noreturn]] void fail(const std::string& name, const std::string& what, int err) {
  throw std::runtime_error("pose shm " + name + ": " + what + ": " + std::strerror(err));
}

int64_t now_ns(clockid_t clock) {
  timespec ts;
  clock_gettime(clock, &ts);
  return static_cast<int64_t>(ts.tv_sec) * 1'000'000'000 + ts.tv_nsec;
}

gid_t resolve_group(const std::string& name, const std::string& grp) {
  char* end = nullptr;
  const unsigned long n = std::strtoul(grp.c_str(), &end, 10);
  if (!grp.empty() && *end == '\0') return static_cast<gid_t>(n);
  std::vector<char> buf(16384);
  struct group g;
  struct group* found = nullptr;
  const int rc = getgrnam_r(grp.c_str(), &g, buf.data(), buf.size(), &found);
  if (rc != 0) fail(name, "looking up group '" + grp + "'", rc);
  if (!found) throw std::runtime_error("pose shm " + name + ": no group named '" + grp + "'");
  return g.gr_gid;
}

std::string uidText(uid_t uid) {
  std::vector<char> buf(4096);
  struct passwd pw;
  struct passwd* found = nullptr;
  std::string s = "uid " + std::to_string(uid);
  if (getpwuid_r(uid, &pw, buf.data(), buf.size(), &found) == 0 && found)
    s += std::string(" (") + found->pw_name + ")";
  return s;
}

// The file behind the name, and its directory: /dev/shm for a POSIX name.
std::string filePath(const std::string& name) {
  return trocar_pose_shm_is_path(name.c_str()) ? name : "/dev/shm" + name;
}

std::string directoryOf(const std::string& name) {
  const std::string path = filePath(name);
  return path.substr(0, path.rfind('/'));
}

int unlinkFile(const std::string& name) {
  return trocar_pose_shm_is_path(name.c_str()) ? unlink(name.c_str()) : shm_unlink(name.c_str());
}

// Another user's file under our name: not a segment of ours, whatever it holds (its lock and
// pid prove nothing). Removed if we may (root), else a clear error at once, not a retry loop.
void removeForeign(const std::string& name, const struct stat& st) {
  if (unlinkFile(name) == 0 || errno == ENOENT) return;
  const int err = errno;
  throw std::runtime_error(
      "pose shm " + name + ": " + filePath(name) + " belongs to " + uidText(st.st_uid) +
      ", not to this daemon's " + uidText(geteuid()) +
      ": not a trocard segment (an impostor?), and it cannot be removed (unlink: " +
      std::strerror(err) +
      "); remove it as root, and publish in a directory only trocard can write, such as the "
      "unit's /run/trocar (docs/shared-memory.md)");
}

pid_t writerPid(int fd, const struct stat& st) {
  if (static_cast<size_t>(st.st_size) < sizeof(trocar_pose_shm_header)) return 0;
  void* p = mmap(nullptr, sizeof(trocar_pose_shm_header), PROT_READ, MAP_SHARED, fd, 0);
  if (p == MAP_FAILED) return 0;
  const pid_t pid = static_cast<pid_t>(static_cast<const trocar_pose_shm_header*>(p)->writer_pid);
  munmap(p, sizeof(trocar_pose_shm_header));
  return pid;
}

// A segment of ours left under the name. Its writer holds flock(LOCK_EX) for its lifetime and
// the kernel drops it when that process dies, so a lock we can take means a dead writer, even
// if its pid now belongs to another process: unlink it. Readers probe with a brief LOCK_SH, so
// a held lock is retried for 100 ms before it counts as a running writer.
void removeStale(const std::string& name) {
  const int fd = trocar_pose_shm_open_file(name.c_str(), O_RDONLY, 0);
  if (fd < 0) {
    if (errno == ENOENT) return;
    const int err = errno;  // e.g. another user's with mode 0: remove it if we may
    if (unlinkFile(name) == 0 || errno == ENOENT) return;
    fail(name,
         "a segment in the way cannot be opened (" + std::string(std::strerror(err)) +
             ") nor removed (unlink)",
         errno);
  }
  struct stat st;
  if (fstat(fd, &st) != 0) {
    const int err = errno;
    ::close(fd);
    fail(name, "fstat (existing segment)", err);
  }
  if (st.st_uid != geteuid()) {
    ::close(fd);
    removeForeign(name, st);
    return;
  }
  bool locked = true;
  for (int k = 0; k < 50 && locked; ++k) {
    locked = flock(fd, LOCK_EX | LOCK_NB) != 0;
    if (locked) usleep(2000);
  }
  const pid_t pid = locked ? writerPid(fd, st) : 0;
  ::close(fd);  // drops our lock, if we took it
  if (locked)
    throw std::runtime_error("pose shm " + name + ": already published by a running trocard (pid " +
                             std::to_string(pid) + ")");
  if (unlinkFile(name) != 0 && errno != ENOENT) fail(name, "unlink (stale)", errno);
}

// A path name's directory must exist: systemd makes /run/trocar for the unit (RuntimeDirectory=);
// trocard does not make one itself (an impostor could have made it first on a host without the
// unit, and only the unit's directory is one nobody else can write).
void checkDirectory(const std::string& name) {
  if (!trocar_pose_shm_is_path(name.c_str())) return;
  const std::string dir = directoryOf(name);
  struct stat st;
  if (stat(dir.c_str(), &st) == 0 && S_ISDIR(st.st_mode)) return;
  throw std::runtime_error(
      "pose shm " + name + ": no directory " + dir +
      " (systemd makes /run/trocar for trocard.service, RuntimeDirectory=trocar; running by "
      "hand, set publish.shm.name to a POSIX name such as /trocar-poses, docs/shared-memory.md)");
}

}  // namespace

PoseShmWriter::PoseShmWriter(const PoseShmOptions& options) : options_(options) {
  const std::string& name = options_.name;
  const uint32_t n = options_.slot_count;
  if (n == 0 || (n & (n - 1)) != 0)
    throw std::runtime_error("pose shm " + name + ": slot_count must be a power of two, got " +
                             std::to_string(n));
  const gid_t gid =
      options_.group.empty() ? static_cast<gid_t>(-1) : resolve_group(name, options_.group);
  if (!trocar_pose_shm_name_valid(name.c_str()))
    throw std::runtime_error("pose shm " + name +
                             ": not a segment name (/NAME, or an absolute path such as " +
                             TROCAR_POSE_SHM_DEFAULT_NAME + ")");
  checkDirectory(name);
  removeStale(name);

  fd_ = trocar_pose_shm_open_file(name.c_str(), O_RDWR | O_CREAT | O_EXCL, options_.mode & 0777);
  if (fd_ < 0) fail(name, "creating " + filePath(name), errno);
  // From here on failures also remove what was created.
  auto undo = [&](const char* what) {
    const int err = errno;
    close();
    fail(name, what, err);
  };
  // The lifetime lock that tells readers and the next writer that we run (taken once, here).
  if (flock(fd_, LOCK_EX | LOCK_NB) != 0) undo("flock");
  if (fchmod(fd_, options_.mode & 0777) != 0) undo("fchmod");
  if (gid != static_cast<gid_t>(-1) && fchown(fd_, static_cast<uid_t>(-1), gid) != 0)
    undo(("fchown to group " + options_.group).c_str());
  const size_t header_size = sizeof(trocar_pose_shm_header);
  const size_t slot_size = sizeof(trocar_pose_slot);
  size_ = header_size + static_cast<size_t>(n) * slot_size;
  if (ftruncate(fd_, static_cast<off_t>(size_)) != 0) undo("ftruncate");
  // Reserve every page now: on a full /dev/shm the first touch would raise SIGBUS instead.
  if (const int err = posix_fallocate(fd_, 0, static_cast<off_t>(size_)); err != 0) {
    close();
    throw std::runtime_error("pose shm " + name + ": " + directoryOf(name) + ": no room for " +
                             std::to_string(size_) +
                             " bytes (posix_fallocate: " + std::strerror(err) + ")");
  }
  void* p = mmap(nullptr, size_, PROT_READ | PROT_WRITE, MAP_SHARED, fd_, 0);
  if (p == MAP_FAILED) undo("mmap");
  base_ = static_cast<unsigned char*>(p);
  std::memset(base_, 0, size_);  // touch every page now, not in publish()

  header_ = reinterpret_cast<trocar_pose_shm_header*>(base_);
  header_->layout_version = TROCAR_POSE_SHM_VERSION;
  header_->header_size = static_cast<uint32_t>(header_size);
  header_->slot_count = n;
  header_->slot_size = static_cast<uint32_t>(slot_size);
  header_->total_size = size_;
  header_->generation = static_cast<uint64_t>(now_ns(CLOCK_REALTIME));
  header_->writer_pid = getpid();
  header_->t_start_ns = now_ns(CLOCK_MONOTONIC);
  __atomic_store_n(&header_->writer_alive, 1, __ATOMIC_RELAXED);
  __atomic_store_n(&header_->magic, TROCAR_POSE_SHM_MAGIC, __ATOMIC_RELEASE);  // ready
  mask_ = n - 1;
}

PoseShmWriter::~PoseShmWriter() { close(); }

uint64_t PoseShmWriter::generation() const { return header_ ? header_->generation : 0; }

uint64_t PoseShmWriter::publish(const trocar_pose& pose) noexcept {
  const uint64_t n = ++seq_;
  trocar_pose p = pose;
  p.seq = n;
  p.t_pub_ns = now_ns(CLOCK_MONOTONIC);
  uint64_t words[TROCAR_POSE_WORDS];
  std::memcpy(words, &p, sizeof(p));

  auto* slot = reinterpret_cast<trocar_pose_slot*>(base_ + header_->header_size +
                                                   (n & mask_) * header_->slot_size);
  // Boehm's writer: odd, release fence, relaxed payload, even with release. (ThreadSanitizer
  // does not model fences: under it, release stores of the payload, which are stronger.)
  __atomic_store_n(&slot->seqlock, 2 * n - 1, __ATOMIC_RELAXED);
#ifdef TROCAR_SHM_TSAN_
  constexpr int kPayloadStore = __ATOMIC_RELEASE;
#else
  constexpr int kPayloadStore = __ATOMIC_RELAXED;
  __atomic_thread_fence(__ATOMIC_RELEASE);
#endif
  for (size_t k = 0; k < TROCAR_POSE_WORDS; ++k)
    __atomic_store_n(&slot->payload[k], words[k], kPayloadStore);
  __atomic_store_n(&slot->seqlock, 2 * n, __ATOMIC_RELEASE);
  __atomic_store_n(&header_->latest_seq, n, __ATOMIC_RELEASE);
  return n;
}

uint64_t PoseShmWriter::publish(int64_t t_ns, const SE3d& T_w_c, PoseStatus status, double quality,
                                const Eigen::Vector3d& p_w_trocar, bool trocar_trusted) noexcept {
  trocar_pose p{};
  p.t_ns = t_ns;
  const Eigen::Quaterniond& q = T_w_c.so3().quaternion();
  p.q_w_c[0] = q.x();
  p.q_w_c[1] = q.y();
  p.q_w_c[2] = q.z();
  p.q_w_c[3] = q.w();
  for (int i = 0; i < 3; ++i) {
    p.t_w_c[i] = T_w_c.translation()[i];
    p.p_w_trocar[i] = p_w_trocar[i];
  }
  p.quality = quality;
  p.status = static_cast<uint32_t>(status);
  p.trocar_trusted = trocar_trusted ? 1 : 0;
  return publish(p);
}

void PoseShmWriter::close() noexcept {
  if (header_) __atomic_store_n(&header_->writer_alive, 0, __ATOMIC_RELEASE);
  if (base_) munmap(base_, size_);
  base_ = nullptr;
  header_ = nullptr;
  if (fd_ >= 0) {
    // Unlink while we hold the lock: once it is free a new writer may already own the name.
    unlinkFile(options_.name);  // only a segment we created: fd_ >= 0
    ::close(fd_);
    fd_ = -1;
  }
}

}  // namespace trocar
