/* trocar pose shared memory, layout version 1: the layout and a header-only reader.
 *
 * This file is meant to be copied into AR applications: it needs only a C11 or C++ compiler
 * (GCC or Clang: the __atomic builtins) and POSIX shm (link -lrt on glibc < 2.34). No trocar code.
 *
 * The trocar daemon publishes every camera pose into a shared-memory segment (default
 * "/run/trocar/poses", a file on tmpfs in the directory systemd makes for the service; a name
 * without a directory, like "/trocar-poses", is POSIX shm, /dev/shm/trocar-poses; see
 * trocar_pose_shm_is_path): a header, then a ring of `slot_count`
 * slots (a power of two). Pose number n (n = 1, 2, ...) goes to slot n & (slot_count - 1).
 * Each slot is a seqlock: its `seqlock` word is 2n - 1 while pose n is being written and 2n once
 * it is complete, so a reader can tell exactly which pose a slot holds, whether it is torn,
 * and whether the pose it wanted has been overwritten (overrun). Readers map the segment
 * PROT_READ: they never write and never slow the writer down.
 *
 * Memory model (Boehm, "Can Seqlocks Get Along with Programming Language Memory Models?", 2012):
 * the writer stores seqlock = odd (relaxed), a release fence, the payload words (relaxed
 * atomics), seqlock = even (release). The reader loads seqlock (acquire), copies the payload
 * words (relaxed atomics), an acquire fence, loads seqlock again (relaxed), and keeps the copy
 * only if both loads are equal and even. The __atomic builtins used here are what GCC and Clang
 * implement std::atomic with; they work on plain objects in a read-only mapping, from C and C++
 * (std::atomic_ref<const T> only arrives in C++26).
 *
 * Versioning: within a layout version fields never move or change meaning. New fields may be
 * appended inside the header or the slot only by growing header_size / slot_size, which readers
 * take from the header (never from sizeof), so old readers keep working. Anything else bumps
 * TROCAR_POSE_SHM_VERSION, and a reader refuses a version it does not know.
 *
 * Trust (docs/shared-memory.md, "What a reader must check"): anyone may create a file in /dev/shm
 * (and an impostor may have made the directory of a path name on a host where trocard does not
 * run as a service), so trocar_pose_reader_open() takes a segment only if its owner is the expected writer's uid
 * (the user "trocar", or this process's own uid on a host without that user;
 * trocar_pose_reader_open_owned() names another), it is a regular file no one but its owner can
 * write, and its writer is alive: the writer holds flock(LOCK_EX) on it for its lifetime, which
 * the kernel drops when it dies, whatever becomes of its pid. Every pose read is validated
 * (trocar_pose_valid): sequence number, unit quaternion, finite values, status, timestamps.
 *
 * Restart: on a clean stop the daemon sets writer_alive = 0 and unlinks the name; readers that
 * still have the segment mapped keep the last poses (and see writer_alive == 0). A new daemon
 * creates a new segment under the same name (with a new generation, sequence restarting at 1).
 * trocar_pose_reader_stale() tells a reader that it should reopen. See docs/shared-memory.md.
 *
 * Values: host byte order; time in ns on CLOCK_MONOTONIC of the host; lengths in metres;
 * T_w_c maps camera-c0 coordinates to world (trocar) coordinates: p_w = R_w_c p_c + t_w_c. */
#ifndef TROCAR_PUBLISH_POSE_SHM_H
#define TROCAR_PUBLISH_POSE_SHM_H

#include <errno.h>
#include <fcntl.h>
#include <math.h>
#include <pwd.h>
#include <stddef.h>
#include <stdint.h>
#include <string.h>
#include <sys/file.h>
#include <sys/mman.h>
#include <sys/stat.h>
#include <unistd.h>

#ifdef __cplusplus
#define TROCAR_SHM_STATIC_ASSERT(c, m) static_assert(c, m)
#else
#define TROCAR_SHM_STATIC_ASSERT(c, m) _Static_assert(c, m)
#endif

