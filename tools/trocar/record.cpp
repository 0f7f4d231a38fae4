// trocar record: the daemon's live inputs (the configured source: the live simulator, a
// recording, or the V4L2 rig; IMU boards with their driver) written as a sequence in our EuRoC
// layout, for replay, for other VIO systems, or to file a bug with. Everything the source delivers
// is written; PNG encoding that cannot keep up drops frames (counted, never samples).
#include <csignal>
#include <cstdio>
#include <memory>
#include <vector>
#include <thread>

#include "core/io/euroc.h"
#include "core/rt/clock.h"
#include "core/util/error.h"
#include "daemon/config.h"
#include "daemon/source.h"
#include "tools/trocar/args.h"
#include "tools/trocar/commands.h"

namespace trocar::cli {

namespace {

volatile std::sig_atomic_t g_stop = 0;
void onSignal(int) { g_stop = 1; }

constexpr const char* kUsage =
    "usage: trocar record --out DIR [--config FILE] [--seconds S] [--force]\n\n"
    "Runs trocard's configured source (without --config: the built-in live simulator) and\n"
    "writes what it delivers — stereo frames, IMU, magnetometer, IR poses, and the ground\n"
    "truth when the source knows it — as a sequence in our EuRoC layout (DIR.partial until\n"
    "complete). Stops after S seconds (default 10) or on Ctrl-C.\n";

// The rings a source fills, as trocard's wiring has them, and the writer they drain into.
class Recorder {
 public:
  Recorder(Source& source, EurocWriter& writer)
      : source_(source), writer_(writer), pool_(8, source.width(), source.height()) {
    sinks_.pool = &pool_;
    sinks_.frames = &frames_;
    sinks_.sensors = &sensors_;
    for (int i = 0; i < source.boards(); ++i) {  // live MetaMotion boards: a ring each
      boards_.push_back(std::make_unique<SensorRing>(8192));
      sinks_.boards[static_cast<size_t>(i)] = boards_.back().get();
    }
    sinks_.doorbell = &bell_;
    sinks_.heartbeat_ns = &heartbeat_;
  }

  /// Runs the source until t_end, Ctrl-C or its end, then writes what is left.
  void run(int64_t t_end) {
    source_.start(sinks_);
    std::signal(SIGINT, onSignal);
    std::signal(SIGTERM, onSignal);
    while (!g_stop && monotonicNs() < t_end && !source_.finished()) {
      const uint32_t seen = bell_.value();
      drain();
      bell_.wait(seen, 50'000'000);
    }
    source_.stop();
    while (!frames_.empty() || !sensorsEmpty()) drain();
  }
  uint64_t written() const { return written_; }
  uint64_t samples() const { return samples_; }
  uint64_t framesDropped() const { return frames_.dropped(); }

 private:
  void drainRing(SensorRing& ring) {
    SensorMsg m;
    while (ring.try_pop(m)) {
      ++samples_;
      if (m.kind == SensorMsg::Kind::kImu) writer_.addImu(m.imu);
      if (m.kind == SensorMsg::Kind::kMag) writer_.addMag(m.mag);
      if (m.kind == SensorMsg::Kind::kIr) writer_.addIr(m.ir);
    }
  }
  bool sensorsEmpty() const {
    for (const auto& r : boards_)
      if (!r->empty()) return false;
    return sensors_.empty();
  }
  // The samples, and one frame per call: writing one takes longer than the camera period, so a
  // loop until the ring is empty would never end; the ring drops the oldest meanwhile (counted).
  void drain() {
    drainRing(sensors_);
    for (auto& r : boards_) drainRing(*r);
    FramePool::Index i;
    if (!frames_.try_pop(i)) return;
    const StereoFrame& f = pool_.frame(i);
    writer_.addFrame(f);
    SE3d T_w_c;
    if (source_.groundTruth(f.t_ns, &T_w_c)) {
      GroundTruthSample g;
      g.t_ns = f.t_ns;
      g.T_w_c0 = T_w_c;
      if (!source_.calibration().imus.empty())
        g.T_w_i0 = T_w_c * source_.calibration().imus[0].T_c_i;
      writer_.addGroundTruth(g);
    }
    pool_.release(i);
    ++written_;
  }

  Source& source_;
  EurocWriter& writer_;
  FramePool pool_;
  FrameRing frames_{8};
  SensorRing sensors_{8192};
  std::vector<std::unique_ptr<SensorRing>> boards_;
  Doorbell bell_;
  std::atomic<int64_t> heartbeat_{0};
  SourceSinks sinks_;
  uint64_t written_ = 0, samples_ = 0;
};

}  // namespace

int record(int argc, char** argv) {
  const Args a(argc, argv, 2, {"out", "config", "seconds"}, {"force", "help"});
  if (a.has("help")) {
    std::fputs(kUsage, stdout);
    return 0;
  }
  if (!a.positional().empty()) throw InputError("unexpected argument '" + a.positional()[0] + "'");
  if (!a.has("out")) throw InputError("--out DIR is required");
  const double seconds = a.number("seconds", 10.0);
  if (!(seconds > 0)) throw InputError("--seconds: must be positive");
  DaemonConfig config;
  if (a.has("config")) {
    try {
      config = loadDaemonConfig(a.get("config"));
    } catch (const ConfigError& e) {
      throw InputError(e.what());
    }
  }
  const std::unique_ptr<Source> source = makeSource(config.source);
  EurocWriter writer(a.get("out"), source->calibration(), a.has("force"));
  Recorder recorder(*source, writer);
  recorder.run(monotonicNs() + static_cast<int64_t>(seconds * 1e9));
  writer.commit();
  const SourceCounters& c = source->counters();
  std::printf(
      "recorded %s: %llu frames (%llu dropped: the writer fell behind), %llu samples "
      "(%llu dropped)\n",
      a.get("out").c_str(), static_cast<unsigned long long>(recorder.written()),
      static_cast<unsigned long long>(recorder.framesDropped() + c.frames_no_slot.load()),
      static_cast<unsigned long long>(recorder.samples()),
      static_cast<unsigned long long>(c.sensors_dropped.load()));
  return 0;
}

}  // namespace trocar::cli
