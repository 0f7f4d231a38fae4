#pragma once
// Scheduling of the calling thread. Real time (SCHED_FIFO, affinity) needs CAP_SYS_NICE and an
// RTPRIO limit; in a container or without the capability the call fails, the caller says so
// once and the thread runs with normal scheduling.
#include <string>

namespace trocar {

/// SCHED_FIFO at `priority` (1..99) and, if cpu >= 0, pinned to that CPU. False with the
/// reason in *why (nothing changed for the failed part).
bool makeCurrentThreadRealtime(int priority, int cpu, std::string* why);
/// Normal scheduling with the given nice value (0..19) for this thread only.
bool makeCurrentThreadBackground(int nice, std::string* why);
/// mlockall(MCL_CURRENT | MCL_FUTURE): no page faults on the real-time path.
bool lockAllMemory(std::string* why);

}  // namespace trocar
