/* The AR-side example of docs/shared-memory.md, built as C11 so that core/publish/pose_shm.h
 * stays a header an application can copy. Prints the newest pose, following new ones until
 * `count` have been read, reopening when the daemon restarts.
 * Usage: pose_shm_reader_example [name] [count] */
#include <stdio.h>
#include <stdlib.h>
#include <time.h>

#include "core/publish/pose_shm.h"

int main(int argc, char** argv) {
  const char* name = argc > 1 ? argv[1] : TROCAR_POSE_SHM_DEFAULT_NAME;
  const long count = argc > 2 ? atol(argv[2]) : 10;
  const struct timespec ms = {0, 1000000};
  trocar_pose_reader r;
  trocar_pose p;
  uint64_t last = 0;
  long got = 0, idle = 0;
  int rc = trocar_pose_reader_open(&r, name);
  if (rc != TROCAR_SHM_OK) {
    fprintf(stderr, "%s: %s\n", name, trocar_pose_shm_strerror(rc));
    return 1;
  }
  while (got < count) {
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
      trocar_pose_reader_close(&r); /* the daemon stopped or restarted */
      while ((rc = trocar_pose_reader_open(&r, name)) != TROCAR_SHM_OK) nanosleep(&ms, NULL);
      last = 0; /* sequence numbers restart with the writer */
    } else {
      nanosleep(&ms, NULL);
    }
  }
  trocar_pose_reader_close(&r);
  return 0;
}
