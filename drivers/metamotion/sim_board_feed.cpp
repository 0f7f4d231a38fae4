#include "drivers/metamotion/sim_board_feed.h"

#include <algorithm>

#include "core/io/euroc.h"
#include "core/sim/clip.h"
#include "core/sim/simulator.h"

namespace trocar {

void SimSensorClip::add(int b, int64_t t_true, const ImuSample* imu, const MagSample* mag) {
  if (b < 0 || b >= boards() || t_true < tau0_ || t_true > tau0_ + cycle_) return;
  BoardFeedSample s;
  s.t_ns = t_true;
  if (imu) {
    s.kind = BoardFeedSample::Kind::kImu;
    for (int i = 0; i < 3; ++i) {
      s.gyro[i] = imu->gyro_i[i];
      s.accel[i] = imu->accel_i[i];
    }
  } else {
    s.kind = BoardFeedSample::Kind::kMag;
    for (int i = 0; i < 3; ++i) s.mag[i] = mag->mag_i[i];
  }
  imu_[static_cast<size_t>(b)].push_back(s);
}

void SimSensorClip::sortSamples() {
  for (auto& v : imu_)
    std::stable_sort(v.begin(), v.end(), [](const BoardFeedSample& a, const BoardFeedSample& b) {
      return a.t_ns < b.t_ns;
    });
}

SimSensorClip::SimSensorClip(SimClip& clip) {
  tau0_ = clip.tau.front();
  cycle_ = clip.tau.back() - tau0_;
  imu_.resize(clip.calib.imus.size());
  for (const ImuCalibration& c : clip.calib.imus) bias_.push_back(c.intrinsics.b_g);
  SimEvent e;
  while (clip.sim->next(e)) {
    if (e.kind == SimEvent::Kind::kImu) {
      add(e.imu.imu, e.t_ns - clip.calib.imus[static_cast<size_t>(e.imu.imu)].time_offset_ns,
          &e.imu, nullptr);
    } else if (e.kind == SimEvent::Kind::kMag) {
      add(e.mag.imu, e.t_ns - clip.calib.imus[static_cast<size_t>(e.mag.imu)].time_offset_ns,
          nullptr, &e.mag);
    }
  }
  sortSamples();
}

std::shared_ptr<SimSensorClip> SimSensorClip::fromSequence(const std::string& dir) {
  std::shared_ptr<SimSensorClip> c(new SimSensorClip());
  EurocReader reader(dir);
  const SequenceCalibration& k = reader.calibration();
  c->imu_.resize(k.imus.size());
  c->bias_.resize(k.imus.size(), Eigen::Vector3d::Zero());
  c->once_ = true;
  std::vector<SequenceEvent> sensors;
  int64_t first = -1, last = 0;
  SequenceEvent e;
  while (reader.next(&e)) {
    if (e.kind == SequenceEvent::Kind::kFrame) {
      if (first < 0) first = e.t_ns;
      last = e.t_ns;
    } else if (e.kind == SequenceEvent::Kind::kImu || e.kind == SequenceEvent::Kind::kMag) {
      sensors.push_back(e);
    }
  }
  c->tau0_ = first;
  c->cycle_ = last - first;
  for (const SequenceEvent& s : sensors) {
    const int b = s.kind == SequenceEvent::Kind::kImu ? s.imu.imu : s.mag.imu;
    if (b < 0 || b >= c->boards()) continue;
    const int64_t t = s.t_ns - k.imus[static_cast<size_t>(b)].time_offset_ns;
    c->add(b, t, s.kind == SequenceEvent::Kind::kImu ? &s.imu : nullptr,
           s.kind == SequenceEvent::Kind::kMag ? &s.mag : nullptr);
  }
  c->sortSamples();
  return c;
}

// One cycle starting at output time `base`: forwards, clip time tau is shown at
// base + (tau - tau0) for tau in [tau0, tau0 + C); backwards at base + (tau0 + C - tau) for tau
// in (tau0, tau0 + C], so each output time is served once across reversals.
void SimSensorClip::cycle(int board, int64_t base, bool forward, int64_t t0, int64_t t1,
                          std::vector<BoardFeedSample>* out) const {
  const std::vector<BoardFeedSample>& v = imu_[static_cast<size_t>(board)];
  const auto at = [&](int64_t tau) {
    return std::lower_bound(v.begin(), v.end(), tau,
                            [](const BoardFeedSample& s, int64_t t) { return s.t_ns < t; });
  };
  const Eigen::Vector3d& b = bias_[static_cast<size_t>(board)];
  if (forward) {
    const int64_t lo = tau0_ + std::max<int64_t>(t0 - base, 0);
    const int64_t hi = tau0_ + std::min<int64_t>(t1 - base, cycle_);
    for (auto it = at(lo); it != v.end() && it->t_ns < hi; ++it) {
      BoardFeedSample s = *it;
      s.t_ns = base + (it->t_ns - tau0_);
      out->push_back(s);
    }
    return;
  }
  // Output times in [t0, t1) are clip times in (tau0 + C - (t1 - base), tau0 + C - (t0 - base)].
  const int64_t hi = tau0_ + cycle_ - std::max<int64_t>(t0 - base, 0);
  const int64_t lo = tau0_ + cycle_ - std::min<int64_t>(t1 - base, cycle_);
  auto it = at(hi + 1);
  while (it != v.begin()) {
    --it;
    if (it->t_ns <= lo) break;
    BoardFeedSample s = *it;
    s.t_ns = base + (tau0_ + cycle_ - it->t_ns);
    if (s.kind == BoardFeedSample::Kind::kImu)
      for (int i = 0; i < 3; ++i) s.gyro[i] = 2 * b[i] - it->gyro[i];
    out->push_back(s);
  }
}

void SimSensorClip::between(int board, int64_t frame0_ns, int64_t t0, int64_t t1,
                            std::vector<BoardFeedSample>* out) const {
  if (board < 0 || board >= boards() || cycle_ <= 0 || t1 <= t0) return;
  t0 = std::max(t0, frame0_ns);
  if (t1 <= t0) return;
  if (once_) {
    cycle(board, frame0_ns, true, t0, t1, out);
    return;
  }
  for (int64_t c = (t0 - frame0_ns) / cycle_; frame0_ns + c * cycle_ < t1; ++c)
    cycle(board, frame0_ns + c * cycle_, c % 2 == 0, t0, t1, out);
}

namespace {

class SimBoardFeed final : public BoardFeed {
 public:
  SimBoardFeed(std::shared_ptr<const SimSensorClip> clip, int board,
               std::function<int64_t()> frame0)
      : clip_(std::move(clip)), board_(board), frame0_(std::move(frame0)) {}
  void between(int64_t t0, int64_t t1, std::vector<BoardFeedSample>* out) override {
    const int64_t f0 = frame0_();
    if (f0 > 0) clip_->between(board_, f0, t0, t1, out);
  }

 private:
  std::shared_ptr<const SimSensorClip> clip_;
  int board_;
  std::function<int64_t()> frame0_;
};

}  // namespace

std::shared_ptr<BoardFeed> simBoardFeed(std::shared_ptr<const SimSensorClip> clip, int board,
                                        std::function<int64_t()> frame0_ns) {
  return std::make_shared<SimBoardFeed>(std::move(clip), board, std::move(frame0_ns));
}

}  // namespace trocar
