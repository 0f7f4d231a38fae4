/* The AR-side example of docs/shared-memory.md, built as C11 so that core/publish/pose_shm.h
 * stays a header an application can copy. Prints the newest pose, following new ones until
 * `count` have been read, reopening when the daemon restarts.
 * Usage: pose_shm_reader_example [name] [count] [owner-uid]
 * What it checks (docs/shared-memory.md, "What a reader must check"): the segment belongs to the
 * expected writer (the user trocar by default, else owner-uid) and nobody else may write it,
 * its writer is alive (its lock), the mapping is whole before each read, and every pose is
 * valid (trocar_pose_read_* refuse the rest). */
#include <stdio.h>
#include <stdlib.h>
#include <time.h>

#include "core/publish/pose_shm.h"

static void report(const trocar_pose_reader* r, const char* name, uid_t owner, int rc) {
  if (rc == TROCAR_SHM_EOWNER || rc == TROCAR_SHM_EMODE)
    fprintf(stderr, "%s: %s: owner uid %u (expected %u), mode %o: not trocard's, refused\n", name,
            trocar_pose_shm_strerror(rc), (unsigned)r->owner, (unsigned)owner,
            (unsigned)(r->mode & 0777));
  else
    fprintf(stderr, "%s: %s\n", name, trocar_pose_shm_strerror(rc));
}

/* Waiting is right while there is no daemon (yet); an impostor's segment is not waited on. */
static int retryable(int rc) {
  return rc == -ENOENT || rc == TROCAR_SHM_ENOTREADY || rc == TROCAR_SHM_ENOWRITER;
}

int main(int argc, char** argv) {
  const char* name = argc > 1 ? argv[1] : TROCAR_POSE_SHM_DEFAULT_NAME;
  const long count = argc > 2 ? atol(argv[2]) : 10;
  const uid_t owner = argc > 3 ? (uid_t)atol(argv[3]) : trocar_pose_shm_default_owner();
  const struct timespec ms = {0, 1000000};
  trocar_pose_reader r;
  trocar_pose p;
  uint64_t last = 0;
  long got = 0, idle = 0;
  int rc = trocar_pose_reader_open_owned(&r, name, owner);
  if (rc != TROCAR_SHM_OK) {
    report(&r, name, owner, rc);
    return 1;
  }
  while (got < count) {
    if (trocar_pose_reader_check(&r) != TROCAR_SHM_OK) { /* truncated: reading would SIGBUS */
      fprintf(stderr, "%s: %s\n", name, trocar_pose_shm_strerror(TROCAR_SHM_ETRUNCATED));
      trocar_pose_reader_close(&r);
      return 1;
    }
    if (trocar_pose_read_latest(&r, &p) && p.seq != last) {
      double T[16];
      trocar_pose_to_matrix(&p, T); /* column-major, ready for a renderer */
      printf("pose %llu t=%lld ns status=%u quality=%.2f t_w_c=(%.4f %.4f %.4f) m\n",
             (unsigned long long)p.seq, (long long)p.t_ns, p.status, p.quality, T[12], T[13],
             T[14]);
      last = p.seq;
      ++got;
      idle = 0;
    } else if (++idle % 100 == 0 && trocar_pose_reader_stale(&r)) {
      trocar_pose_reader_close(&r); /* the daemon stopped, died or restarted */
      while (retryable(rc = trocar_pose_reader_open_owned(&r, name, owner))) nanosleep(&ms, NULL);
      if (rc != TROCAR_SHM_OK) {
        report(&r, name, owner, rc); /* e.g. an impostor took the name meanwhile */
        return 1;
      }
      last = 0; /* sequence numbers restart with the writer */
    } else {
      nanosleep(&ms, NULL);
    }
  }
  trocar_pose_reader_close(&r);
  return 0;
}
