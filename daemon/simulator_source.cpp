#include "daemon/simulator_source.h"

#include <spdlog/spdlog.h>

#include <algorithm>
#include <cstring>

#include "core/rt/clock.h"
#include "core/sim/clip.h"
#include "core/sim/simulator.h"
#include "core/util/error.h"
#include "daemon/realtime.h"

namespace trocar {

std::atomic<bool>& startupStopRequested() {
  static std::atomic<bool> requested{false};
  return requested;
}

SimulatorSource::SimulatorSource(const SimulatorSourceConfig& c) : config_(c) {
  SimClip clip = renderClip({c.scenario, c.overrides, c.width, c.height, c.seed, c.clip_seconds,
                             &startupStopRequested()});
  sim_ = std::move(clip.sim);
  calib_ = clip.calib;
  clip_ = std::move(clip.frames);
  clip_tau_ = std::move(clip.tau);
  width_ = c.width;
  height_ = c.height;
  tau0_ = clip_tau_.front();
  period_ = clip_tau_.back() - tau0_;
  std::vector<int64_t> imu_offset;
  for (const ImuCalibration& i : calib_.imus) imu_offset.push_back(i.time_offset_ns);
  SimEvent e;
  while (sim_->next(e)) {
    Event ev;
    switch (e.kind) {
      case SimEvent::Kind::kFrame:
        continue;
      case SimEvent::Kind::kImu:
        ev.msg.kind = SensorMsg::Kind::kImu;
        ev.msg.imu = e.imu;
        ev.offset_ns = imu_offset[static_cast<size_t>(e.imu.imu)];
        break;
      case SimEvent::Kind::kMag:
        ev.msg.kind = SensorMsg::Kind::kMag;
        ev.msg.mag = e.mag;
        ev.offset_ns = imu_offset[static_cast<size_t>(e.mag.imu)];
        break;
      case SimEvent::Kind::kIr:
        ev.msg.kind = SensorMsg::Kind::kIr;
        ev.msg.ir = e.ir;
        ev.offset_ns = calib_.ir_time_offset_ns;
        break;
    }
    ev.tau = e.t_ns - ev.offset_ns;
    if (ev.tau >= tau0_ && ev.tau <= tau0_ + period_) events_.push_back(ev);
  }
  std::sort(events_.begin(), events_.end(),
            [](const Event& a, const Event& b) { return a.tau < b.tau; });
}

SimulatorSource::~SimulatorSource() { stop(); }

std::string SimulatorSource::describe() const {
  return "simulator '" + sim_->scenario().name + "' " + std::to_string(width_) + "x" +
         std::to_string(height_) + ", " + std::to_string(clip_.size()) +
         "-frame clip played back and forth";
}

int64_t SimulatorSource::clipTime(int64_t t_ns) const {
  const int64_t s = std::max<int64_t>(0, t_ns - t0_);
  const int64_t cycle = s / period_, r = s % period_;
  return cycle % 2 == 0 ? tau0_ + r : tau0_ + period_ - r;
}

bool SimulatorSource::groundTruth(int64_t t_ns, SE3d* T_w_c) const {
  if (t0_ == 0) return false;
  *T_w_c = sim_->T_w_c(clipTime(t_ns));
  return true;
}

void SimulatorSource::start(const SourceSinks& sinks) {
  stop_ = false;
  t0_ = monotonicNs() + 20'000'000;
  thread_ = startSourceThread(sinks, [this](const SourceSinks& s) { run(s); });
}

void SimulatorSource::stop() {
  stop_ = true;
  if (thread_.joinable()) thread_.join();
}

void SimulatorSource::deliverFrame(const SourceSinks& s, int k, int64_t t_ns, uint64_t seq) {
  if (camera_stalled_) return;
  FramePool::Index i;
  if (!s.pool->acquire(i)) {  // the odometry holds every slot: the grabber would drop this one
    counters_.frames_no_slot.fetch_add(1, std::memory_order_relaxed);
    return;
  }
  StereoFrame& f = s.pool->frame(i);
  const StereoFrame& src = clip_[static_cast<size_t>(k)];
  for (int y = 0; y < height_; ++y) {
    std::memcpy(f.left.row(y), src.left.row(y), static_cast<size_t>(width_));
    std::memcpy(f.right.row(y), src.right.row(y), static_cast<size_t>(width_));
  }
  f.t_ns = t_ns;
  f.sequence = static_cast<int64_t>(seq);
  FramePool::Index evicted;
  if (s.frames->push_evicting(i, evicted)) s.pool->recycle(evicted);
  counters_.frames.fetch_add(1, std::memory_order_relaxed);
  s.doorbell->ring();
}

void SimulatorSource::run(SourceSinks s) {
  const int n = static_cast<int>(clip_.size());
  const int64_t dt = period_ / (n - 1);
  uint64_t seq = 0;
  for (int64_t cycle = 0; !stop_; ++cycle) {
    const bool forward = cycle % 2 == 0;
    const int64_t base = t0_ + cycle * period_;
    // Output time of clip time tau in this cycle.
    const auto out = [&](int64_t tau) {
      return base + (forward ? tau - tau0_ : tau0_ + period_ - tau);
    };
    int fi = cycle == 0 ? 0 : 1;  // a reversal's first frame is the previous cycle's last
    const size_t ne = events_.size();
    size_t ei = 0;
    while (!stop_ && (fi < n || ei < ne)) {
      const int64_t tf = fi < n ? base + fi * dt : INT64_MAX;
      const Event* ev = ei < ne ? &events_[forward ? ei : ne - 1 - ei] : nullptr;
      const int64_t te = ev ? out(ev->tau) : INT64_MAX;
      const int64_t t = std::min(tf, te);
      // Wake at least every 100 ms so stop() and the heartbeat are served during stalls.
      if (!sleepUntil(t, 100'000'000)) {
        if (s.heartbeat_ns) s.heartbeat_ns->store(monotonicNs(), std::memory_order_relaxed);
        continue;
      }
      if (s.heartbeat_ns) s.heartbeat_ns->store(monotonicNs(), std::memory_order_relaxed);
      if (tf <= te) {
        deliverFrame(s, forward ? fi : n - 1 - fi, tf, seq++);
        ++fi;
        continue;
      }
      ++ei;
      if (imu_lost_) continue;
      SensorMsg m = ev->msg;
      const int64_t stamp = te + ev->offset_ns;
      switch (m.kind) {
        case SensorMsg::Kind::kImu:
          m.imu.t_ns = stamp;
          // Reversed time reverses the rate, not the bias: w' = b - (w - b).
          if (!forward) {
            const Eigen::Vector3d& b = calib_.imus[static_cast<size_t>(m.imu.imu)].intrinsics.b_g;
            m.imu.gyro_i = 2 * b - m.imu.gyro_i;
          }
          break;
        case SensorMsg::Kind::kMag:
          m.mag.t_ns = stamp;
          break;
        case SensorMsg::Kind::kIr:
          m.ir.t_ns = stamp;
          break;
      }
      if (s.sensors->try_push(m)) {
        counters_.sensors.fetch_add(1, std::memory_order_relaxed);
      } else {
        counters_.sensors_dropped.fetch_add(1, std::memory_order_relaxed);
      }
      s.doorbell->ring();
    }
  }
}

}  // namespace trocar
