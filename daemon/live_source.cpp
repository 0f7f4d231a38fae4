#include "daemon/live_source.h"

#include <spdlog/spdlog.h>

#include <cmath>

#include "core/io/calibration.h"
#include "core/rt/clock.h"
#include "core/util/error.h"
#include "daemon/realtime.h"
#include "daemon/simulator_source.h"
#include "drivers/v4l2/emulator_feed.h"
#include "drivers/metamotion/sim_board_feed.h"
#include "drivers/v4l2/v4l2_emulator.h"
#include "core/sim/clip.h"

namespace trocar {
namespace {

bool emulatedBoards(const LiveSourceConfig& c) {
  for (const LiveImuConfig& b : c.imus)
    if (b.transport == LiveImuConfig::Transport::kEmulator) return true;
  return false;
}

// The emulated camera films the simulator's clip (or a sequence); emulated boards feel the
// same clip's motion (*world).
std::unique_ptr<V4l2Emulator> buildEmulator(const LiveSourceConfig& c,
                                            const SimulatorSourceConfig& w,
                                            std::shared_ptr<const SimSensorClip>* world) {
  std::shared_ptr<const EmulatorFeed> feed;
  if (c.emulator.sequence.empty()) {
    SimClip clip = renderClip({w.scenario, w.overrides, w.width, w.height, w.seed, w.clip_seconds,
                               &startupStopRequested()});
    if (emulatedBoards(c)) *world = std::make_shared<SimSensorClip>(clip);
    feed = simulatorFeed(std::move(clip), w.scenario);
  } else {
    feed = sequenceFeed(c.emulator.sequence, &startupStopRequested());
    if (emulatedBoards(c)) *world = SimSensorClip::fromSequence(c.emulator.sequence);
  }
  auto emu = std::make_unique<V4l2Emulator>(feed);
  const StereoCaptureConfig& k = c.camera.capture;
  EmulatedDeviceSpec d;
  d.stamp_jitter_ns = std::llround(c.emulator.stamp_jitter_us * 1e3);
  d.exposure_ns = std::llround(c.emulator.exposure_ms * 1e6);
  d.path = k.left;
  switch (k.layout) {
    case StereoLayout::kTwoDevices: {
      d.view = EmulatedView::kLeft;
      d.card = "emulated grabber, left eye";
      EmulatedDeviceSpec r = d;
      r.path = k.right;
      r.view = EmulatedView::kRight;
      r.card = "emulated grabber, right eye";
      r.stamp_offset_ns = std::llround(c.emulator.right_offset_us * 1e3);
      emu->addDevice(r);
      break;
    }
    case StereoLayout::kSideBySide:
      d.view = EmulatedView::kSideBySide;
      break;
    case StereoLayout::kTopBottom:
      d.view = EmulatedView::kTopBottom;
      break;
    case StereoLayout::kLineInterleaved:
      d.view = EmulatedView::kLineInterleaved;
      break;
  }
  emu->addDevice(d);
  return emu;
}

}  // namespace

LiveSource::LiveSource(const LiveSourceConfig& c, const SimulatorSourceConfig& world) : config_(c) {
  V4l2Sys* sys = &kernelV4l2();
  std::shared_ptr<const SimSensorClip> sensors;
  if (c.emulated()) {
    emulator_ = buildEmulator(c, world, &sensors);
    emulator_->setCancel(&stop_);  // stop() does not wait for an open's MJPEG encoding
    calib_ = emulator_->feed().calibration();
    // The emulated boards deliver the world's samples at their true time (plus the link's
    // latency, which the de-jittered stamps keep as their least value: about zero).
    for (ImuCalibration& i : calib_.imus) i.time_offset_ns = 0;
    sys = emulator_.get();
  }
  if (!c.calibration.empty()) calib_ = readRigCalibration(c.calibration);
  if (c.imus.size() > calib_.imus.size())
    throw InputError("source.live.imus: " + std::to_string(c.imus.size()) +
                     " boards, the calibration has " + std::to_string(calib_.imus.size()) +
                     " IMUs");
  imus_ = std::make_unique<LiveImus>(c, sensors, emulator_.get());
  if (calib_.rig.cam0.width != width() || calib_.rig.cam0.height != height())
    throw InputError("source.live: the calibration's image size is " +
                     std::to_string(calib_.rig.cam0.width) + "x" +
                     std::to_string(calib_.rig.cam0.height) + ", the rig's eyes are " +
                     std::to_string(width()) + "x" + std::to_string(height()));
  calib_.camera_rate_hz = c.camera.capture.fps;
  capture_ = std::make_unique<StereoCapture>(*sys, c.camera.capture);
}

LiveSource::~LiveSource() { stop(); }

std::string LiveSource::describe() const {
  const StereoCaptureConfig& k = config_.camera.capture;
  std::string s = std::string("live V4L2 ") + toString(k.layout) + " " + k.left +
                  (k.right.empty() ? "" : " + " + k.right) + ", " + toString(k.format) + " " +
                  std::to_string(k.width) + "x" + std::to_string(k.height) + " at " +
                  fmt::format("{:g}", k.fps) + " Hz";
  if (emulator_) s += "; emulated, filming " + emulator_->feed().describe();
  if (!hasImu()) s += "; no IMU boards: vision only";
  for (const LiveImuConfig& b : config_.imus)
    s += fmt::format("; {} {} {}", b.name, toString(b.transport), b.address);
  return s;
}

bool LiveSource::groundTruth(int64_t t_ns, SE3d* T_w_c) const {
  return emulator_ && emulator_->groundTruth(config_.camera.capture.left, t_ns, T_w_c);
}

std::string LiveSource::health() const {
  std::string s;
  {
    std::lock_guard<std::mutex> lk(health_mu_);
    if (!fault_message_.empty())
      s = fmt::format("camera: {} ({:.1f} s)", fault_message_,
                      (monotonicNs() - fault_since_ns_) * 1e-9);
  }
  const std::string imus = imus_->health();
  if (!imus.empty()) s += (s.empty() ? "" : "; ") + imus;
  return s;
}

std::string LiveSource::summary() const {
  const CaptureCounters& c = capture_->counters();
  std::string s = fmt::format(
      "  camera         opened {}x of {} attempts, faults {}, stalls {}, down {:.1f} s; pairs {}, "
      "unpaired {}, sequence gaps {}, damaged {}\n",
      camera_.opens.load(), camera_.attempts.load(), camera_.faults.load(), camera_.stalls.load(),
      camera_.down_ns.load() * 1e-9, c.pairs.load(), c.unpaired.load(), c.sequence_gaps.load(),
      c.damaged.load());
  const std::string h = health();
  if (!h.empty()) s += "  camera now     " + h + "\n";
  if (capture_->stampedAtDequeue())
    s += "  camera stamps  the driver's are not CLOCK_MONOTONIC: stamped at DQBUF\n";
  s += imus_->summary();
  return s;
}

void LiveSource::start(const SourceSinks& sinks) {
  stop_ = false;
  thread_ = startSourceThread(sinks, [this](const SourceSinks& s) { run(s); });
  imus_->start(sinks.boards.data(), sinks.doorbell, &counters_);
}

void LiveSource::stop() {
  stop_ = true;
  if (thread_.joinable()) thread_.join();
  if (imus_) imus_->stop();
}

void LiveSource::fault(V4l2Fault f, const std::string& what, int64_t now) {
  bool repeated = false;
  pending_fault_ = true;
  if (f != V4l2Fault::kStall) stall_fault_ = false;
  {
    std::lock_guard<std::mutex> lk(health_mu_);
    repeated = fault_kind_ == f && fault_message_ == what;
    if (fault_message_.empty()) {
      fault_since_ns_ = now;
      camera_.faults.fetch_add(1, std::memory_order_relaxed);
    }
    fault_kind_ = f;
    fault_message_ = what;
  }
  if (repeated) {
    spdlog::debug("camera: still {}", what);
  } else {
    spdlog::warn("camera: {} [{}]; trocard keeps running and retries every {} ms", what,
                 toString(f), config_.camera.reopen_interval_ms);
  }
}

bool LiveSource::tryOpen(int64_t now) {
  camera_.attempts.fetch_add(1, std::memory_order_relaxed);
  try {
    capture_->open();
  } catch (const V4l2Error& e) {
    if (!stop_) fault(e.fault(), e.what(), now);  // (an open abandoned by stop() is no fault)
    return false;
  }
  camera_.opens.fetch_add(1, std::memory_order_relaxed);
  const V4l2Negotiated& n = capture_->device(0).negotiated();
  if (n.fps > 0 && std::abs(n.fps - config_.camera.capture.fps) > 0.01 * config_.camera.capture.fps)
    spdlog::warn("camera: asked for {:g} Hz, the device runs at {:g} Hz",
                 config_.camera.capture.fps, n.fps);
  return true;
}

// The first pair after an open: the camera streams (an open alone proves nothing: a grabber
// without signal opens fine).
void LiveSource::recovered(int64_t now) {
  int64_t down = 0;
  {
    std::lock_guard<std::mutex> lk(health_mu_);
    if (ever_streamed_) down = now - fault_since_ns_;
    fault_message_.clear();
    fault_kind_ = V4l2Fault::kNone;
  }
  pending_fault_ = false;
  if (ever_streamed_) {
    camera_.down_ns.fetch_add(down, std::memory_order_relaxed);
    spdlog::info("camera: streaming again after {:.1f} s", down * 1e-9);
  } else {
    const V4l2Negotiated& n = capture_->device(0).negotiated();
    spdlog::info("camera: streaming from '{}' ({}, bus {})", n.card, n.driver, n.bus);
  }
  ever_streamed_ = true;
}

void LiveSource::deliver(const SourceSinks& s, uint64_t* seq) {
  FramePool::Index i;
  if (!s.pool->acquire(i)) {  // the odometry holds every slot: this pair is dropped
    counters_.frames_no_slot.fetch_add(1, std::memory_order_relaxed);
    capture_->release();
    return;
  }
  StereoFrame& f = s.pool->frame(i);
  if (!capture_->convert(f.left, f.right)) {  // damaged data: counted by the capture
    capture_->release();
    s.pool->recycle(i);
    return;
  }
  f.t_ns = capture_->pairTime();
  f.sequence = static_cast<int64_t>((*seq)++);
  capture_->release();
  FramePool::Index evicted;
  if (s.frames->push_evicting(i, evicted)) s.pool->recycle(evicted);
  counters_.frames.fetch_add(1, std::memory_order_relaxed);
  s.doorbell->ring();
  if (!warned_stamps_ && capture_->stampedAtDequeue()) {
    warned_stamps_ = true;
    spdlog::warn(
        "camera: the driver's timestamps are not CLOCK_MONOTONIC; frames are stamped at "
        "DQBUF (the delivery delay is added to every stamp)");
  }
}

void LiveSource::run(SourceSinks s) {
  constexpr int64_t kPollNs = 100'000'000;  // wakes to serve stop() and the heartbeat
  const int64_t reopen_ns = static_cast<int64_t>(config_.camera.reopen_interval_ms) * 1'000'000;
  const int64_t stall_ns = static_cast<int64_t>(config_.camera.timeout_ms) * 1'000'000;
  constexpr int64_t kOpenGraceNs = 10'000'000'000;
  constexpr int64_t kFirstFrameNs = 2'000'000'000;
  uint64_t seq = 0, unpaired_at_pair = 0;
  int64_t next_open = 0, last_pair = 0;
  bool first_pair = true;
  while (!stop_) {
    const int64_t now = monotonicNs();
    if (s.heartbeat_ns) s.heartbeat_ns->store(now, std::memory_order_relaxed);
    if (!capture_->isOpen()) {
      if (now < next_open) {
        sleepUntil(std::min(next_open, now + kPollNs));
        continue;
      }
      next_open = now + reopen_ns;  // at most one attempt per interval
      // Opening may take seconds (uvcvideo's probe/commit transfers, the emulator encoding
      // its MJPEG clip): a bounded grace for the watchdog, not a thread that looks dead.
      if (s.heartbeat_ns) s.heartbeat_ns->store(now + kOpenGraceNs, std::memory_order_relaxed);
      const bool opened = tryOpen(now);
      if (s.heartbeat_ns) s.heartbeat_ns->store(monotonicNs(), std::memory_order_relaxed);
      if (!opened) continue;
      last_pair = monotonicNs();
      first_pair = true;
      unpaired_at_pair = capture_->counters().unpaired.load(std::memory_order_relaxed);
    }
    switch (capture_->wait(static_cast<int>(kPollNs / 1'000'000))) {
      case StereoCapture::Next::kPair:
        last_pair = monotonicNs();
        first_pair = false;
        unpaired_at_pair = capture_->counters().unpaired.load(std::memory_order_relaxed);
        if (pending_fault_) {
          stall_fault_ = false;
          recovered(last_pair);
        }
        deliver(s, &seq);
        break;
      case StereoCapture::Next::kTimeout:
        // Grabbers take a while for their first frame after STREAMON (signal lock, exposure).
        if (monotonicNs() - last_pair >
            (first_pair ? std::max(stall_ns, kFirstFrameNs) : stall_ns)) {
          if (stall_fault_ == false) camera_.stalls.fetch_add(1, std::memory_order_relaxed);
          stall_fault_ = true;
          const bool frames_came =
              capture_->counters().unpaired.load(std::memory_order_relaxed) > unpaired_at_pair;
          fault(
              V4l2Fault::kStall,
              frames_came
                  ? fmt::format("{} + {}: frames arrive but no pair within {:g} ms for {} ms "
                                "(eyes at different rates, or their stamps further apart)",
                                config_.camera.capture.left, config_.camera.capture.right,
                                config_.camera.capture.pair_tolerance_ns * 1e-6,
                                config_.camera.timeout_ms)
                  : fmt::format("{}: no frame for {} ms (signal lost, cable, or the grabber hung)",
                                config_.camera.capture.left, config_.camera.timeout_ms),
              monotonicNs());
          capture_->close();
        }
        break;
      case StereoCapture::Next::kFault:
        fault(capture_->fault(), capture_->faultMessage(), monotonicNs());
        capture_->close();
        break;
    }
  }
  capture_->close();
}

}  // namespace trocar
