#include "daemon/live_imus.h"

#include <fmt/format.h>
#include <spdlog/spdlog.h>

#include <cmath>

#include "drivers/metamotion/ble_link.h"
#include "drivers/metamotion/board_emulator.h"
#include "drivers/metamotion/emulated_link.h"
#include "drivers/metamotion/metamotion_board.h"
#include "drivers/metamotion/sim_board_feed.h"
#include "drivers/metamotion/usb_link.h"
#include "drivers/v4l2/v4l2_emulator.h"

namespace trocar {

/// A board's samples into its ring (the board's thread is the ring's only producer).
struct BoardRingSink final : BoardSampleSink {
  SensorRing* ring = nullptr;
  Doorbell* doorbell = nullptr;
  SourceCounters* counters = nullptr;

  void push(const SensorMsg& m) {
    if (ring->try_push(m)) {
      counters->sensors.fetch_add(1, std::memory_order_relaxed);
      pushed = true;
    } else {
      counters->sensors_dropped.fetch_add(1, std::memory_order_relaxed);
    }
  }
  void flush() override {  // one wake-up (a futex syscall) per notification, not per sample
    if (pushed) doorbell->ring();
    pushed = false;
  }
  bool pushed = false;
  void imu(const ImuSample& s, int64_t) override {
    SensorMsg m;
    m.kind = SensorMsg::Kind::kImu;
    m.imu = s;
    push(m);
  }
  void mag(const MagSample& s, int64_t) override {
    SensorMsg m;
    m.kind = SensorMsg::Kind::kMag;
    m.mag = s;
    push(m);
  }
};

namespace {

std::shared_ptr<EmulatedBoard> emulatedBoard(const LiveSourceConfig& c, int i,
                                             std::shared_ptr<const SimSensorClip> world,
                                             const V4l2Emulator* emu) {
  const StereoCaptureConfig& k = c.camera.capture;
  // The clip's first frame is shown at the rig's start + one period, stamped mid-exposure.
  const int64_t first = std::llround(1e9 / k.fps - 0.5 * c.emulator.exposure_ms * 1e6);
  auto feed = simBoardFeed(std::move(world), i, [emu, first] {
    const int64_t t0 = emu->rigStartNs();
    return t0 == 0 ? int64_t{0} : t0 + first;
  });
  EmulatedBoardSpec spec;
  spec.mac = fmt::format("C8:4B:00:00:00:{:02X}", i + 1);
  spec.name = c.imus[static_cast<size_t>(i)].address;
  DeliverySpec d;
  d.interval_ns = std::llround(c.emulator.board_interval_ms * 1e6);
  d.jitter_ns = std::llround(c.emulator.board_jitter_us * 1e3);
  d.stall_per_s = c.emulator.board_stalls_per_min / 60.0;
  d.seed = static_cast<uint64_t>(i) + 1;
  auto board = std::make_shared<MetaWearBoardEmulator>(spec, std::move(feed), d);
  return std::make_shared<EmulatedBoard>(std::move(board), "emulator:" + spec.name);
}

LinkFactory linkFactory(const LiveImuConfig& b, std::shared_ptr<EmulatedBoard> emulated,
                        const std::atomic<bool>* stopping) {
  switch (b.transport) {
    case LiveImuConfig::Transport::kBle: {
      BleLinkOptions o;
      o.address = b.address;
      o.adapter = b.adapter;
      o.scan_timeout_ms = b.scan_timeout_ms;
      o.cancel = stopping;
      return [o] { return connectBle(o); };
    }
    case LiveImuConfig::Transport::kUsb: {
      UsbLinkOptions o;
      o.device = b.address;
      return [o] { return connectUsb(o); };
    }
    case LiveImuConfig::Transport::kEmulator:
      return [emulated] { return emulated->connect(); };
  }
  return {};
}

}  // namespace

LiveImus::LiveImus(const LiveSourceConfig& c, std::shared_ptr<const SimSensorClip> world,
                   const V4l2Emulator* emulator) {
  for (size_t i = 0; i < c.imus.size(); ++i) {
    const LiveImuConfig& b = c.imus[i];
    std::shared_ptr<EmulatedBoard> e;
    if (b.transport == LiveImuConfig::Transport::kEmulator)
      e = emulatedBoard(c, static_cast<int>(i), world, emulator);
    MetaMotionBoardConfig bc;
    bc.name = b.name;
    bc.imu = static_cast<int>(i);
    bc.stream = b.stream;
    boards_.push_back(std::make_unique<MetaMotionBoard>(bc, linkFactory(b, e, &stopping_)));
    emulated_.push_back(std::move(e));
    usb_.push_back(b.transport == LiveImuConfig::Transport::kUsb);
    sinks_.push_back(std::make_unique<BoardRingSink>());
  }
}

LiveImus::~LiveImus() { stop(); }

void LiveImus::start(SensorRing* const* rings, Doorbell* doorbell, SourceCounters* counters) {
  stopping_ = false;
  std::vector<MetaMotionBoard*> usb;
  for (size_t i = 0; i < boards_.size(); ++i) {
    sinks_[i]->ring = rings[i];
    sinks_[i]->doorbell = doorbell;
    sinks_[i]->counters = counters;
    boards_[i]->start(sinks_[i].get());
    if (usb_[i]) usb.push_back(boards_[i].get());
  }
  if (!usb.empty()) {
    hotplug_ = std::make_unique<UsbHotplugWatcher>([usb] {
      for (MetaMotionBoard* b : usb) b->wake();
    });
    if (!hotplug_->active())
      spdlog::info("USB boards: {}; a re-plugged board is found on its reconnect back-off",
                   hotplug_->why());
  }
}

void LiveImus::stop() {
  stopping_ = true;
  hotplug_.reset();
  for (auto& b : boards_) b->stop();
}

std::string LiveImus::health() const {
  std::string s;
  for (const auto& b : boards_) {
    const std::string h = b->health();
    if (!h.empty()) s += (s.empty() ? "" : "; ") + h;
  }
  return s;
}

std::string LiveImus::summary() const {
  std::string s;
  for (const auto& b : boards_) s += "  imu            " + b->summary() + "\n";
  return s;
}

}  // namespace trocar