/** Where the service publishes: its RuntimeDirectory= (systemd/trocard.service). */
#define TROCAR_POSE_SHM_DEFAULT_NAME "/run/trocar/poses"
/** "TROCPOSE" in memory (little-endian). */
#define TROCAR_POSE_SHM_MAGIC 0x45534f50434f5254ull
#define TROCAR_POSE_SHM_VERSION 1u
/** The service user trocard runs as (systemd/trocard.service), the default expected owner. */
#define TROCAR_POSE_SHM_SERVICE_USER "trocar"
/** Sequence numbers above this are refused (2 * seq must not wrap; 146 million years at 1 kHz). */
#define TROCAR_POSE_SEQ_MAX (1ull << 62)
/** |q|^2 of a pose's quaternion must be within this of 1 (the writer's are unit to 1e-15). */
#define TROCAR_POSE_QUAT_TOLERANCE 1e-6
/** Coordinates beyond this many metres are refused (an operating room is a few metres). */
#define TROCAR_POSE_MAX_METRES 1e3

/** trocar_pose.status */
enum {
  TROCAR_POSE_INITIALISING = 0,
  TROCAR_POSE_TRACKING = 1,
  TROCAR_POSE_DEGRADED = 2,
  TROCAR_POSE_LOST = 3
};

/** Result codes: 0 success; -errno for a failed system call; these for the rest. */
enum {
  TROCAR_SHM_OK = 0,
  TROCAR_SHM_EMAGIC = -10001,    /**< not a trocar pose segment */
  TROCAR_SHM_EVERSION = -10002,  /**< a layout version this reader does not know */
  TROCAR_SHM_ELAYOUT = -10003,   /**< inconsistent sizes (or a segment smaller than it claims) */
  TROCAR_SHM_ENOTREADY = -10004, /**< the writer is still initialising it: retry shortly */
  TROCAR_SHM_EOWNER = -10005,    /**< owned by another uid than the expected writer's: refused */
  TROCAR_SHM_EMODE = -10006,     /**< not a regular file, or writable by others: refused */
  TROCAR_SHM_ENOWRITER = -10007, /**< no live writer holds it (stopped or crashed): retry later */
  TROCAR_SHM_ETRUNCATED = -10008 /**< the segment shrank under the reader: close, stop reading */
};

/** trocar_pose_read_seq() results. */
enum {
  TROCAR_POSE_READ_OK = 0,
  TROCAR_POSE_NOT_YET = 1, /**< not (completely) written yet */
  TROCAR_POSE_OVERRUN = 2, /**< already overwritten by a newer pose: you fell behind */
  TROCAR_POSE_INVALID = 3  /**< a consistent slot whose pose fails trocar_pose_valid: skip it */
};

/** One published pose (120 bytes, 8-byte aligned). */
typedef struct trocar_pose {
  uint64_t seq;            /**< 1, 2, ... in the order published; restarts with the writer */
  int64_t t_ns;            /**< time of the frame the pose is for, CLOCK_MONOTONIC */
  int64_t t_pub_ns;        /**< when it was published, CLOCK_MONOTONIC */
  double q_w_c[4];         /**< R_w_c as a Hamilton unit quaternion, (x, y, z, w) */
  double t_w_c[3];         /**< camera c0 origin in the world frame, metres */
  double quality;          /**< 0 (useless) .. 1 (best) */
  double p_w_trocar[3];    /**< trocar (pivot) point in the world frame, metres */
  uint32_t status;         /**< TROCAR_POSE_INITIALISING / TRACKING / DEGRADED / LOST */
  uint32_t trocar_trusted; /**< 1 if p_w_trocar is a converged estimate */
} trocar_pose;

#define TROCAR_POSE_WORDS (sizeof(trocar_pose) / 8)

/** A ring slot (128 bytes): the seqlock word, then a trocar_pose as 8-byte words. */
typedef struct trocar_pose_slot {
  uint64_t seqlock; /**< 2n: holds complete pose n; 2n - 1: pose n being written; 0: empty */
  uint64_t payload[TROCAR_POSE_WORDS];
} trocar_pose_slot;

/** The segment header (128 bytes, offset 0); the slots follow at offset header_size. */
typedef struct trocar_pose_shm_header {
  uint64_t magic;          /**< TROCAR_POSE_SHM_MAGIC, stored last when the writer is ready */
  uint32_t layout_version; /**< TROCAR_POSE_SHM_VERSION */
  uint32_t header_size;    /**< offset of slot 0 */
  uint32_t slot_count;     /**< a power of two */
  uint32_t slot_size;      /**< bytes from one slot to the next */
  uint64_t total_size;     /**< header_size + slot_count * slot_size */
  uint64_t generation;     /**< the writer's start, CLOCK_REALTIME ns: differs on every start */
  int64_t writer_pid;      /**< process id of the writer (in its pid namespace) */
  uint64_t writer_alive;   /**< 1 while the writer runs; 0 after it stopped cleanly */
  uint64_t latest_seq;     /**< the newest complete pose (0: none yet) */
  int64_t t_start_ns;      /**< the writer's start, CLOCK_MONOTONIC */
  uint64_t reserved[7];
} trocar_pose_shm_header;

