#include "core/publish/pose_shm_writer.h"

#include <fcntl.h>
#include <grp.h>
#include <signal.h>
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

// A segment left under our name: refuse to replace it while its writer runs, else unlink it
// (a crashed daemon's) so that we start on a fresh one and its readers see it is stale.
void remove_stale(const std::string& name) {
  const int fd = shm_open(name.c_str(), O_RDONLY, 0);
  if (fd < 0) return;
  struct stat st;
  pid_t running = 0;
  if (fstat(fd, &st) == 0 && static_cast<size_t>(st.st_size) >= sizeof(trocar_pose_shm_header)) {
    void* p = mmap(nullptr, sizeof(trocar_pose_shm_header), PROT_READ, MAP_SHARED, fd, 0);
    if (p != MAP_FAILED) {
      const auto* h = static_cast<const trocar_pose_shm_header*>(p);
      const pid_t pid = static_cast<pid_t>(h->writer_pid);
      if (h->magic == TROCAR_POSE_SHM_MAGIC &&
          __atomic_load_n(&h->writer_alive, __ATOMIC_ACQUIRE) && pid > 0 && pid != getpid() &&
          (kill(pid, 0) == 0 || errno == EPERM))
        running = pid;
      munmap(p, sizeof(trocar_pose_shm_header));
    }
  }
  ::close(fd);
  if (running)
    throw std::runtime_error("pose shm " + name + ": already published by running process " +
                             std::to_string(running));
  if (shm_unlink(name.c_str()) != 0 && errno != ENOENT) fail(name, "shm_unlink (stale)", errno);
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
  remove_stale(name);

  fd_ = shm_open(name.c_str(), O_RDWR | O_CREAT | O_EXCL, options_.mode & 0777);
  if (fd_ < 0) fail(name, "shm_open", errno);
  // From here on failures also remove what was created.
  auto undo = [&](const char* what) {
    const int err = errno;
    close();
    fail(name, what, err);
  };
  if (fchmod(fd_, options_.mode & 0777) != 0) undo("fchmod");
  if (gid != static_cast<gid_t>(-1) && fchown(fd_, static_cast<uid_t>(-1), gid) != 0)
    undo(("fchown to group " + options_.group).c_str());
  const size_t header_size = sizeof(trocar_pose_shm_header);
  const size_t slot_size = sizeof(trocar_pose_slot);
  size_ = header_size + static_cast<size_t>(n) * slot_size;
  if (ftruncate(fd_, static_cast<off_t>(size_)) != 0) undo("ftruncate");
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
    ::close(fd_);
    fd_ = -1;
    shm_unlink(options_.name.c_str());  // only a segment we created: fd_ >= 0
  }
}

}  // namespace trocar
