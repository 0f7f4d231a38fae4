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
  FramePool pool(8, source->width(), source->height());
  FrameRing frames(8);
  SensorRing sensors(8192);
  std::vector<std::unique_ptr<SensorRing>> boards;  // live MetaMotion boards: a ring each
  Doorbell bell;
  std::atomic<int64_t> heartbeat{0};
  SourceSinks sinks;
  sinks.pool = &pool;
  sinks.frames = &frames;
  sinks.sensors = &sensors;
  for (int i = 0; i < source->boards(); ++i) {
    boards.push_back(std::make_unique<SensorRing>(8192));
    sinks.boards[static_cast<size_t>(i)] = boards.back().get();
  }
  sinks.doorbell = &bell;
  sinks.heartbeat_ns = &heartbeat;
  source->start(sinks);
  std::signal(SIGINT, onSignal);
  std::signal(SIGTERM, onSignal);
  const int64_t t_end = monotonicNs() + static_cast<int64_t>(seconds * 1e9);
  uint64_t written = 0, samples = 0;
  const auto drainRing = [&](SensorRing& ring) {
    SensorMsg m;
    while (ring.try_pop(m)) {
      ++samples;
      if (m.kind == SensorMsg::Kind::kImu) writer.addImu(m.imu);
      if (m.kind == SensorMsg::Kind::kMag) writer.addMag(m.mag);
      if (m.kind == SensorMsg::Kind::kIr) writer.addIr(m.ir);
    }
  };
  const auto sensorsEmpty = [&] {
    for (const auto& r : boards)
      if (!r->empty()) return false;
    return sensors.empty();
  };
  const auto drain = [&] {
    drainRing(sensors);
    for (auto& r : boards) drainRing(*r);
    // One frame per call: writing one takes longer than the camera period, so a loop until the
    // ring is empty would never end; the ring drops the oldest meanwhile (counted).
    FramePool::Index i;
    if (frames.try_pop(i)) {
      const StereoFrame& f = pool.frame(i);
      writer.addFrame(f);
      SE3d T_w_c;
      if (source->groundTruth(f.t_ns, &T_w_c)) {
        GroundTruthSample g;
        g.t_ns = f.t_ns;
        g.T_w_c0 = T_w_c;
        if (!source->calibration().imus.empty())
          g.T_w_i0 = T_w_c * source->calibration().imus[0].T_c_i;
        writer.addGroundTruth(g);
      }
      pool.release(i);
      ++written;
    }
  };
  while (!g_stop && monotonicNs() < t_end && !source->finished()) {
    const uint32_t seen = bell.value();
    drain();
    bell.wait(seen, 50'000'000);
  }
  source->stop();
  while (!frames.empty() || !sensorsEmpty()) drain();
  writer.commit();
  const SourceCounters& c = source->counters();
  std::printf(
      "recorded %s: %llu frames (%llu dropped: the writer fell behind), %llu samples "
      "(%llu dropped)\n",
      a.get("out").c_str(), static_cast<unsigned long long>(written),
      static_cast<unsigned long long>(frames.dropped() + c.frames_no_slot.load()),
      static_cast<unsigned long long>(samples),
      static_cast<unsigned long long>(c.sensors_dropped.load()));
  return 0;
}

}  // namespace trocar::cli