TROCAR_SHM_STATIC_ASSERT(sizeof(trocar_pose) == 120, "trocar_pose layout");
TROCAR_SHM_STATIC_ASSERT(offsetof(trocar_pose, t_ns) == 8, "trocar_pose layout");
TROCAR_SHM_STATIC_ASSERT(offsetof(trocar_pose, t_pub_ns) == 16, "trocar_pose layout");
TROCAR_SHM_STATIC_ASSERT(offsetof(trocar_pose, q_w_c) == 24, "trocar_pose layout");
TROCAR_SHM_STATIC_ASSERT(offsetof(trocar_pose, t_w_c) == 56, "trocar_pose layout");
TROCAR_SHM_STATIC_ASSERT(offsetof(trocar_pose, quality) == 80, "trocar_pose layout");
TROCAR_SHM_STATIC_ASSERT(offsetof(trocar_pose, p_w_trocar) == 88, "trocar_pose layout");
TROCAR_SHM_STATIC_ASSERT(offsetof(trocar_pose, status) == 112, "trocar_pose layout");
TROCAR_SHM_STATIC_ASSERT(offsetof(trocar_pose, trocar_trusted) == 116, "trocar_pose layout");
TROCAR_SHM_STATIC_ASSERT(sizeof(trocar_pose_slot) == 128, "trocar_pose_slot layout");
TROCAR_SHM_STATIC_ASSERT(offsetof(trocar_pose_slot, payload) == 8, "trocar_pose_slot layout");
TROCAR_SHM_STATIC_ASSERT(sizeof(trocar_pose_shm_header) == 128, "header layout");
TROCAR_SHM_STATIC_ASSERT(offsetof(trocar_pose_shm_header, layout_version) == 8, "header layout");
TROCAR_SHM_STATIC_ASSERT(offsetof(trocar_pose_shm_header, slot_count) == 16, "header layout");
TROCAR_SHM_STATIC_ASSERT(offsetof(trocar_pose_shm_header, total_size) == 24, "header layout");
TROCAR_SHM_STATIC_ASSERT(offsetof(trocar_pose_shm_header, generation) == 32, "header layout");
TROCAR_SHM_STATIC_ASSERT(offsetof(trocar_pose_shm_header, writer_pid) == 40, "header layout");
TROCAR_SHM_STATIC_ASSERT(offsetof(trocar_pose_shm_header, writer_alive) == 48, "header layout");
TROCAR_SHM_STATIC_ASSERT(offsetof(trocar_pose_shm_header, latest_seq) == 56, "header layout");
TROCAR_SHM_STATIC_ASSERT(offsetof(trocar_pose_shm_header, t_start_ns) == 64, "header layout");
TROCAR_SHM_STATIC_ASSERT(sizeof(double) == 8 && sizeof(uint64_t) == 8, "8-byte words");
#if !defined(__GCC_ATOMIC_LLONG_LOCK_FREE) || __GCC_ATOMIC_LLONG_LOCK_FREE != 2
#error "trocar pose shm needs GCC/Clang __atomic builtins with lock-free 64-bit atomics"
#endif

/** A reader's mapping of the segment. */
typedef struct trocar_pose_reader {
  int fd;
  const unsigned char* base;
  size_t size;
  const trocar_pose_shm_header* header;
  uint32_t slot_count;
  uint32_t slot_size;
  uint32_t header_size;
  uint64_t generation;
  dev_t dev; /**< identity of the mapped segment, to notice a restarted writer */
  ino_t ino;
  uid_t expected_owner; /**< the uid the segment had to belong to */
  uid_t owner;          /**< the uid it belongs to (set also when refused with EOWNER / EMODE) */
  mode_t mode;          /**< its st_mode (idem) */
  char name[256];
} trocar_pose_reader;

