#include "daemon/daemon.h"

#include <spdlog/spdlog.h>

#include <cerrno>
#include <cmath>
#include <cstdio>
#include <cstring>
#include <fstream>

#include "core/io/euroc.h"
#include "core/odometry/odometry.h"
#include "core/optimization/keyframe_optimizer.h"
#include "core/publish/igtl_clock.h"
#include "core/publish/igtl_codec.h"
#include "core/publish/igtl_server.h"
#include "core/publish/pose_shm_writer.h"
#include "core/publish/udp_publisher.h"
#include "core/rt/clock.h"
#include "core/util/error.h"
#include "daemon/realtime.h"

namespace trocar {

static_assert(kDaemonRejections == kRejectionCount, "one counter per Rejection");

namespace {
// A live frame whose gyro samples have not arrived this long after its stamp is processed
// without them (IMU loss): vision alone, reported degraded if vision fails too.
constexpr int64_t kImuWaitNs = 30'000'000;
constexpr int64_t kIdleWaitNs = 100'000'000;  // heartbeat period of idle threads
}  // namespace

Daemon::Daemon(const DaemonConfig& c) : config_(c) {
  source_ = makeSource(c.source);
  pool_ = std::make_unique<FramePool>(c.rings.frames, source_->width(), source_->height());
  frames_ = std::make_unique<FrameRing>(c.rings.frames);
  sensors_ = std::make_unique<SensorRing>(c.rings.imu);
  for (int i = 0; i < source_->boards(); ++i)
    board_rings_.push_back(std::make_unique<SensorRing>(c.rings.imu));
  OdometryOptions o = c.odometry;
  o.variant = c.variant;
  if (!source_->hasImu() && o.variant != Variant::kV2) {
    spdlog::warn("the source has no IMU boards: running vision only (V2) instead of {}",
                 toString(o.variant));
    o.variant = Variant::kV2;
  }
  variant_ = o.variant;
  if (source_->live())
    o.max_gyro_extrapolation_ns = static_cast<int64_t>(c.max_imu_extrapolation_ms * 1e6);
  odometry_ = std::make_unique<Odometry>(source_->calibration(), o);
  odometry_->expectIr(source_->hasIr());
  if (c.threads.eye_helper) odometry_->useHelper(&eye_helper_);
  // The records' buffers as the odometry reserves its own: swapping them never allocates.
  handoff_ = std::make_unique<KeyframeHandoff>(
      c.rings.keyframes,
      static_cast<size_t>(std::max({o.max_landmarks, o.stereo.max_features, 1})));
  // The optimisation needs the gyro (its bias, the intervals between keyframes) and vision.
  if (o.optimise && o.variant != Variant::kV1 && o.variant != Variant::kV2) {
    optimiser_ = std::make_unique<KeyframeOptimizer>(source_->calibration(), o.optimization);
    optimiser_sensors_ = std::make_unique<SensorRing>(c.rings.imu);
  } else if (o.optimise) {
    spdlog::warn("{}: no windowed optimisation (it needs the gyro and vision)",
                 toString(o.variant));
  }
  const PublishConfig& p = c.publish;
  if (p.shm.enabled)
    shm_ = std::make_unique<PoseShmWriter>(
        PoseShmOptions{p.shm.name, p.shm.slots, p.shm.mode, p.shm.group});
  if (p.udp.enabled && !p.udp.destinations.empty())
    udp_ = std::make_unique<UdpPublisher>(
        UdpPublisherOptions{p.udp.destinations, p.udp.multicast_ttl, p.udp.multicast_loopback,
                            p.udp.multicast_interface});
  if (p.igtl.enabled) {
    IgtlServerOptions io;
    io.bind_address = p.igtl.bind;
    io.port = p.igtl.port;
    io.allowlist = p.igtl.allowlist;
    io.max_clients = p.igtl.max_clients;
    io.client_buffer_bytes = static_cast<size_t>(p.igtl.client_buffer_kb) * 1024;
    // The kernel's send buffer as large as ours (it doubles it), not autotuned up to MBs:
    // what a client can be behind by stays ~3x client_buffer_kb (docs/openigtlink.md).
    io.socket_send_buffer_bytes = static_cast<int>(io.client_buffer_bytes);
    io.idle_timeout_ms = p.igtl.idle_timeout_s * 1000;
    igtl_ = std::make_unique<IgtlServer>(io);
  }
  udp_live_ = udp_.get();
  clock_ = std::make_unique<IgtlClock>();
  // The run's trajectory, preallocated (an hour at the camera rate unless the run is shorter).
  const double rate = source_->calibration().camera_rate_hz;
  const double secs = c.run.seconds > 0 ? c.run.seconds + 5 : 3600;
  poses_.resize(static_cast<size_t>(secs * rate));
}

Daemon::~Daemon() { stop(); }

void Daemon::start() {
  if (running_) return;
  stop_ = false;
  t_start_ = monotonicNs();
  const int64_t now = monotonicNs();
  hb_source_ = hb_odometry_ = hb_keyframes_ = hb_publisher_ = hb_matcher_ = now;
  running_ = true;
  if (config_.threads.eye_helper) eye_helper_thread_ = std::thread([this] { eyeHelperLoop(); });
  odometry_thread_ = std::thread([this] { odometryLoop(); });
  keyframe_thread_ = std::thread([this] { keyframeLoop(); });
  matcher_thread_ = std::thread([this] { matcherLoop(); });
  if (igtl_) publisher_thread_ = std::thread([this] { publisherLoop(); });
  SourceSinks s;
  s.pool = pool_.get();
  s.frames = frames_.get();
  s.sensors = sensors_.get();
  for (size_t i = 0; i < board_rings_.size(); ++i) s.boards[i] = board_rings_[i].get();
  s.doorbell = &doorbell_;
  s.heartbeat_ns = &hb_source_;
  s.priority = std::max(0, config_.threads.odometry_priority - 1);
  source_->start(s);
  spdlog::info("source: {}", source_->describe());
}

void Daemon::stop() {
  if (!running_) return;
  source_->stop();  // no more input; what is in the rings is still processed
  stop_ = true;
  doorbell_.ring();
  if (odometry_thread_.joinable()) odometry_thread_.join();
  eye_helper_.stop();  // after the odometry: it posts no more (and would run its eyes itself)
  if (eye_helper_thread_.joinable()) eye_helper_thread_.join();
  keyframe_bell_.ring();
  matcher_bell_.ring();
  if (keyframe_thread_.joinable()) keyframe_thread_.join();
  if (matcher_thread_.joinable()) matcher_thread_.join();
  if (igtl_) igtl_->wake();
  if (publisher_thread_.joinable()) publisher_thread_.join();
  if (igtl_) spdlog::info("OpenIGTLink clients: {}", igtlCounts());  // the journal's copy
  if (shm_) shm_->close();  // readers see writer_alive = 0; the name is unlinked
  running_ = false;
}

bool Daemon::finished() const { return source_->finished() && frames_->empty(); }

bool Daemon::streaming() const { return source_->up(); }

bool Daemon::healthy(int64_t max_age_ns, std::string* stale) const {
  const int64_t now = monotonicNs();
  const auto fresh = [&](const std::atomic<int64_t>& hb, const char* name) {
    if (now - hb.load(std::memory_order_relaxed) <= max_age_ns) return true;
    if (stale) *stale = name;
    return false;
  };
  return fresh(hb_source_, "source") && fresh(hb_odometry_, "odometry") &&
         fresh(hb_keyframes_, "keyframes") && fresh(hb_matcher_, "matcher") &&
         (!igtl_ || fresh(hb_publisher_, "publisher"));
}

void Daemon::publish(const OdometryEstimate& e) {
  const int st = static_cast<int>(e.status);
  if (shm_)
    shm_->publish(e.t_ns, e.T_w_c, static_cast<PoseStatus>(st), e.quality, e.p_w_trocar,
                  e.trocar_trusted);
  latency_.add(monotonicNs() - e.t_ns);  // the pose is readable in shared memory now
  // OpenIGTLink receivers get every pose once there is one (not while initialising).
  if ((udp_live_.load(std::memory_order_relaxed) || igtl_) &&
      e.status != TrackingStatus::kInitialising) {
    IgtlTransformBuffer buf;
    const size_t n =
        encodeIgtlTransform(config_.publish.device_name, clock_->toIgtl(e.t_ns), e.T_w_c, &buf);
    if (n > 0) {
      const std::span<const uint8_t> msg(buf.data(), n);
      // Dekker with reload(): announce, then load the publisher; reload() frees an old one
      // only once no publish is announced.
      in_udp_.store(true, std::memory_order_seq_cst);
      if (UdpPublisher* u = udp_live_.load(std::memory_order_seq_cst)) u->publish(msg);
      in_udp_.store(false, std::memory_order_release);
      if (igtl_) igtl_->publish(msg);
    }
  }
  const size_t k = pose_count_.load(std::memory_order_relaxed);
  if (k < poses_.size()) {
    poses_[k] = {e.t_ns, e.T_w_c, st};
    pose_count_.store(k + 1, std::memory_order_release);
  }
  status_count_[st].fetch_add(1, std::memory_order_relaxed);
  last_status_.store(st, std::memory_order_relaxed);
}

void Daemon::drainSensors(SensorRing& ring) {
  SensorMsg m;
  while (ring.try_pop(m)) {
    switch (m.kind) {
      case SensorMsg::Kind::kImu:
        odometry_->addImu(m.imu);
        if (optimiser_sensors_) optimiser_sensors_->try_push(m);  // dropped: counted
        break;
      case SensorMsg::Kind::kMag:
        odometry_->addMag(m.mag);
        if (optimiser_sensors_) optimiser_sensors_->try_push(m);
        break;
      case SensorMsg::Kind::kIr:
        odometry_->addIr(m.ir);
        break;
    }
  }
}

bool Daemon::sensorsEmpty() const {
  if (!sensors_->empty()) return false;
  for (const auto& r : board_rings_)
    if (!r->empty()) return false;
  return true;
}

// The odometry's second eye: as real-time as the odometry itself, else it is late for every
// frame and the odometry tracks both eyes anyway (counted: eyes_taken_back).
void Daemon::eyeHelperLoop() {
  const ThreadConfig& tc = config_.threads;
  std::string why;
  // What the odometry thread could not get either is its warning; a pin of the helper's own
  // that failed is this one's.
  if ((tc.odometry_priority > 0 || tc.eye_helper_cpu >= 0) &&
      !makeCurrentThreadRealtime(tc.odometry_priority, tc.eye_helper_cpu, &why)) {
    if (tc.eye_helper_cpu >= 0)
      spdlog::warn("eye helper thread: {}; running with normal scheduling", why);
    else
      spdlog::debug("eye helper thread: {}; running with normal scheduling", why);
  }
  eye_helper_.serve();
}

void Daemon::odometryLoop() {
  const ThreadConfig& tc = config_.threads;
  std::string why;
  if ((tc.odometry_priority > 0 || tc.odometry_cpu >= 0) &&
      !makeCurrentThreadRealtime(tc.odometry_priority, tc.odometry_cpu, &why))
    spdlog::warn("odometry thread: {}; running with normal scheduling", why);
  bool have = false;
  FramePool::Index idx = 0;
  for (;;) {
    const uint32_t bell = doorbell_.value();
    hb_odometry_.store(monotonicNs(), std::memory_order_relaxed);
    // Samples first: a frame needs the gyro up to its stamp.
    drainSensors(*sensors_);
    for (auto& r : board_rings_) drainSensors(*r);
    applyCorrection();  // between two frames
    if (!have) have = frames_->try_pop(idx);
    if (have) {
      const StereoFrame& f = pool_->frame(idx);
      const bool ready = odometry_->ready(f.t_ns);
      const bool give_up =
          stop_ || source_->finished() || (source_->live() && monotonicNs() - f.t_ns > kImuWaitNs);
      if (ready || give_up) {
        if (!ready) without_imu_.fetch_add(1, std::memory_order_relaxed);
        const int64_t t_begin = monotonicNs();
        const OdometryEstimate e = odometry_->track(f);
        step_.add(monotonicNs() - t_begin);
        before_step_.add(t_begin - f.t_ns);
        rejection_count_[static_cast<int>(e.rejection)].fetch_add(1, std::memory_order_relaxed);
        publish(e);
        // the keyframe's stereo matching runs on the matcher thread
        if (e.keyframe) matcher_bell_.ring();
        handOffKeyframe();
        pool_->release(idx);
        have = false;
        processed_.fetch_add(1, std::memory_order_relaxed);
        continue;
      }
    }
    if (stop_ && !have && frames_->empty() && sensorsEmpty()) break;
    // Sleep until a producer rings; briefly while a frame waits for its gyro samples.
    doorbell_.wait(bell, have ? 2'000'000 : kIdleWaitNs);
  }
  drained_ = true;
}

// A keyframe's record is complete once its stereo points are merged (a frame or more after
// the keyframe): swapped into a free record of the hand-off, never copied.
void Daemon::handOffKeyframe() {
  if (!odometry_->keyframeRecordReady()) return;
  uint32_t i = 0;
  KeyframeRecord* slot = handoff_->acquire(&i);
  if (!slot) return;  // every record in use: dropped, counted; the odometry goes on
  odometry_->takeKeyframeRecord(slot);
  handoff_->send(i);
  keyframe_bell_.ring();
}

void Daemon::applyCorrection() {
  const MapCorrection* c = corrections_.take();
  CorrectionApplied a;
  if (!c || !odometry_->applyCorrection(*c, &a)) return;
  corrections_applied_.fetch_add(1, std::memory_order_relaxed);
  if (a.translation_mm > largest_mm_.load(std::memory_order_relaxed))
    largest_mm_.store(a.translation_mm, std::memory_order_relaxed);
  if (a.rotation_deg > largest_deg_.load(std::memory_order_relaxed))
    largest_deg_.store(a.rotation_deg, std::memory_order_relaxed);
}

void Daemon::matcherLoop() {
  // Normal scheduling: new landmarks should not wait behind background work.
  for (;;) {
    const uint32_t bell = matcher_bell_.value();
    hb_matcher_.store(monotonicNs(), std::memory_order_relaxed);
    odometry_->runKeyframeJob();
    if (drained_) break;
    matcher_bell_.wait(bell, kIdleWaitNs);
  }
}

void Daemon::keyframeLoop() {
  std::string why;
  if (!makeCurrentThreadBackground(config_.threads.background_nice, &why))
    spdlog::warn("keyframe thread: {}", why);
  for (;;) {
    const uint32_t bell = keyframe_bell_.value();
    hb_keyframes_.store(monotonicNs(), std::memory_order_relaxed);
    SensorMsg m;
    uint32_t i = 0;
    for (;;) {
      // The samples first: a keyframe's window needs the gyro up to it.
      while (optimiser_sensors_ && optimiser_sensors_->try_pop(m))
        m.kind == SensorMsg::Kind::kImu ? optimiser_->addImu(m.imu) : optimiser_->addMag(m.mag);
      const KeyframeRecord* k = handoff_->receive(&i);
      if (!k) break;
      kf_received_.fetch_add(1, std::memory_order_relaxed);
      if (optimiser_) optimise(*k);
      handoff_->release(i);
      // A window takes tens of ms; several queued ones must not look like a hung thread.
      hb_keyframes_.store(monotonicNs(), std::memory_order_relaxed);
    }
    if (drained_ && handoff_->empty()) break;
    keyframe_bell_.wait(bell, kIdleWaitNs);
  }
}

void Daemon::optimise(const KeyframeRecord& k) {
  const uint64_t before = optimiser_->stats().windows;
  const bool solved = optimiser_->process(k, &corrections_.back());
  if (optimiser_->stats().windows == before) return;  // no window was due
  windows_.fetch_add(1, std::memory_order_relaxed);
  solve_.add(static_cast<int64_t>(optimiser_->lastResult().solve_ms * 1e6));
  if (!solved) {
    // Logged once per reason: a window that does not converge is discarded, not retried.
    static thread_local std::string last;
    if (optimiser_->stats().last_why != last)
      spdlog::warn("windowed optimisation: window discarded ({}); the odometry goes on uncorrected",
                   last = optimiser_->stats().last_why);
    return;
  }
  corrections_.publish();
  windows_solved_.fetch_add(1, std::memory_order_relaxed);
  std::lock_guard<std::mutex> lock(bias_mutex_);
  bias_ = optimiser_->builder().bias();
}

void Daemon::publisherLoop() {
  std::string why;
  if (!makeCurrentThreadBackground(config_.threads.background_nice, &why))
    spdlog::warn("publisher thread: {}", why);
  while (!drained_) {
    hb_publisher_.store(monotonicNs(), std::memory_order_relaxed);
    igtl_->service(100);
  }
  igtl_->service(0);  // the last poses
}

DaemonStats Daemon::stats() const {
  DaemonStats s;
  const SourceCounters& sc = source_->counters();
  s.frames_delivered = sc.frames.load();
  s.frames_no_slot = sc.frames_no_slot.load();
  s.frames_dropped_ring = frames_->dropped();
  s.frames_processed = processed_.load();
  s.sensors_delivered = sc.sensors.load();
  s.sensors_dropped = sc.sensors_dropped.load();
  s.keyframes_sent = handoff_->sent();
  s.keyframes_dropped = handoff_->dropped();
  s.keyframes_received = kf_received_.load();
  s.optimising = optimiser_ != nullptr;
  s.windows = windows_.load();
  s.windows_solved = windows_solved_.load();
  s.windows_discarded = s.windows - s.windows_solved;
  s.solve_median_ms = solve_.quantileMs(0.5);
  s.solve_p99_ms = solve_.quantileMs(0.99);
  s.solve_max_ms = solve_.maxMs();
  s.corrections_applied = corrections_applied_.load();
  s.largest_correction_mm = largest_mm_.load();
  s.largest_correction_deg = largest_deg_.load();
  if (optimiser_sensors_) s.optimiser_samples_dropped = optimiser_sensors_->dropped();
  {
    std::lock_guard<std::mutex> lock(bias_mutex_);
    s.gyro_bias = bias_;
  }
  s.eyes_on_helper = eye_helper_.served();
  s.eyes_taken_back = eye_helper_.takenBack();
  s.processed_without_imu = without_imu_.load();
  for (int i = 0; i < 4; ++i) s.status[i] = status_count_[i].load();
  s.last_status = last_status_.load();
  if (shm_) s.shm_published = shm_->published();
  if (udp_) {  // (the current publisher's counters; reload() starts new ones)
    for (size_t i = 0; i < udp_->destinationCount(); ++i) {
      const auto c = udp_->counters(i);
      s.udp_sent += c.sent;
      s.udp_errors += c.errors;
    }
  }
  if (igtl_) {
    const auto c = igtl_->counters();
    s.igtl_published = c.published;
    s.igtl_queue_full = c.queue_full;
    s.igtl_clients = static_cast<uint64_t>(c.clients);
    s.igtl_refused = c.refused_allowlist + c.refused_limit;
    s.igtl_dropped = c.dropped_slow + c.dropped_stalled + c.dropped_idle;
    s.igtl_port = igtl_->port();
  }
  s.latency_median_ms = latency_.quantileMs(0.5);
  s.latency_p99_ms = latency_.quantileMs(0.99);
  s.latency_max_ms = latency_.maxMs();
  s.step_median_ms = step_.quantileMs(0.5);
  s.step_p99_ms = step_.quantileMs(0.99);
  s.step_max_ms = step_.maxMs();
  s.before_step_median_ms = before_step_.quantileMs(0.5);
  s.before_step_p99_ms = before_step_.quantileMs(0.99);
  for (int i = 0; i < kDaemonRejections; ++i) s.rejections[i] = rejection_count_[i].load();
  const int64_t now = monotonicNs();
  s.seconds = t_start_ ? (now - t_start_) * 1e-9 : 0;
  // Rate over the interval since the previous call (at least 0.5 s).
  const int64_t t_prev = rate_t_.load();
  if (t_prev == 0) {
    rate_t_ = now;
    rate_n_ = s.frames_processed;
  } else if (now - t_prev >= 500'000'000) {
    rate_hz_ = (s.frames_processed - rate_n_.load()) / ((now - t_prev) * 1e-9);
    rate_t_ = now;
    rate_n_ = s.frames_processed;
  }
  s.rate_hz = rate_hz_.load();
  return s;
}

std::string Daemon::statusLine() const {
  const DaemonStats s = stats();
  static const char* names[] = {"initialising", "tracking", "degraded", "lost"};
  char buf[320];
  const int n =
      std::snprintf(buf, sizeof(buf),
                    "%s, %.1f Hz, latency p50 %.1f p99 %.1f ms, drops: frames %llu, samples %llu, "
                    "igtl clients %llu (refused %llu, dropped %llu)",
                    s.frames_processed ? names[s.last_status] : "waiting for frames", s.rate_hz,
                    s.latency_median_ms, s.latency_p99_ms,
                    static_cast<unsigned long long>(s.frames_dropped_ring + s.frames_no_slot),
                    static_cast<unsigned long long>(s.sensors_dropped),
                    static_cast<unsigned long long>(s.igtl_clients),
                    static_cast<unsigned long long>(s.igtl_refused),
                    static_cast<unsigned long long>(s.igtl_dropped));
  std::string line(buf, static_cast<size_t>(std::clamp(n, 0, static_cast<int>(sizeof(buf)) - 1)));
  if (!source_->hasImu()) line += ", vision only (no IMU)";
  const std::string h = source_->health();
  if (!h.empty()) line += "; " + h;
  return line;
}

std::string Daemon::igtlSummary() const {
  return igtl_ ? "  igtl clients   " + igtlCounts() + "\n" : "";
}

std::string Daemon::igtlCounts() const {
  const IgtlServer::Counters c = igtl_->counters();
  const auto u = [](uint64_t v) { return static_cast<unsigned long long>(v); };
  char buf[256];
  const int n =
      std::snprintf(buf, sizeof(buf),
                    "accepted %llu, refused %llu (allowlist %llu, limit %llu), dropped %llu "
                    "(slow %llu, stalled %llu, silent %llu)",
                    u(c.accepted), u(c.refused_allowlist + c.refused_limit), u(c.refused_allowlist),
                    u(c.refused_limit), u(c.dropped_slow + c.dropped_stalled + c.dropped_idle),
                    u(c.dropped_slow), u(c.dropped_stalled), u(c.dropped_idle));
  return std::string(buf, static_cast<size_t>(std::clamp(n, 0, static_cast<int>(sizeof(buf)) - 1)));
}

DaemonAccuracy Daemon::accuracy() const {
  DaemonAccuracy a;
  double se = 0, sr = 0;
  const size_t n = pose_count_.load(std::memory_order_acquire);
  // Vision alone (no IMU, no IR tracker) has no absolute frame: its world is where it started.
  // Compare it after aligning its first pose with the truth of that frame.
  a.aligned_first_pose = !source_->hasImu() && !source_->hasIr();
  SE3d T_align;
  bool have_align = !a.aligned_first_pose;
  for (size_t i = 0; i < n; ++i) {
    const PoseRecord& p = poses_[i];
    if (p.status == static_cast<int>(TrackingStatus::kInitialising)) continue;
    SE3d truth;
    if (!source_->groundTruth(p.t_ns, &truth)) continue;
    if (!have_align) {
      T_align = truth * p.T_w_c.inverse();
      have_align = true;
    }
    const SE3d est = a.aligned_first_pose ? T_align * p.T_w_c : p.T_w_c;
    const double e = (est.translation() - truth.translation()).norm() * 1e3;
    se += e * e;
    sr += std::pow(ominus(truth.so3(), est.so3()).norm() * 180 / M_PI, 2);
    ++a.poses;
    if (p.status == static_cast<int>(TrackingStatus::kTracking)) {
      ++a.tracked;
      a.max_tracking_err_mm = std::max(a.max_tracking_err_mm, e);
    }
  }
  if (a.poses) {
    a.ate_rmse_mm = std::sqrt(se / a.poses);
    a.rot_rmse_deg = std::sqrt(sr / a.poses);
  }
  return a;
}

bool Daemon::writeTrajectory(const std::string& path) const {
  const size_t n = pose_count_.load(std::memory_order_acquire);
  const std::string partial = path + ".partial";
  // Every failure removes the .partial: nothing that looks like a trajectory is left.
  const auto fail = [&](const std::string& why) {
    std::remove(partial.c_str());
    throw InputError(path + ": " + why);
  };
  std::ofstream out(partial);
  if (!out) fail(std::string("cannot write ") + partial + " (" + std::strerror(errno) + ")");
  out << "# trocard: T_w_c0, t[s] tx ty tz qx qy qz qw\n";
  size_t written = 0;
  for (size_t i = 0; i < n; ++i) {
    if (poses_[i].status == static_cast<int>(TrackingStatus::kInitialising)) continue;
    out << tumLine(poses_[i].t_ns, poses_[i].T_w_c);
    ++written;
  }
  out.close();
  if (!out) fail("write failed");
  if (std::rename(partial.c_str(), path.c_str()) != 0)
    fail("cannot move " + partial + " into place (" + std::strerror(errno) + ")");
  return written > 0;
}

std::vector<std::string> Daemon::reload(const DaemonConfig& fresh) {
  std::vector<std::string> restart = reloadableDiff(config_, fresh);
  config_.log_level = fresh.log_level;
  spdlog::set_level(spdlog::level::from_str(fresh.log_level));
  const UdpPublishConfig& u = fresh.publish.udp;
  if (u.destinations != config_.publish.udp.destinations) {
    // Built (and validated) before the swap: a bad destination keeps the running ones.
    std::unique_ptr<UdpPublisher> next;
    if (u.enabled && !u.destinations.empty())
      next = std::make_unique<UdpPublisher>(UdpPublisherOptions{
          u.destinations, u.multicast_ttl, u.multicast_loopback, u.multicast_interface});
    udp_live_.store(next.get(), std::memory_order_seq_cst);
    while (in_udp_.load(std::memory_order_seq_cst)) std::this_thread::yield();
    udp_ = std::move(next);  // the old publisher is no longer in use
    config_.publish.udp.destinations = u.destinations;
    spdlog::info("SIGHUP: UDP destinations now {}", u.destinations.size());
  }
  if (igtl_ && fresh.publish.igtl.allowlist != config_.publish.igtl.allowlist) {
    igtl_->setAllowlist(fresh.publish.igtl.allowlist);
    config_.publish.igtl.allowlist = fresh.publish.igtl.allowlist;
    spdlog::info("SIGHUP: OpenIGTLink allowlist replaced");
  }
  clock_->resample();  // the wall clock may have been stepped (NTP)
  return restart;
}

}  // namespace trocar
