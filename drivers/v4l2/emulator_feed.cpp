#include "drivers/v4l2/emulator_feed.h"

#include <spdlog/spdlog.h>

#include <algorithm>
#include <cstdlib>

#include "core/io/euroc.h"
#include "core/sim/simulator.h"
#include "core/util/error.h"

namespace trocar {
namespace {

class SimulatorFeed final : public EmulatorFeed {
 public:
  SimulatorFeed(SimClip clip, std::string name) : clip_(std::move(clip)), name_(std::move(name)) {}
  const SequenceCalibration& calibration() const override { return clip_.calib; }
  int64_t indexAt(int64_t k) const override { return pingPongIndex(k, frames()); }
  const StereoFrame& frame(int64_t i) const override {
    return clip_.frames[static_cast<size_t>(i)];
  }
  int64_t frames() const override { return static_cast<int64_t>(clip_.frames.size()); }
  bool truth(int64_t i, SE3d* T_w_c) const override {
    *T_w_c = clip_.sim->T_w_c(clip_.tau[static_cast<size_t>(i)]);
    return true;
  }
  std::string describe() const override {
    return "simulator '" + name_ + "', " + std::to_string(frames()) +
           "-frame clip played back and forth";
  }

 private:
  SimClip clip_;
  std::string name_;
};

class SequenceFeed final : public EmulatorFeed {
 public:
  SequenceFeed(const std::string& dir, const std::atomic<bool>* cancel) : dir_(dir) {
    EurocReader reader(dir);
    calib_ = reader.calibration();
    SequenceEvent e;
    while (reader.next(&e)) {
      if (e.kind != SequenceEvent::Kind::kFrame) continue;
      if (cancelRequested(cancel)) throw Cancelled("loading " + dir + " abandoned");
      frames_.emplace_back();
      reader.loadFrame(e, &frames_.back());
      frames_.back().t_ns = e.t_ns;
    }
    if (frames_.empty()) throw InputError(dir + ": the sequence has no frames");
    GroundTruthSample g;
    while (reader.nextGroundTruth(&g)) truth_.push_back(g);
    spdlog::info("emulator: loaded {} stereo frames of {}", frames_.size(), dir);
  }
  const SequenceCalibration& calibration() const override { return calib_; }
  int64_t indexAt(int64_t k) const override { return k < frames() ? k : -1; }
  const StereoFrame& frame(int64_t i) const override { return frames_[static_cast<size_t>(i)]; }
  int64_t frames() const override { return static_cast<int64_t>(frames_.size()); }
  bool truth(int64_t i, SE3d* T_w_c) const override {
    const int64_t t = frames_[static_cast<size_t>(i)].t_ns;
    const auto it =
        std::lower_bound(truth_.begin(), truth_.end(), t,
                         [](const GroundTruthSample& s, int64_t v) { return s.t_ns < v; });
    if (truth_.empty()) return false;
    auto best = it == truth_.end() ? std::prev(it) : it;
    if (best != truth_.begin() &&
        std::llabs(std::prev(best)->t_ns - t) < std::llabs(best->t_ns - t))
      --best;
    if (std::llabs(best->t_ns - t) > 3'000'000) return false;  // no truth within 3 ms
    *T_w_c = best->T_w_c0;
    return true;
  }
  std::string describe() const override {
    return "sequence " + dir_ + " (" + std::to_string(frames()) + " frames, played once)";
  }

 private:
  std::string dir_;
  SequenceCalibration calib_;
  std::vector<StereoFrame> frames_;
  std::vector<GroundTruthSample> truth_;
};

}  // namespace

std::unique_ptr<EmulatorFeed> simulatorFeed(const ClipSpec& spec) {
  return std::make_unique<SimulatorFeed>(renderClip(spec), spec.scenario);
}

std::unique_ptr<EmulatorFeed> simulatorFeed(SimClip clip, const std::string& scenario) {
  return std::make_unique<SimulatorFeed>(std::move(clip), scenario);
}

std::unique_ptr<EmulatorFeed> sequenceFeed(const std::string& dir,
                                           const std::atomic<bool>* cancel) {
  return std::make_unique<SequenceFeed>(dir, cancel);
}

}  // namespace trocar