/* ThreadSanitizer does not model stand-alone fences; under it, the reader uses acquire loads of
 * the payload instead of relaxed loads + a fence (stronger, and understood by the tool). */
#if defined(__SANITIZE_THREAD__)
#define TROCAR_SHM_TSAN_ 1
#elif defined(__has_feature)
#if __has_feature(thread_sanitizer)
#define TROCAR_SHM_TSAN_ 1
#endif
#endif
#ifdef TROCAR_SHM_TSAN_
#define TROCAR_SHM_PAYLOAD_LOAD_ __ATOMIC_ACQUIRE
#define TROCAR_SHM_ACQUIRE_FENCE_() ((void)0)
#else
#define TROCAR_SHM_PAYLOAD_LOAD_ __ATOMIC_RELAXED
#define TROCAR_SHM_ACQUIRE_FENCE_() __atomic_thread_fence(__ATOMIC_ACQUIRE)
#endif

static inline uint64_t trocar_shm_load_(const uint64_t* p, int order) {
  return __atomic_load_n(p, order);
}

/** Human-readable text for a result code (strerror for -errno). */
static inline const char* trocar_pose_shm_strerror(int code) {
  switch (code) {
    case TROCAR_SHM_OK:
      return "success";
    case TROCAR_SHM_EMAGIC:
      return "not a trocar pose segment (bad magic)";
    case TROCAR_SHM_EVERSION:
      return "unsupported trocar pose layout version";
    case TROCAR_SHM_ELAYOUT:
      return "inconsistent trocar pose segment layout";
    case TROCAR_SHM_ENOTREADY:
      return "trocar pose segment not initialised yet";
    case TROCAR_SHM_EOWNER:
      return "trocar pose segment not owned by the expected writer (an impostor?)";
    case TROCAR_SHM_EMODE:
      return "trocar pose segment writable by others than its owner, or not a regular file";
    case TROCAR_SHM_ENOWRITER:
      return "no running writer holds the trocar pose segment (stopped or crashed)";
    case TROCAR_SHM_ETRUNCATED:
      return "trocar pose segment truncated under the reader";
    default:
      return code < 0 ? strerror(-code) : "unknown error";
  }
}

/** 1 if `name` is a path with a directory ("/run/trocar/poses"): the segment is that file, in a
 * directory that only the writer can write (the unit's RuntimeDirectory=), so nobody can take
 * the name before the writer starts. 0 for "/NAME" (one '/', the first): POSIX shm, the file
 * /dev/shm/NAME, which any local user can create first. */
static inline int trocar_pose_shm_is_path(const char* name) {
  return name[0] == '/' && strchr(name + 1, '/') != NULL;
}

/** 1 if `name` is a valid segment name: shorter than 256 bytes, and either "/NAME" (NAME not
 * empty, not "." or "..") or an absolute path whose components are all such NAMEs (no "//",
 * no trailing '/'). */
static inline int trocar_pose_shm_name_valid(const char* name) {
  const char* c = name;
  if (name[0] != '/' || strlen(name) >= 256) return 0;
  while (*c == '/') {
    const char* end = strchr(c + 1, '/');
    const size_t n = end ? (size_t)(end - c - 1) : strlen(c + 1);
    if (n == 0 || (n == 1 && c[1] == '.') || (n == 2 && c[1] == '.' && c[2] == '.')) return 0;
    c += 1 + n;
  }
  return 1;
}

/** open() for a path name (no symbolic link followed: the last component must be the file
 * itself), shm_open() for a POSIX name. */
static inline int trocar_pose_shm_open_file(const char* name, int flags, mode_t mode) {
  if (trocar_pose_shm_is_path(name)) return open(name, flags | O_NOFOLLOW | O_CLOEXEC, mode);
  return shm_open(name, flags, mode);
}

static inline void trocar_pose_reader_close(trocar_pose_reader* r) {
  if (r->base) munmap((void*)r->base, r->size);
  if (r->fd >= 0) close(r->fd);
  r->base = NULL;
  r->header = NULL;
  r->fd = -1;
}

/** The uid readers expect by default: the user TROCAR_POSE_SHM_SERVICE_USER, or, on a host without
 * that user (a developer's machine running trocard by hand), this process's own uid. */
