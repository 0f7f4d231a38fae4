#pragma once
// Feeds a simulated sequence to an odometry as a replay does: sensors in stamp order, each
// frame once the IMU data up to its time has arrived (the rest at the end). `extra` sees every
// event too (a window builder's IMU, say); `frame(k)` processes frame k.
#include <deque>
#include <functional>

#include "core/odometry/odometry.h"
#include "core/sim/simulator.h"

namespace trocar::testing_support {

inline void feedSimulator(Simulator& sim, Odometry& odo, const std::function<void(int64_t)>& frame,
                          const std::function<void(const SimEvent&)>& extra = nullptr) {
  std::deque<int64_t> queue;
  SimEvent ev;
  while (sim.next(ev)) {
    if (ev.kind == SimEvent::Kind::kImu) odo.addImu(ev.imu);
    if (ev.kind == SimEvent::Kind::kMag) odo.addMag(ev.mag);
    if (ev.kind == SimEvent::Kind::kIr) odo.addIr(ev.ir);
    if (ev.kind == SimEvent::Kind::kFrame) queue.push_back(ev.index);
    if (extra) extra(ev);
    while (!queue.empty() && odo.ready(sim.frameTime(queue.front())))
      frame(queue.front()), queue.pop_front();
  }
  for (int64_t k : queue) frame(k);
}

}  // namespace trocar::testing_support
