#pragma once
// The live source's MetaMotion boards (source.live.imus): one MetaMotionBoard each, on its own
// thread, delivering into its own sensor ring (each ring keeps exactly one producer). Board i
// is the calibration's IMU i. BLE boards connect through BlueZ, USB boards through their tty,
// "emulator" boards are in-process look-alikes living in the emulated camera's world (the
// simulator's samples of the same clip, on the same rig clock). A board that drops out is
// reconnected by its thread; health() names it and how long it has been missing.
#include <atomic>
#include <memory>
#include <string>
#include <vector>

#include "daemon/config.h"
#include "daemon/source.h"

namespace trocar {

class EmulatedBoard;
class MetaMotionBoard;
class SimSensorClip;
class UsbHotplugWatcher;
class V4l2Emulator;
struct BoardRingSink;

class LiveImus {
 public:
  /// `world` and `emulator`: the emulated camera's, for emulated boards (else null).
  LiveImus(const LiveSourceConfig& config, std::shared_ptr<const SimSensorClip> world,
           const V4l2Emulator* emulator);
  ~LiveImus();

  int count() const { return static_cast<int>(boards_.size()); }
  /// Starts every board's thread, board i pushing into rings[i].
  void start(SensorRing* const* rings, Doorbell* doorbell, SourceCounters* counters);
  void stop();
  /// "imu1: disconnected: ... (3.2 s)" for every missing board, "; "-joined; "" when all stream.
  std::string health() const;
  /// One summary line per board.
  std::string summary() const;
  const MetaMotionBoard& board(int i) const { return *boards_[static_cast<size_t>(i)]; }
  /// The look-alike behind an emulated board (tests drop its connection), or null.
  EmulatedBoard* emulated(int i) { return emulated_[static_cast<size_t>(i)].get(); }

 private:
  std::vector<std::unique_ptr<MetaMotionBoard>> boards_;
  std::vector<std::shared_ptr<EmulatedBoard>> emulated_;
  std::vector<bool> usb_;
  std::vector<std::unique_ptr<BoardRingSink>> sinks_;
  std::unique_ptr<UsbHotplugWatcher> hotplug_;  ///< with USB boards: wakes them on arrival
  /// Set by stop() before the boards' threads are joined: a BLE scan or connection under way
  /// gives up (a missing board is scanned for up to scan_timeout_ms, 10 s by default).
  std::atomic<bool> stopping_{false};
};

}  // namespace trocar