static inline uid_t trocar_pose_shm_default_owner(void) {
  char buf[4096];
  struct passwd pw, *found = NULL;
  if (getpwnam_r(TROCAR_POSE_SHM_SERVICE_USER, &pw, buf, sizeof(buf), &found) == 0 && found)
    return found->pw_uid;
  return geteuid();
}

/** 1 while a writer holds its lifetime flock(LOCK_EX) on the segment open as `fd`. A shared
 * lock we can take means nobody holds the exclusive one: the writer is dead (we let go at once;
 * a starting writer that meets our probe retries). */
static inline int trocar_pose_shm_writer_locked(int fd) {
  if (flock(fd, LOCK_SH | LOCK_NB) == 0) {
    flock(fd, LOCK_UN);
    return 0;
  }
  return errno == EWOULDBLOCK;
}

/* Who made the file, before it is even mapped: the owner, and that nobody else may write. */
static inline int trocar_pose_reader_check_file_(trocar_pose_reader* r, const struct stat* st) {
  r->owner = st->st_uid;
  r->mode = st->st_mode;
  if (st->st_uid != r->expected_owner) return TROCAR_SHM_EOWNER;
  if (!S_ISREG(st->st_mode) || (st->st_mode & (S_IWGRP | S_IWOTH))) return TROCAR_SHM_EMODE;
  if ((size_t)st->st_size < sizeof(trocar_pose_shm_header))
    return TROCAR_SHM_ENOTREADY; /* created, not yet sized */
  return TROCAR_SHM_OK;
}

static inline int trocar_pose_reader_check_header_(const trocar_pose_reader* r) {
  const trocar_pose_shm_header* h = r->header;
  uint64_t slots_bytes;
  switch (trocar_shm_load_(&h->magic, __ATOMIC_ACQUIRE)) { /* the rest is written before it */
    case TROCAR_POSE_SHM_MAGIC:
      break;
    case 0:
      return TROCAR_SHM_ENOTREADY;
    default:
      return TROCAR_SHM_EMAGIC;
  }
  if (h->layout_version != TROCAR_POSE_SHM_VERSION) return TROCAR_SHM_EVERSION;
  slots_bytes = (uint64_t)h->slot_count * h->slot_size;
  if (h->header_size < sizeof(trocar_pose_shm_header) || h->header_size % 8 != 0 ||
      h->slot_size < sizeof(trocar_pose_slot) || h->slot_size % 8 != 0 || h->slot_count == 0 ||
      (h->slot_count & (h->slot_count - 1)) != 0 || h->total_size != h->header_size + slots_bytes ||
      h->total_size > r->size ||
      trocar_shm_load_(&h->latest_seq, __ATOMIC_ACQUIRE) > TROCAR_POSE_SEQ_MAX)
    return TROCAR_SHM_ELAYOUT;
  return TROCAR_SHM_OK;
}

/** Opens the segment `name` (e.g. TROCAR_POSE_SHM_DEFAULT_NAME) read-only, if it belongs to
 * `owner`, only its owner may write it, its layout is sound and its writer runs. Returns
 * TROCAR_SHM_OK, -errno (-ENOENT: no daemon publishing; -EACCES: not permitted) or a
 * TROCAR_SHM_E* code; with EOWNER / EMODE, r->owner and r->mode say what was found. On failure
 * nothing stays open. */
static inline int trocar_pose_reader_open_owned(trocar_pose_reader* r, const char* name,
                                                uid_t owner) {
  struct stat st;
  int rc;
  memset(r, 0, sizeof(*r));
  r->fd = -1;
  r->expected_owner = owner;
  if (strlen(name) >= sizeof(r->name)) return -ENAMETOOLONG;
  strcpy(r->name, name);
  r->fd = trocar_pose_shm_open_file(name, O_RDONLY, 0);
  if (r->fd < 0) return -errno;
  if (fstat(r->fd, &st) != 0) {
    rc = -errno;
    goto fail;
  }
  if ((rc = trocar_pose_reader_check_file_(r, &st)) != TROCAR_SHM_OK) goto fail;
  r->size = (size_t)st.st_size;
  r->base = (const unsigned char*)mmap(NULL, r->size, PROT_READ, MAP_SHARED, r->fd, 0);
  if (r->base == (const unsigned char*)MAP_FAILED) {
    r->base = NULL;
    rc = -errno;
    goto fail;
  }
  r->header = (const trocar_pose_shm_header*)r->base;
  if ((rc = trocar_pose_reader_check_header_(r)) != TROCAR_SHM_OK) goto fail;
  if (!trocar_pose_shm_writer_locked(r->fd)) {
    rc = TROCAR_SHM_ENOWRITER;
    goto fail;
  }
  r->slot_count = r->header->slot_count;
  r->slot_size = r->header->slot_size;
  r->header_size = r->header->header_size;
  r->generation = r->header->generation;
  r->dev = st.st_dev;
  r->ino = st.st_ino;
  return TROCAR_SHM_OK;
fail:
  trocar_pose_reader_close(r);
  return rc;
}

