#include "daemon/replay_source.h"

#include <spdlog/spdlog.h>

#include <algorithm>

#include "core/rt/clock.h"
#include "core/util/error.h"
#include "daemon/realtime.h"
#include "daemon/simulator_source.h"

namespace trocar {

ReplaySource::ReplaySource(const ReplaySourceConfig& c) : config_(c) {
  if (c.path.empty()) throw InputError("source.replay.path: no sequence given");
  reader_ = std::make_unique<EurocReader>(c.path);
  // Read whole (an hour at 200 Hz: ~2 s, 220 MB): a stop request is served at every row.
  GroundTruthSample g;
  while (reader_->nextGroundTruth(&g)) {
    if (cancelRequested(&startupStopRequested()))
      throw Cancelled("reading the ground truth of " + c.path + " abandoned");
    truth_.push_back(g);
  }
  EurocReader probe(c.path);
  SequenceEvent e;
  if (!probe.next(&e)) throw InputError(c.path + ": the sequence holds no samples");
  first_stamp_ = e.t_ns;
}

ReplaySource::~ReplaySource() { stop(); }

std::string ReplaySource::describe() const {
  return "replay of " + config_.path +
         (config_.realtime ? " (real time)" : " (as fast as possible)");
}

bool ReplaySource::groundTruth(int64_t t_ns, SE3d* T_w_c) const {
  if (truth_.empty()) return false;
  const int64_t t = t_ns - shift_.load(std::memory_order_relaxed);
  auto it = std::lower_bound(truth_.begin(), truth_.end(), t,
                             [](const GroundTruthSample& g, int64_t v) { return g.t_ns < v; });
  if (it == truth_.end()) --it;
  if (it != truth_.begin() && std::llabs(std::prev(it)->t_ns - t) < std::llabs(it->t_ns - t)) --it;
  if (std::llabs(it->t_ns - t) > 3'000'000) return false;  // no truth within 3 ms
  *T_w_c = it->T_w_c0;
  return true;
}

void ReplaySource::start(const SourceSinks& sinks) {
  stop_ = false;
  shift_ = monotonicNs() + 20'000'000 - first_stamp_;
  thread_ = startSourceThread(sinks, [this](const SourceSinks& s) { run(s); });
}

void ReplaySource::stop() {
  stop_ = true;
  if (thread_.joinable()) thread_.join();
}

namespace {
void beat(const SourceSinks& s) {
  if (s.heartbeat_ns) s.heartbeat_ns->store(monotonicNs(), std::memory_order_relaxed);
}
}  // namespace

void ReplaySource::run(SourceSinks s) {
  StereoFrame decoded;
  SequenceEvent e;
  uint64_t seq = 0;
  while (!stop_) {
    if (!reader_->next(&e)) {
      if (!config_.loop) break;
      // Again from the start, one camera period after the last stamp (the pose jumps: the
      // odometry notices and recovers as from any loss of track).
      reader_ = std::make_unique<EurocReader>(config_.path);
      shift_ +=
          e.t_ns - first_stamp_ + static_cast<int64_t>(1e9 / reader_->calibration().camera_rate_hz);
      continue;
    }
    const int64_t t = e.t_ns + shift_.load(std::memory_order_relaxed);
    if (config_.realtime) {
      while (!stop_ && !sleepUntil(t, 100'000'000)) beat(s);
    }
    beat(s);
    if (e.kind != SequenceEvent::Kind::kFrame) {
      deliverSample(e, t, s);
    } else {
      const Delivery d = deliverFrame(e, t, s, &decoded, &seq);
      if (d == Delivery::kStopped) break;
      if (d == Delivery::kDropped) continue;
    }
    s.doorbell->ring();
  }
  finished_ = true;
  s.doorbell->ring();
}

ReplaySource::Delivery ReplaySource::deliverFrame(const SequenceEvent& e, int64_t t,
                                                  const SourceSinks& s, StereoFrame* decoded,
                                                  uint64_t* seq) {
  reader_->loadFrame(e, decoded);
  FramePool::Index i;
  bool got = s.pool->acquire(i);
  while (!got && !config_.realtime && !stop_) {
    sleepUntil(monotonicNs() + 1'000'000);
    beat(s);
    got = s.pool->acquire(i);
  }
  if (stop_) return Delivery::kStopped;
  if (!got) {  // real time: the odometry holds every slot, as a grabber would, drop this one
    counters_.frames_no_slot.fetch_add(1, std::memory_order_relaxed);
    return Delivery::kDropped;
  }
  StereoFrame& f = s.pool->frame(i);
  if (decoded->left.width != f.left.width || decoded->left.height != f.left.height)
    throw InputError(e.left_path + ": image size differs from the calibration");
  for (int y = 0; y < f.left.height; ++y) {
    std::copy_n(decoded->left.row(y), f.left.width, f.left.row(y));
    std::copy_n(decoded->right.row(y), f.right.width, f.right.row(y));
  }
  f.t_ns = t;
  f.sequence = static_cast<int64_t>((*seq)++);
  if (!config_.realtime) {  // never drop: wait for room in the ring
    while (!stop_ && s.frames->size() >= s.frames->capacity()) {
      sleepUntil(monotonicNs() + 1'000'000);
      beat(s);
    }
  }
  FramePool::Index evicted;
  if (s.frames->push_evicting(i, evicted)) s.pool->recycle(evicted);
  counters_.frames.fetch_add(1, std::memory_order_relaxed);
  return Delivery::kDelivered;
}

void ReplaySource::deliverSample(const SequenceEvent& e, int64_t t, const SourceSinks& s) {
  SensorMsg m;
  switch (e.kind) {
    case SequenceEvent::Kind::kImu:
      m.kind = SensorMsg::Kind::kImu, m.imu = e.imu, m.imu.t_ns = t;
      break;
    case SequenceEvent::Kind::kMag:
      m.kind = SensorMsg::Kind::kMag, m.mag = e.mag, m.mag.t_ns = t;
      break;
    default:
      m.kind = SensorMsg::Kind::kIr, m.ir = e.ir, m.ir.t_ns = t;
      break;
  }
  bool pushed = s.sensors->try_push(m);
  while (!pushed && !config_.realtime && !stop_) {
    sleepUntil(monotonicNs() + 1'000'000);
    pushed = s.sensors->try_push(m);
  }
  (pushed ? counters_.sensors : counters_.sensors_dropped).fetch_add(1, std::memory_order_relaxed);
}

}  // namespace trocar
