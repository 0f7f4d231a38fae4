#include "daemon/realtime.h"

#include <pthread.h>
#include <sched.h>
#include <sys/mman.h>
#include <sys/resource.h>
#include <sys/syscall.h>
#include <unistd.h>

#include <cerrno>
#include <cstring>

namespace trocar {

bool makeCurrentThreadRealtime(int priority, int cpu, std::string* why) {
  bool ok = true;
  std::string msg;
  if (cpu >= 0) {
    cpu_set_t set;
    CPU_ZERO(&set);
    CPU_SET(cpu, &set);
    if (const int e = pthread_setaffinity_np(pthread_self(), sizeof(set), &set); e != 0) {
      ok = false;
      msg += "affinity to CPU " + std::to_string(cpu) + ": " + std::strerror(e) + "; ";
    }
  }
  if (priority > 0) {
    sched_param p{};
    p.sched_priority = priority;
    if (const int e = pthread_setschedparam(pthread_self(), SCHED_FIFO, &p); e != 0) {
      ok = false;
      msg += "SCHED_FIFO " + std::to_string(priority) + ": " + std::strerror(e) +
             (e == EPERM ? " (needs CAP_SYS_NICE and LimitRTPRIO)" : "");
    }
  }
  if (why) *why = msg;
  return ok;
}

bool makeCurrentThreadBackground(int nice, std::string* why) {
  // On Linux setpriority(PRIO_PROCESS, tid) applies to that one thread.
  const pid_t tid = static_cast<pid_t>(syscall(SYS_gettid));
  if (setpriority(PRIO_PROCESS, static_cast<id_t>(tid), nice) != 0) {
    if (why) *why = std::string("nice ") + std::to_string(nice) + ": " + std::strerror(errno);
    return false;
  }
  return true;
}

bool lockAllMemory(std::string* why) {
  if (mlockall(MCL_CURRENT | MCL_FUTURE) != 0) {
    if (why)
      *why = std::string("mlockall: ") + std::strerror(errno) +
             (errno == ENOMEM || errno == EPERM ? " (needs CAP_IPC_LOCK or LimitMEMLOCK)" : "");
    return false;
  }
  return true;
}

}  // namespace trocar