/** trocar_pose_reader_open_owned() with the default owner, trocar_pose_shm_default_owner(). */
static inline int trocar_pose_reader_open(trocar_pose_reader* r, const char* name) {
  return trocar_pose_reader_open_owned(r, name, trocar_pose_shm_default_owner());
}

/** TROCAR_SHM_OK while the mapping is whole; TROCAR_SHM_ETRUNCATED once the segment is smaller
 * than mapped (reading on would raise SIGBUS: close it). One fstat: call it before each batch of
 * reads. The writer never shrinks it, and only its owner (or root) could. */
static inline int trocar_pose_reader_check(const trocar_pose_reader* r) {
  struct stat st;
  if (fstat(r->fd, &st) != 0) return -errno;
  return (size_t)st.st_size < r->size ? TROCAR_SHM_ETRUNCATED : TROCAR_SHM_OK;
}

static inline const trocar_pose_slot* trocar_pose_slot_(const trocar_pose_reader* r, uint64_t seq) {
  return (const trocar_pose_slot*)(r->base + r->header_size +
                                   (size_t)(seq & (r->slot_count - 1)) * r->slot_size);
}

/** Sequence number of the newest complete pose (0: none yet, or one beyond TROCAR_POSE_SEQ_MAX,
 * which no writer reaches). */
static inline uint64_t trocar_pose_latest_seq(const trocar_pose_reader* r) {
  const uint64_t n = trocar_shm_load_(&r->header->latest_seq, __ATOMIC_ACQUIRE);
  return n <= TROCAR_POSE_SEQ_MAX ? n : 0;
}

static inline int trocar_pose_finite_(const double* v, int n, double bound) {
  int k;
  for (k = 0; k < n; ++k)
    if (!isfinite(v[k]) || fabs(v[k]) > bound) return 0;
  return 1;
}

/** 1 if `p` can be pose number `seq` of a writer: its seq is `seq`, a unit quaternion (within
 * TROCAR_POSE_QUAT_TOLERANCE), finite coordinates within TROCAR_POSE_MAX_METRES, quality in
 * [0, 1], a known status, trocar_trusted 0 or 1, 0 < t_ns <= t_pub_ns. An all-zero pose is not. */
static inline int trocar_pose_valid(const trocar_pose* p, uint64_t seq) {
  const double* q = p->q_w_c;
  double n2;
  if (p->seq != seq || seq == 0 || seq > TROCAR_POSE_SEQ_MAX) return 0;
  if (!trocar_pose_finite_(q, 4, 1.5) ||
      !trocar_pose_finite_(p->t_w_c, 3, TROCAR_POSE_MAX_METRES) ||
      !trocar_pose_finite_(p->p_w_trocar, 3, TROCAR_POSE_MAX_METRES))
    return 0;
  n2 = q[0] * q[0] + q[1] * q[1] + q[2] * q[2] + q[3] * q[3];
  if (fabs(n2 - 1) > TROCAR_POSE_QUAT_TOLERANCE) return 0;
  if (!(p->quality >= 0 && p->quality <= 1)) return 0;
  if (p->status > TROCAR_POSE_LOST || p->trocar_trusted > 1) return 0;
  return p->t_ns > 0 && p->t_pub_ns >= p->t_ns;
}

/** Copies pose number `seq` into *out if it is complete, not yet overwritten and valid
 * (trocar_pose_valid; else TROCAR_POSE_INVALID, *out unchanged). Never waits. */
