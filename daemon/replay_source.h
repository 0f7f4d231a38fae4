#pragma once
// A recorded sequence (our EuRoC layout) as a live source: stamps are shifted onto
// CLOCK_MONOTONIC (first event = start + 20 ms) and, with `realtime`, delivered at those times;
// otherwise as fast as the odometry takes them (the source waits for a free slot rather than
// drop). Frames are decoded from PNG in the source's thread: at 1080p that is slower than 60 Hz
// on two cores, so real-time replays of 1080p drop frames (counted), and the latency
// benchmarks use the simulator's in-memory clip instead.
#include <atomic>
#include <memory>
#include <thread>
#include <vector>

#include "core/io/euroc.h"
#include "daemon/config.h"
#include "daemon/source.h"

namespace trocar {

class ReplaySource : public Source {
 public:
  /// Opens the sequence (InputError naming the file if it cannot be read; Cancelled when
  /// startupStopRequested() is set while its ground truth is read).
  explicit ReplaySource(const ReplaySourceConfig& config);
  ~ReplaySource() override;

  const SequenceCalibration& calibration() const override { return reader_->calibration(); }
  bool hasIr() const override { return reader_->hasIr(); }
  int width() const override { return calibration().rig.cam0.width; }
  int height() const override { return calibration().rig.cam0.height; }
  void start(const SourceSinks& sinks) override;
  void stop() override;
  bool finished() const override { return finished_; }
  bool groundTruth(int64_t t_ns, SE3d* T_w_c) const override;
  bool live() const override { return config_.realtime; }
  std::string describe() const override;

 private:
  void run(SourceSinks sinks);
  /// The frame of e, stamped t, into a pool slot and the frame ring (as fast as possible: waits
  /// for room; real time: drops it when the pool is full).
  enum class Delivery { kDelivered, kDropped, kStopped };
  Delivery deliverFrame(const SequenceEvent& e, int64_t t, const SourceSinks& s,
                        StereoFrame* decoded, uint64_t* seq);
  void deliverSample(const SequenceEvent& e, int64_t t, const SourceSinks& s);

  ReplaySourceConfig config_;
  std::unique_ptr<EurocReader> reader_;
  std::vector<GroundTruthSample> truth_;  ///< recorded clock
  int64_t first_stamp_ = 0;
  std::atomic<int64_t> shift_{0};  ///< output = recorded + shift
  std::thread thread_;
  std::atomic<bool> stop_{false}, finished_{false};
};

}  // namespace trocar
