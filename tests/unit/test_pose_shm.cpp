// Tests for core/publish/pose_shm{,_writer}.h: the documented layout, reads by sequence with
// overrun detection, separate reader processes mapping the segment read-only while the writer
// publishes at full speed (every pose intact, sequence monotone), permissions enforced on another
// uid, missing segments and bad magic / version / layout reported, and what readers see across a
// writer restart.
#include <grp.h>
#include <gtest/gtest.h>
#include <pwd.h>
#include <sched.h>
#include <signal.h>
#include <sys/file.h>
#include <sys/mman.h>
#include <sys/mount.h>
#include <sys/stat.h>
#include <sys/wait.h>
#include <unistd.h>

#include <cerrno>
#include <cmath>
#include <cstring>
#include <memory>
#include <stdexcept>
#include <string>
#include <utility>
#include <vector>

#include "core/publish/pose_shm.h"
#include "core/publish/pose_shm_writer.h"

namespace trocar {
namespace {

std::string uniqueName(const char* what) {
  static int k = 0;
  return "/trocar-test-" + std::to_string(getpid()) + "-" + what + "-" + std::to_string(k++);
}

// Every field derives from the sequence number, so a torn read (fields of two poses) shows.
trocar_pose poseFor(uint64_t seq) {
  trocar_pose p{};
  const double s = static_cast<double>(seq);
  p.t_ns = static_cast<int64_t>(seq) * 1000 + 7;
  const double norm = std::sqrt(4 * s * s + 3 * s + 0.875);  // |(s, s + .25, s + .5, s + .75)|
  for (int i = 0; i < 4; ++i) p.q_w_c[i] = (s + 0.25 * i) / norm;  // a unit quaternion
  const double m = static_cast<double>(seq % 1000) * 1e-3;         // metres, within the valid range
  for (int i = 0; i < 3; ++i) {
    p.t_w_c[i] = -m - i;
    p.p_w_trocar[i] = 3 * m + i;
  }
  p.quality = static_cast<double>(seq % 1000) / 1000.0;
  p.status = static_cast<uint32_t>(seq % 4);
  p.trocar_trusted = static_cast<uint32_t>(seq & 1);
  return p;
}

bool consistent(const trocar_pose& p) {
  trocar_pose want = poseFor(p.seq);
  want.seq = p.seq;
  want.t_pub_ns = p.t_pub_ns;
  return p.seq != 0 && p.t_pub_ns > 0 && std::memcmp(&want, &p, sizeof(p)) == 0;
}

// Runs `fn` in a child process and returns its exit status (fn's return value).
template <typename Fn>
int inChild(Fn fn) {
  const pid_t pid = fork();
  if (pid == 0) _exit(fn());
  int status = 0;
  waitpid(pid, &status, 0);
  return WIFEXITED(status) ? WEXITSTATUS(status) : 128 + WTERMSIG(status);
}

TEST(PoseShm, WriterCreatesTheDocumentedLayout) {
  PoseShmOptions o;
  o.name = uniqueName("layout");
  o.slot_count = 64;
  const mode_t old_umask = umask(077);  // the mode must not depend on the daemon's umask
  PoseShmWriter w(o);
  umask(old_umask);
  struct stat st;
  ASSERT_EQ(stat(("/dev/shm" + o.name).c_str(), &st), 0);
  EXPECT_EQ(st.st_mode & 0777, 0640u);
  EXPECT_EQ(static_cast<size_t>(st.st_size), 128u + 64u * 128u);

  trocar_pose_reader r;
  ASSERT_EQ(trocar_pose_reader_open(&r, o.name.c_str()), TROCAR_SHM_OK);
  EXPECT_EQ(r.header->magic, TROCAR_POSE_SHM_MAGIC);
  EXPECT_EQ(std::memcmp(&r.header->magic, "TROCPOSE", 8), 0);
  EXPECT_EQ(r.header->layout_version, 1u);
  EXPECT_EQ(r.header->header_size, 128u);
  EXPECT_EQ(r.header->slot_count, 64u);
  EXPECT_EQ(r.header->slot_size, 128u);
  EXPECT_EQ(r.header->total_size, 128u + 64u * 128u);
  EXPECT_EQ(r.header->writer_pid, getpid());
  EXPECT_EQ(r.generation, w.generation());
  EXPECT_TRUE(trocar_pose_writer_alive(&r));
  EXPECT_FALSE(trocar_pose_reader_stale(&r));
  trocar_pose p;
  EXPECT_EQ(trocar_pose_read_latest(&r, &p), 0);  // nothing published yet
  EXPECT_EQ(trocar_pose_read_seq(&r, 1, &p), TROCAR_POSE_NOT_YET);
  trocar_pose_reader_close(&r);
}

TEST(PoseShm, ReadsLatestAndBySequenceWithOverrunDetection) {
  PoseShmOptions o;
  o.name = uniqueName("seq");
  o.slot_count = 8;
  PoseShmWriter w(o);
  trocar_pose_reader r;
  ASSERT_EQ(trocar_pose_reader_open(&r, o.name.c_str()), TROCAR_SHM_OK);
  for (uint64_t s = 1; s <= 20; ++s) EXPECT_EQ(w.publish(poseFor(s)), s);
  trocar_pose p;
  ASSERT_EQ(trocar_pose_read_latest(&r, &p), 1);
  EXPECT_EQ(p.seq, 20u);
  EXPECT_TRUE(consistent(p));
  for (uint64_t s = 13; s <= 20; ++s) {  // the last slot_count poses are still there
    ASSERT_EQ(trocar_pose_read_seq(&r, s, &p), TROCAR_POSE_READ_OK) << s;
    EXPECT_EQ(p.seq, s);
    EXPECT_TRUE(consistent(p));
  }
  EXPECT_EQ(trocar_pose_read_seq(&r, 12, &p), TROCAR_POSE_OVERRUN);
  EXPECT_EQ(trocar_pose_read_seq(&r, 1, &p), TROCAR_POSE_OVERRUN);
  EXPECT_EQ(trocar_pose_read_seq(&r, 21, &p), TROCAR_POSE_NOT_YET);
  EXPECT_EQ(trocar_pose_read_seq(&r, 0, &p), TROCAR_POSE_NOT_YET);
  trocar_pose_reader_close(&r);
}

TEST(PoseShm, TypedPublishAndMatrix) {
  PoseShmOptions o;
  o.name = uniqueName("typed");
  PoseShmWriter w(o);
  const Eigen::Quaterniond q(Eigen::AngleAxisd(0.7, Eigen::Vector3d(1, 2, 3).normalized()));
  const SE3d T_w_c(SO3d(q), Eigen::Vector3d(0.1, -0.2, 0.3));
  w.publish(42, T_w_c, PoseStatus::kDegraded, 0.5, Eigen::Vector3d(1, 2, 3), true);
  trocar_pose_reader r;
  ASSERT_EQ(trocar_pose_reader_open(&r, o.name.c_str()), TROCAR_SHM_OK);
  trocar_pose p;
  ASSERT_EQ(trocar_pose_read_latest(&r, &p), 1);
  EXPECT_EQ(p.t_ns, 42);
  EXPECT_EQ(p.status, static_cast<uint32_t>(TROCAR_POSE_DEGRADED));
  EXPECT_EQ(p.trocar_trusted, 1u);
  EXPECT_EQ(p.p_w_trocar[2], 3.0);
  double m[16];
  trocar_pose_to_matrix(&p, m);
  const Eigen::Matrix3d R = q.toRotationMatrix();
  for (int c = 0; c < 3; ++c) {
    for (int row = 0; row < 3; ++row) EXPECT_NEAR(m[4 * c + row], R(row, c), 1e-12);
    EXPECT_EQ(m[4 * c + 3], 0.0);
    EXPECT_NEAR(m[12 + c], T_w_c.translation()[c], 0);
  }
  trocar_pose_reader_close(&r);
}

// Reader processes map the segment PROT_READ while this process publishes as fast as it can.
// Each checks every pose it reads for consistency and monotone sequence, following the stream
// by sequence number (counting overruns) and by read_latest.
TEST(PoseShmStress, SeparateReaderProcessesNeverSeeTornOrOlderPoses) {
  PoseShmOptions o;
  o.name = uniqueName("stress");
  o.slot_count = 16;  // small: readers are lapped often
  PoseShmWriter w(o);
  constexpr uint64_t kReadsPerReader = 2'000'000;
  constexpr int kReaders = 2;
  int pipes[kReaders][2];
  pid_t pids[kReaders];
  for (int k = 0; k < kReaders; ++k) {
    ASSERT_EQ(pipe(pipes[k]), 0);
    pids[k] = fork();
    ASSERT_GE(pids[k], 0);
    if (pids[k] == 0) {
      // Reader: report {ok reads, torn, older, overruns, open result}.
      uint64_t report[5] = {0, 0, 0, 0, 0};
      trocar_pose_reader r;
      const int rc = trocar_pose_reader_open(&r, o.name.c_str());
      report[4] = static_cast<uint64_t>(-rc);
      if (rc == TROCAR_SHM_OK) {
        uint64_t last_latest = 0, next = 1;
        trocar_pose p;
        while (report[0] < kReadsPerReader) {
          if (trocar_pose_read_latest(&r, &p)) {
            ++report[0];
            report[1] += !consistent(p);
            report[2] += p.seq < last_latest;
            last_latest = p.seq;
          }
          const int s = trocar_pose_read_seq(&r, next, &p);
          if (s == TROCAR_POSE_READ_OK) {
            ++report[0];
            report[1] += !consistent(p) || p.seq != next;
            ++next;
          } else if (s == TROCAR_POSE_OVERRUN) {
            ++report[3];
            next = trocar_pose_latest_seq(&r);  // catch up
          }
        }
        trocar_pose_reader_close(&r);
      }
      if (write(pipes[k][1], report, sizeof(report)) != sizeof(report)) _exit(3);
      _exit(0);
    }
    close(pipes[k][1]);
  }
  // Publish until every reader has finished (they need the writer to make progress).
  int running = kReaders;
  uint64_t s = 0;
  while (running > 0) {
    for (int i = 0; i < 1000; ++i) w.publish(poseFor(++s));
    for (int k = 0; k < kReaders; ++k) {
      if (pids[k] > 0 && waitpid(pids[k], nullptr, WNOHANG) == pids[k]) {
        pids[k] = 0;
        --running;
      }
    }
  }
  for (int k = 0; k < kReaders; ++k) {
    uint64_t report[5] = {};
    ASSERT_EQ(read(pipes[k][0], report, sizeof(report)), static_cast<ssize_t>(sizeof(report)));
    close(pipes[k][0]);
    EXPECT_EQ(report[4], 0u) << "open: " << trocar_pose_shm_strerror(-static_cast<int>(report[4]));
    EXPECT_GE(report[0], kReadsPerReader) << "reader " << k;
    EXPECT_EQ(report[1], 0u) << "torn reads, reader " << k;
    EXPECT_EQ(report[2], 0u) << "older poses after newer, reader " << k;
    RecordProperty("overruns_reader_" + std::to_string(k), std::to_string(report[3]));
  }
  EXPECT_GT(s, 0u);
}

// A slot caught mid-write or already reused is refused even though its payload looks fine: the
// reader really checks the seqlock (so the stress test above could fail).
TEST(PoseShm, ReaderChecksTheSeqlock) {
  PoseShmOptions o;
  o.name = uniqueName("seqlock");
  o.slot_count = 4;
  PoseShmWriter w(o);
  w.publish(poseFor(1));
  w.publish(poseFor(2));
  const int fd = shm_open(o.name.c_str(), O_RDWR, 0);
  ASSERT_GE(fd, 0);
  const size_t size = 128 + 4 * 128;
  auto* base =
      static_cast<unsigned char*>(mmap(nullptr, size, PROT_READ | PROT_WRITE, MAP_SHARED, fd, 0));
  ASSERT_NE(base, MAP_FAILED);
  auto* slot2 = reinterpret_cast<trocar_pose_slot*>(base + 128 + 2 * 128);
  trocar_pose_reader r;
  ASSERT_EQ(trocar_pose_reader_open(&r, o.name.c_str()), TROCAR_SHM_OK);
  trocar_pose p;
  ASSERT_EQ(trocar_pose_read_seq(&r, 2, &p), TROCAR_POSE_READ_OK);
  slot2->seqlock = 2 * 2 - 1;  // "pose 2 being written"
  EXPECT_EQ(trocar_pose_read_seq(&r, 2, &p), TROCAR_POSE_NOT_YET);
  slot2->seqlock = 2 * 6;  // "now holds pose 6"
  EXPECT_EQ(trocar_pose_read_seq(&r, 2, &p), TROCAR_POSE_OVERRUN);
  slot2->seqlock = 2 * 2;
  EXPECT_EQ(trocar_pose_read_seq(&r, 2, &p), TROCAR_POSE_READ_OK);
  trocar_pose_reader_close(&r);
  munmap(base, size);
  close(fd);
}

TEST(PoseShm, MissingSegmentIsACleanError) {
  trocar_pose_reader r;
  const int rc = trocar_pose_reader_open(&r, uniqueName("missing").c_str());
  EXPECT_EQ(rc, -ENOENT);
  EXPECT_STREQ(trocar_pose_shm_strerror(rc), std::strerror(ENOENT));
  EXPECT_EQ(r.fd, -1);
  EXPECT_EQ(r.base, nullptr);
}

TEST(PoseShm, BadMagicVersionAndLayoutAreDetected) {
  PoseShmOptions o;
  o.name = uniqueName("bad");
  o.slot_count = 4;
  PoseShmWriter w(o);
  const int fd = shm_open(o.name.c_str(), O_RDWR, 0);
  ASSERT_GE(fd, 0);
  auto* h = static_cast<trocar_pose_shm_header*>(
      mmap(nullptr, sizeof(trocar_pose_shm_header), PROT_READ | PROT_WRITE, MAP_SHARED, fd, 0));
  ASSERT_NE(h, MAP_FAILED);
  trocar_pose_reader r;
  auto open = [&] { return trocar_pose_reader_open(&r, o.name.c_str()); };

  ASSERT_EQ(open(), TROCAR_SHM_OK);
  trocar_pose_reader_close(&r);
  h->magic ^= 1;
  EXPECT_EQ(open(), TROCAR_SHM_EMAGIC);
  h->magic = 0;
  EXPECT_EQ(open(), TROCAR_SHM_ENOTREADY);
  h->magic = TROCAR_POSE_SHM_MAGIC;
  h->layout_version = 2;
  EXPECT_EQ(open(), TROCAR_SHM_EVERSION);
  h->layout_version = TROCAR_POSE_SHM_VERSION;
  h->slot_count = 3;
  EXPECT_EQ(open(), TROCAR_SHM_ELAYOUT);
  h->slot_count = 8;  // claims more than the segment holds
  EXPECT_EQ(open(), TROCAR_SHM_ELAYOUT);
  h->slot_count = 4;
  h->slot_size = 64;
  EXPECT_EQ(open(), TROCAR_SHM_ELAYOUT);
  h->slot_size = 128;
  EXPECT_EQ(open(), TROCAR_SHM_OK);
  EXPECT_NE(std::string(trocar_pose_shm_strerror(TROCAR_SHM_EVERSION)).find("version"),
            std::string::npos);
  trocar_pose_reader_close(&r);
  munmap(h, sizeof(trocar_pose_shm_header));
  close(fd);
}

// Root ignores file modes, so as root a forked child drops to `nobody` to be a stranger; as
// another user the owner itself is refused by a mode without owner read.
TEST(PoseShm, ModeIsEnforcedOnReaders) {
  const passwd* nobody = getpwnam("nobody");
  const bool root = geteuid() == 0;
  if (root && !nobody) GTEST_SKIP() << "running as root and there is no user 'nobody' to drop to";
  const uid_t writer = geteuid();
  auto readerResult = [&](const std::string& name) {
    return inChild([&] {
      if (root && (setgid(nobody->pw_gid) != 0 || setuid(nobody->pw_uid) != 0)) return 100;
      trocar_pose_reader r;
      const int rc = trocar_pose_reader_open_owned(&r, name.c_str(), writer);
      if (rc == TROCAR_SHM_OK) trocar_pose_reader_close(&r);
      return rc == TROCAR_SHM_OK ? 0 : rc == -EACCES ? 13 : 99;
    });
  };
  PoseShmOptions closed;
  closed.name = uniqueName("closed");
  closed.mode = root ? 0600 : 0200;
  PoseShmWriter wc(closed);
  EXPECT_EQ(readerResult(closed.name), 13) << "a reader without permission opened the segment";

  // Control: the same reader may open a segment whose mode lets it (so the refusal above is
  // the mode, not something else).
  PoseShmOptions open;
  open.name = uniqueName("open");
  open.mode = 0644;
  PoseShmWriter wo(open);
  EXPECT_EQ(readerResult(open.name), 0);
}

TEST(PoseShm, GroupGivesItsMembersAccess) {
  const group* g = getgrnam("nogroup");
  const passwd* nobody = getpwnam("nobody");
  if (geteuid() != 0 || !g || !nobody)
    GTEST_SKIP() << "needs root (to chown to another group) and user nobody / group nogroup";
  PoseShmOptions o;
  o.name = uniqueName("group");
  o.mode = 0640;
  o.group = "nogroup";
  PoseShmWriter w(o);
  struct stat st;
  ASSERT_EQ(stat(("/dev/shm" + o.name).c_str(), &st), 0);
  EXPECT_EQ(st.st_gid, g->gr_gid);
  EXPECT_EQ(st.st_mode & 0777, 0640u);
  const int as_member = inChild([&] {
    if (setgid(g->gr_gid) != 0 || setuid(nobody->pw_uid) != 0) return 100;
    trocar_pose_reader r;
    return trocar_pose_reader_open_owned(&r, o.name.c_str(), 0) == TROCAR_SHM_OK ? 0 : 1;
  });
  EXPECT_EQ(as_member, 0);
  const int as_other = inChild([&] {  // a uid and gid outside the group
    if (setgroups(0, nullptr) != 0 || setgid(12345) != 0 || setuid(nobody->pw_uid) != 0) return 100;
    trocar_pose_reader r;
    return trocar_pose_reader_open_owned(&r, o.name.c_str(), 0) == -EACCES ? 0 : 1;
  });
  EXPECT_EQ(as_other, 0);
}

TEST(PoseShm, CreationErrorsNameTheSegmentAndTheCause) {
  PoseShmOptions o;
  char dir[] = "/tmp/trocar-test-creation-XXXXXX";
  ASSERT_NE(mkdtemp(dir), nullptr);
  o.name = std::string(dir) + "/poses";
  ASSERT_EQ(mkdir(o.name.c_str(), 0700), 0);  // a directory in the way: cannot be replaced
  try {
    PoseShmWriter w(o);
    FAIL() << "created " << o.name;
  } catch (const std::runtime_error& e) {
    const std::string what = e.what();
    EXPECT_NE(what.find(o.name), std::string::npos) << what;
    EXPECT_NE(what.find(std::strerror(EISDIR)), std::string::npos) << what;
  }
  rmdir(o.name.c_str());
  rmdir(dir);
  o.name = uniqueName("group");
  o.group = "no-such-group-trocar";
  EXPECT_THROW(PoseShmWriter{o}, std::runtime_error);
  o.group.clear();
  o.slot_count = 6;
  EXPECT_THROW(PoseShmWriter{o}, std::runtime_error);
}

TEST(PoseShm, SecondWriterWhileTheFirstRunsIsRefused) {
  PoseShmOptions o;
  o.name = uniqueName("twice");
  PoseShmWriter first(o);
  first.publish(poseFor(1));
  // From another process (pid != ours), as a second daemon would.
  const int rc = inChild([&] {
    try {
      PoseShmWriter second(o);
      return 1;
    } catch (const std::runtime_error& e) {
      return std::string(e.what()).find("already published") != std::string::npos ? 0 : 2;
    }
  });
  EXPECT_EQ(rc, 0);
  trocar_pose_reader r;  // the first writer's segment is untouched
  ASSERT_EQ(trocar_pose_reader_open(&r, o.name.c_str()), TROCAR_SHM_OK);
  trocar_pose p;
  EXPECT_EQ(trocar_pose_read_latest(&r, &p), 1);
  EXPECT_EQ(p.seq, 1u);
  trocar_pose_reader_close(&r);
}

TEST(PoseShm, RestartSemantics) {
  PoseShmOptions o;
  o.name = uniqueName("restart");
  auto first = std::make_unique<PoseShmWriter>(o);
  for (uint64_t s = 1; s <= 5; ++s) first->publish(poseFor(s));
  trocar_pose_reader r;
  ASSERT_EQ(trocar_pose_reader_open(&r, o.name.c_str()), TROCAR_SHM_OK);
  const uint64_t gen1 = r.generation;

  first.reset();  // clean stop
  EXPECT_FALSE(trocar_pose_writer_alive(&r));
  EXPECT_TRUE(trocar_pose_reader_stale(&r));
  trocar_pose p;
  ASSERT_EQ(trocar_pose_read_latest(&r, &p), 1);  // the last poses stay readable
  EXPECT_EQ(p.seq, 5u);
  trocar_pose_reader r2;
  EXPECT_EQ(trocar_pose_reader_open(&r2, o.name.c_str()), -ENOENT);  // name unlinked

  PoseShmWriter second(o);
  second.publish(poseFor(1));
  EXPECT_TRUE(trocar_pose_reader_stale(&r));  // the old mapping is not the live segment
  ASSERT_EQ(trocar_pose_reader_open(&r2, o.name.c_str()), TROCAR_SHM_OK);
  EXPECT_FALSE(trocar_pose_reader_stale(&r2));
  EXPECT_NE(r2.generation, gen1);
  ASSERT_EQ(trocar_pose_read_latest(&r2, &p), 1);
  EXPECT_EQ(p.seq, 1u);  // sequence restarts with the writer
  trocar_pose_reader_close(&r2);
  trocar_pose_reader_close(&r);
}

// A crashed writer leaves its segment with writer_alive = 1, but its lock dies with it: a
// mapped reader learns that it is stale with the name unchanged, new readers refuse it, and
// the next writer replaces it.
TEST(PoseShm, SegmentOfACrashedWriterIsReplaced) {
  PoseShmOptions o;
  o.name = uniqueName("crash");
  int go[2], ready[2];
  ASSERT_EQ(pipe(go), 0);
  ASSERT_EQ(pipe(ready), 0);
  const pid_t pid = fork();
  if (pid == 0) {
    PoseShmWriter w(o);
    w.publish(poseFor(1));
    char c = 'x';
    if (write(ready[1], &c, 1) != 1 || read(go[0], &c, 1) != 1) _exit(2);
    _exit(0);  // no destructor: as if killed
  }
  char c;
  ASSERT_EQ(read(ready[0], &c, 1), 1);
  trocar_pose_reader old;
  ASSERT_EQ(trocar_pose_reader_open(&old, o.name.c_str()), TROCAR_SHM_OK);
  EXPECT_FALSE(trocar_pose_reader_stale(&old));
  ASSERT_EQ(write(go[1], "x", 1), 1);
  waitpid(pid, nullptr, 0);
  EXPECT_TRUE(trocar_pose_writer_alive(&old));  // the flag cannot know
  EXPECT_TRUE(trocar_pose_reader_stale(&old));  // the lock does
  trocar_pose_reader again;
  EXPECT_EQ(trocar_pose_reader_open(&again, o.name.c_str()), TROCAR_SHM_ENOWRITER);
  PoseShmWriter w(o);
  EXPECT_TRUE(trocar_pose_reader_stale(&old));
  trocar_pose_reader_close(&old);
  for (int fd : {go[0], go[1], ready[0], ready[1]}) close(fd);
}

// ------------------------------------------------ issue 12: poses a reader can trust

constexpr uid_t kNobody = 65534;

// A valid-looking segment with a `tracking` pose, made by a process of another user (nobody)
// that stays alive holding flock(LOCK_EX) on it, as an impostor would. Killed by the destructor.
struct Impostor {
  pid_t pid = -1;
  explicit Impostor(const std::string& name) {
    int ready[2];
    if (pipe(ready) != 0) return;
    pid = fork();
    if (pid == 0) {
      close(ready[0]);
      if (setgid(kNobody) != 0 || setuid(kNobody) != 0) _exit(100);
      const int fd = trocar_pose_shm_open_file(name.c_str(), O_RDWR | O_CREAT | O_EXCL, 0644);
      const size_t size = 128 + 4 * 128;
      if (fd < 0 || ftruncate(fd, static_cast<off_t>(size)) != 0) _exit(101);
      void* p = mmap(nullptr, size, PROT_READ | PROT_WRITE, MAP_SHARED, fd, 0);
      if (p == MAP_FAILED) _exit(102);
      auto* h = static_cast<trocar_pose_shm_header*>(p);
      *h = trocar_pose_shm_header{
          TROCAR_POSE_SHM_MAGIC, 1, 128, 4, 128, size, 1, getpid(), 1, 1, 1, {}};
      auto* slot = reinterpret_cast<trocar_pose_slot*>(static_cast<char*>(p) + 128 + 128);
      trocar_pose forged{};
      forged.seq = 1;
      forged.t_ns = 1000;
      forged.t_pub_ns = 2000;
      forged.q_w_c[3] = 1;
      forged.quality = 1;
      forged.status = TROCAR_POSE_TRACKING;
      std::memcpy(slot->payload, &forged, sizeof(forged));
      slot->seqlock = 2;
      flock(fd, LOCK_EX | LOCK_NB);  // as a real writer does: a lock proves nothing by itself
      if (write(ready[1], "x", 1) != 1) _exit(103);
      pause();
      _exit(0);
    }
    close(ready[1]);
    char c;
    if (read(ready[0], &c, 1) != 1) pid = -1;
    close(ready[0]);
  }
  ~Impostor() {
    if (pid > 0) {
      kill(pid, SIGKILL);
      waitpid(pid, nullptr, 0);
    }
  }
};

TEST(PoseShmTrust, ReaderRefusesASegmentOfAnotherOwnerNamingIt) {
  if (geteuid() != 0) GTEST_SKIP() << "needs root to be nobody in a child";
  const std::string name = uniqueName("impostor");
  Impostor impostor(name);
  ASSERT_GT(impostor.pid, 0) << "impostor could not create " << name;
  trocar_pose_reader r;
  const int rc = trocar_pose_reader_open(&r, name.c_str());  // expects the writer: us (root)
  EXPECT_EQ(rc, TROCAR_SHM_EOWNER) << "the forged segment was not refused as an impostor's";
  EXPECT_EQ(r.owner, kNobody);  // so that the caller can name it
  EXPECT_EQ(r.expected_owner, 0u);
  EXPECT_EQ(r.base, nullptr);  // never mapped
  EXPECT_NE(std::string(trocar_pose_shm_strerror(rc)).find("impostor"), std::string::npos);
  // Asking for the impostor's uid explicitly opens it: the check is the owner, nothing else.
  ASSERT_EQ(trocar_pose_reader_open_owned(&r, name.c_str(), kNobody), TROCAR_SHM_OK);
  trocar_pose_reader_close(&r);
  shm_unlink(name.c_str());
}

// A writer that may not remove the impostor (trocard as its own user) fails at once naming the
// owner, instead of "already published" (the impostor holds a lock and names a live pid).
TEST(PoseShmTrust, WriterThatCannotRemoveAnImpostorSaysWhoOwnsIt) {
  if (geteuid() != 0) GTEST_SKIP() << "needs root to be two other users in children";
  PoseShmOptions o;
  o.name = uniqueName("impostor-u");
  Impostor impostor(o.name);
  ASSERT_GT(impostor.pid, 0);
  int msg[2];
  ASSERT_EQ(pipe(msg), 0);
  const int rc = inChild([&] {
    if (setgid(kNobody - 1) != 0 || setuid(kNobody - 1) != 0) return 100;  // a trocard user
    try {
      PoseShmWriter w(o);
      return 1;
    } catch (const std::runtime_error& e) {
      const std::string what = e.what();
      return write(msg[1], what.data(), what.size()) > 0 ? 0 : 2;
    }
  });
  close(msg[1]);
  char buf[1024] = {};
  const ssize_t n = read(msg[0], buf, sizeof(buf) - 1);
  close(msg[0]);
  ASSERT_EQ(rc, 0);
  const std::string what(buf, n > 0 ? static_cast<size_t>(n) : 0);
  EXPECT_NE(what.find("belongs to uid 65534"), std::string::npos) << what;
  EXPECT_NE(what.find("impostor"), std::string::npos) << what;
  EXPECT_EQ(what.find("already published"), std::string::npos) << what;
  shm_unlink(o.name.c_str());
}

// The right owner is not enough if others may write: they could forge poses into it.
TEST(PoseShmTrust, ReaderRefusesASegmentOthersMayWrite) {
  PoseShmOptions o;
  o.name = uniqueName("writable");
  PoseShmWriter w(o);
  trocar_pose_reader r;
  const int fd = shm_open(o.name.c_str(), O_RDONLY, 0);
  ASSERT_GE(fd, 0);
  for (const mode_t mode : {0660, 0642}) {
    ASSERT_EQ(fchmod(fd, mode), 0);
    EXPECT_EQ(trocar_pose_reader_open_owned(&r, o.name.c_str(), geteuid()), TROCAR_SHM_EMODE)
        << std::oct << mode;
    EXPECT_EQ(r.mode & 0777, mode);
  }
  ASSERT_EQ(fchmod(fd, 0644), 0);
  EXPECT_EQ(trocar_pose_reader_open_owned(&r, o.name.c_str(), geteuid()), TROCAR_SHM_OK);
  trocar_pose_reader_close(&r);
  close(fd);
}

TEST(PoseShmTrust, WriterReplacesAnImpostorItMayRemove) {
  if (geteuid() != 0) GTEST_SKIP() << "needs root to be nobody in a child";
  PoseShmOptions o;
  o.name = uniqueName("impostor-w");
  Impostor impostor(o.name);
  ASSERT_GT(impostor.pid, 0);
  PoseShmWriter w(o);  // root may unlink nobody's file in sticky /dev/shm: it does, at once
  trocar_pose_reader r;
  ASSERT_EQ(trocar_pose_reader_open(&r, o.name.c_str()), TROCAR_SHM_OK);
  EXPECT_EQ(r.header->writer_pid, getpid());
  trocar_pose p;
  EXPECT_EQ(trocar_pose_read_latest(&r, &p), 0);  // the forged pose is gone with its segment
  trocar_pose_reader_close(&r);
}

// The liveness of a writer is the kernel's lock, not a pid that may have been reused.
TEST(PoseShmTrust, StaleSegmentWhosePidIsAliveIsReplaced) {
  PoseShmOptions o;
  o.name = uniqueName("reused-pid");
  ASSERT_EQ(inChild([&] {
              PoseShmWriter w(o);
              w.publish(poseFor(1));
              _exit(0);  // crashed: writer_alive stays 1
              return 1;
            }),
            0);
  const int fd = shm_open(o.name.c_str(), O_RDWR, 0);
  ASSERT_GE(fd, 0);
  auto* h = static_cast<trocar_pose_shm_header*>(
      mmap(nullptr, sizeof(trocar_pose_shm_header), PROT_READ | PROT_WRITE, MAP_SHARED, fd, 0));
  ASSERT_NE(h, MAP_FAILED);
  h->writer_pid = getppid();  // its pid now belongs to an unrelated live process
  munmap(h, sizeof(*h));
  close(fd);
  try {
    PoseShmWriter w(o);
    EXPECT_EQ(w.publish(poseFor(1)), 1u);
  } catch (const std::runtime_error& e) {
    ADD_FAILURE() << "a dead writer's segment blocks the start: " << e.what();
  }
}

TEST(PoseShmTrust, RunningWriterIsNamedByItsPid) {
  PoseShmOptions o;
  o.name = uniqueName("running");
  PoseShmWriter first(o);
  const pid_t me = getpid();
  const int rc = inChild([&] {
    try {
      PoseShmWriter second(o);
      return 1;
    } catch (const std::runtime_error& e) {
      const std::string want =
          "already published by a running trocard (pid " + std::to_string(me) + ")";
      return std::string(e.what()).find(want) != std::string::npos ? 0 : 2;
    }
  });
  EXPECT_EQ(rc, 0);
}

// A /dev/shm with less room than the segment: a clear error at start, not SIGBUS. The child
// gets a private mount namespace with a 64 KiB tmpfs on /dev/shm.
TEST(PoseShmTrust, FullDevShmIsAClearErrorAtStart) {
  int msg[2];
  ASSERT_EQ(pipe(msg), 0);
  const int rc = inChild([&] {
    close(msg[0]);
    if (unshare(CLONE_NEWNS) != 0 || mount(nullptr, "/", nullptr, MS_REC | MS_PRIVATE, nullptr) ||
        mount("tmpfs", "/dev/shm", "tmpfs", 0, "size=64k") != 0)
      return 77;
    PoseShmOptions o;
    o.name = "/trocar-test-full";
    o.slot_count = 1024;  // 128 KiB + 128
    try {
      PoseShmWriter w(o);
      return 1;
    } catch (const std::runtime_error& e) {
      const std::string what = e.what();
      if (write(msg[1], what.data(), what.size()) < 0) return 3;
      return 0;
    }
  });
  close(msg[1]);
  char buf[512] = {};
  const ssize_t n = read(msg[0], buf, sizeof(buf) - 1);
  close(msg[0]);
  if (rc == 77) GTEST_SKIP() << "cannot mount a small tmpfs here (no CAP_SYS_ADMIN?)";
  ASSERT_EQ(rc, 0) << "exit/signal " << rc << " (128 + 7 = SIGBUS)";
  const std::string what(buf, n > 0 ? static_cast<size_t>(n) : 0);
  EXPECT_NE(what.find("no room for 131200 bytes"), std::string::npos) << what;
  EXPECT_NE(what.find("posix_fallocate"), std::string::npos) << what;
}

// A pose a reader takes must be sane: a sequence number near 2^64 (2 * seq wraps) or an
// all-zero payload is not a pose.
TEST(PoseShmTrust, HugeSequenceNumbersAreRefused) {
  PoseShmOptions o;
  o.name = uniqueName("wrap");
  o.slot_count = 4;
  PoseShmWriter w(o);
  w.publish(poseFor(1));
  const int fd = shm_open(o.name.c_str(), O_RDWR, 0);
  ASSERT_GE(fd, 0);
  const size_t size = 128 + 4 * 128;
  auto* base =
      static_cast<unsigned char*>(mmap(nullptr, size, PROT_READ | PROT_WRITE, MAP_SHARED, fd, 0));
  ASSERT_NE(base, MAP_FAILED);
  auto* h = reinterpret_cast<trocar_pose_shm_header*>(base);
  trocar_pose_reader r;
  ASSERT_EQ(trocar_pose_reader_open(&r, o.name.c_str()), TROCAR_SHM_OK);
  // seq = 2^63 + 1: 2 * seq wraps to 2, the seqlock of pose 1 in slot 1.
  const uint64_t huge = (uint64_t{1} << 63) + 1;
  h->latest_seq = huge;
  trocar_pose p;
  EXPECT_EQ(trocar_pose_read_seq(&r, huge, &p), TROCAR_POSE_INVALID);
  EXPECT_EQ(trocar_pose_latest_seq(&r), 0u);
  EXPECT_EQ(trocar_pose_read_latest(&r, &p), 0);
  h->latest_seq = ~uint64_t{0};
  EXPECT_EQ(trocar_pose_read_latest(&r, &p), 0);
  trocar_pose_reader again;  // and a new reader does not take such a segment at all
  EXPECT_EQ(trocar_pose_reader_open(&again, o.name.c_str()), TROCAR_SHM_ELAYOUT);
  trocar_pose_reader_close(&r);
  munmap(base, size);
  close(fd);
}

TEST(PoseShmTrust, InvalidPosesAreRefused) {
  PoseShmOptions o;
  o.name = uniqueName("invalid");
  o.slot_count = 64;
  PoseShmWriter w(o);
  trocar_pose_reader r;
  ASSERT_EQ(trocar_pose_reader_open(&r, o.name.c_str()), TROCAR_SHM_OK);
  std::vector<std::pair<std::string, trocar_pose>> bad;
  bad.emplace_back("all zero", trocar_pose{});
  auto with = [&](const char* what, auto change) {
    trocar_pose p = poseFor(1);
    change(p);
    bad.emplace_back(what, p);
  };
  with("zero quaternion", [](trocar_pose& p) { std::memset(p.q_w_c, 0, sizeof(p.q_w_c)); });
  with("non-unit quaternion", [](trocar_pose& p) { p.q_w_c[3] *= 1.01; });
  with("NaN quaternion", [](trocar_pose& p) { p.q_w_c[0] = NAN; });
  with("infinite translation", [](trocar_pose& p) { p.t_w_c[1] = INFINITY; });
  with("1e308 translation", [](trocar_pose& p) { p.t_w_c[2] = 1e308; });
  with("NaN trocar point", [](trocar_pose& p) { p.p_w_trocar[0] = NAN; });
  with("NaN quality", [](trocar_pose& p) { p.quality = NAN; });
  with("quality 2", [](trocar_pose& p) { p.quality = 2; });
  with("status 4", [](trocar_pose& p) { p.status = 4; });
  with("trocar_trusted 7", [](trocar_pose& p) { p.trocar_trusted = 7; });
  with("t_ns 0", [](trocar_pose& p) { p.t_ns = 0; });
  with("t_ns after now", [](trocar_pose& p) { p.t_ns = INT64_MAX; });
  for (const auto& [what, pose] : bad) {
    const uint64_t seq = w.publish(pose);
    trocar_pose p;
    EXPECT_EQ(trocar_pose_read_seq(&r, seq, &p), TROCAR_POSE_INVALID) << what;
    EXPECT_EQ(trocar_pose_read_latest(&r, &p), 0) << what;
  }
  const uint64_t good = w.publish(poseFor(1));  // control: a valid pose is taken
  trocar_pose p;
  EXPECT_EQ(trocar_pose_read_seq(&r, good, &p), TROCAR_POSE_READ_OK);
  trocar_pose_reader_close(&r);
}

std::string tempDir() {
  std::string t = testing::TempDir();
  while (t.size() > 1 && t.back() == '/') t.pop_back();
  return t;
}

// A directory the writer owns (the unit's RuntimeDirectory=, here a temporary one).
std::string writerDirectory(uid_t owner) {
  std::string dir = tempDir() + "/trocar-rundir-XXXXXX";
  if (!mkdtemp(dir.data())) return "";
  if (chmod(dir.c_str(), 0755) != 0 || chown(dir.c_str(), owner, owner) != 0) return "";
  return dir;
}

TEST(PoseShmPath, NamesAreValidatedOnce) {
  for (const char* good : {"/trocar-poses", "/run/trocar/poses", "/a/b", "/x.y"})
    EXPECT_TRUE(trocar_pose_shm_name_valid(good)) << good;
  for (const char* bad : {"", "/", "trocar-poses", "//x", "/run/trocar/", "/run//poses", "/./x",
                          "/run/../etc/passwd", "/.."})
    EXPECT_FALSE(trocar_pose_shm_name_valid(bad)) << bad;
  EXPECT_FALSE(trocar_pose_shm_name_valid(("/" + std::string(255, 'x')).c_str()));
  EXPECT_TRUE(trocar_pose_shm_is_path("/run/trocar/poses"));
  EXPECT_FALSE(trocar_pose_shm_is_path("/trocar-poses"));
  PoseShmOptions o;
  o.name = "/run/../poses";
  EXPECT_THROW(PoseShmWriter w(o), std::runtime_error);
}

// The default name is a file in a directory, not POSIX shm: writer, reader and restart.
TEST(PoseShmPath, WriterAndReaderMeetAtAPathName) {
  const std::string dir = writerDirectory(geteuid());
  ASSERT_FALSE(dir.empty());
  PoseShmOptions o;
  o.name = dir + "/poses";
  trocar_pose_reader r;
  {
    PoseShmWriter w(o);
    const uint64_t seq = w.publish(poseFor(1));
    ASSERT_EQ(trocar_pose_reader_open_owned(&r, o.name.c_str(), geteuid()), TROCAR_SHM_OK);
    trocar_pose p;
    ASSERT_EQ(trocar_pose_read_seq(&r, seq, &p), TROCAR_POSE_READ_OK);
    EXPECT_TRUE(consistent(p));
    EXPECT_FALSE(trocar_pose_reader_stale(&r));
  }
  EXPECT_TRUE(trocar_pose_reader_stale(&r));  // stopped: the file is gone
  trocar_pose_reader_close(&r);
  EXPECT_NE(access(o.name.c_str(), F_OK), 0);
  EXPECT_EQ(trocar_pose_reader_open_owned(&r, o.name.c_str(), geteuid()), -ENOENT);
  rmdir(dir.c_str());
}

TEST(PoseShmPath, MissingDirectorySaysWhatMakesIt) {
  PoseShmOptions o;
  o.name = tempDir() + "/no-such-trocar-rundir/poses";
  try {
    PoseShmWriter w(o);
    ADD_FAILURE() << "created a segment in a missing directory";
  } catch (const std::runtime_error& e) {
    const std::string what = e.what();
    EXPECT_NE(what.find("no directory"), std::string::npos) << what;
    EXPECT_NE(what.find("RuntimeDirectory"), std::string::npos) << what;
  }
}

// The fix for the impostor who takes the name first: in a directory only the writer's user
// can write, an unprivileged user cannot create the name, and the writer starts.
TEST(PoseShmPath, ImpostorCannotTakeANameInTheWritersDirectory) {
  if (geteuid() != 0) GTEST_SKIP() << "needs root to be two other users in children";
  const uid_t trocard = kNobody - 1;
  const std::string dir = writerDirectory(trocard);
  ASSERT_FALSE(dir.empty());
  PoseShmOptions o;
  o.name = dir + "/poses";
  Impostor impostor(o.name);
  EXPECT_LE(impostor.pid, 0) << "an unprivileged user created " << o.name;
  const int rc = inChild([&] {
    if (setgid(trocard) != 0 || setuid(trocard) != 0) return 100;
    try {
      PoseShmWriter w(o);
      trocar_pose_reader r;
      if (trocar_pose_reader_open_owned(&r, o.name.c_str(), trocard) != TROCAR_SHM_OK) return 2;
      trocar_pose_reader_close(&r);
      return 0;
    } catch (const std::runtime_error&) {
      return 1;
    }
  });
  EXPECT_EQ(rc, 0) << "the writer did not start in its own directory";
  unlink(o.name.c_str());
  rmdir(dir.c_str());
}

}  // namespace
}  // namespace trocar