static inline int trocar_pose_read_seq(const trocar_pose_reader* r, uint64_t seq,
                                       trocar_pose* out) {
  const trocar_pose_slot* s;
  uint64_t words[TROCAR_POSE_WORDS];
  trocar_pose copy;
  uint64_t s1, s2;
  size_t k;
  if (seq == 0) return TROCAR_POSE_NOT_YET;
  if (seq > TROCAR_POSE_SEQ_MAX) return TROCAR_POSE_INVALID; /* 2 * seq would wrap */
  s = trocar_pose_slot_(r, seq);
  s1 = trocar_shm_load_(&s->seqlock, __ATOMIC_ACQUIRE);
  if (s1 < 2 * seq) return TROCAR_POSE_NOT_YET; /* an older pose, or pose seq being written */
  if (s1 > 2 * seq) return TROCAR_POSE_OVERRUN;
  for (k = 0; k < TROCAR_POSE_WORDS; ++k)
    words[k] = trocar_shm_load_(&s->payload[k], TROCAR_SHM_PAYLOAD_LOAD_);
  TROCAR_SHM_ACQUIRE_FENCE_();
  s2 = trocar_shm_load_(&s->seqlock, __ATOMIC_RELAXED);
  if (s2 != s1) return TROCAR_POSE_OVERRUN; /* pose seq + slot_count began meanwhile */
  memcpy(&copy, words, sizeof(copy));
  if (!trocar_pose_valid(&copy, seq)) return TROCAR_POSE_INVALID;
  *out = copy;
  return TROCAR_POSE_READ_OK;
}

/** Copies the newest complete pose into *out. Returns 1 if a consistent, valid pose was read,
 * 0 if there is none yet, the newest is invalid (use none), or the writer lapped the whole ring
 * on every one of a few tries. */
static inline int trocar_pose_read_latest(const trocar_pose_reader* r, trocar_pose* out) {
  int tries, rc;
  for (tries = 0; tries < 8; ++tries) {
    const uint64_t n = trocar_pose_latest_seq(r);
    if (n == 0) return 0;
    rc = trocar_pose_read_seq(r, n, out);
    if (rc == TROCAR_POSE_READ_OK) return 1;
    if (rc == TROCAR_POSE_INVALID) return 0;
  }
  return 0;
}

/** 1 while the writer of this segment runs; 0 once it stopped cleanly. */
static inline int trocar_pose_writer_alive(const trocar_pose_reader* r) {
  return trocar_shm_load_(&r->header->writer_alive, __ATOMIC_ACQUIRE) != 0;
}

/** 1 if this mapping is no longer the live one: its writer stopped cleanly or died (its lock is
 * free), the segment was truncated, or the name is gone or now names another segment (the
 * daemon restarted). Then close and reopen, and restart sequence numbers from the new segment's
 * latest. Makes system calls: call it now and then (e.g. when no new pose arrived for 100 ms),
 * not per pose. */
static inline int trocar_pose_reader_stale(const trocar_pose_reader* r) {
  struct stat st;
  int fd, same;
  if (!trocar_pose_writer_alive(r) || trocar_pose_reader_check(r) != TROCAR_SHM_OK ||
      !trocar_pose_shm_writer_locked(r->fd))
    return 1;
  fd = trocar_pose_shm_open_file(r->name, O_RDONLY, 0);
  if (fd < 0) return errno == ENOENT;
  same = fstat(fd, &st) == 0 && st.st_dev == r->dev && st.st_ino == r->ino;
  close(fd);
  return !same;
}

/** The 4x4 matrix T_w_c, column-major (OpenGL order; m[12..14] = t_w_c). */
static inline void trocar_pose_to_matrix(const trocar_pose* p, double m[16]) {
  const double x = p->q_w_c[0], y = p->q_w_c[1], z = p->q_w_c[2], w = p->q_w_c[3];
  m[0] = 1 - 2 * (y * y + z * z);
  m[1] = 2 * (x * y + z * w);
  m[2] = 2 * (x * z - y * w);
  m[3] = 0;
  m[4] = 2 * (x * y - z * w);
  m[5] = 1 - 2 * (x * x + z * z);
  m[6] = 2 * (y * z + x * w);
  m[7] = 0;
  m[8] = 2 * (x * z + y * w);
  m[9] = 2 * (y * z - x * w);
  m[10] = 1 - 2 * (x * x + y * y);
  m[11] = 0;
  m[12] = p->t_w_c[0];
  m[13] = p->t_w_c[1];
  m[14] = p->t_w_c[2];
  m[15] = 1;
}

#endif /* TROCAR_PUBLISH_POSE_SHM_H */
