#include "core/odometry/replay.h"

#include <algorithm>
#include <cerrno>
#include <chrono>
#include <cstring>
#include <deque>
#include <filesystem>
#include <fstream>
#include <memory>

#include "core/io/euroc.h"
#include "core/io/frame_decoder.h"
#include "core/util/error.h"

namespace trocar {

namespace {
// An output written as PATH.partial and moved into place by commit(); removed when it never
// was (a failed replay leaves nothing behind that could pass for a result).
class PartialFile {
 public:
  explicit PartialFile(std::string path)
      : path_(std::move(path)), partial_(path_ + ".partial"), out_(partial_) {
    if (!out_)
      throw InputError(path_ + ": cannot write " + partial_ + " (" + std::strerror(errno) + ")");
  }
  ~PartialFile() {
    if (committed_) return;
    out_.close();
    std::error_code ec;
    std::filesystem::remove(partial_, ec);
  }
  PartialFile(const PartialFile&) = delete;
  PartialFile& operator=(const PartialFile&) = delete;

  std::ofstream& out() { return out_; }
  /// Flushes and closes; throws InputError if any write failed (a full disk).
  void close() {
    out_.close();
    if (!out_) throw InputError(path_ + ": write failed (disk full?)");
  }
  void commit() {
    std::error_code ec;
    std::filesystem::rename(partial_, path_, ec);
    if (ec)
      throw InputError(path_ + ": cannot move " + partial_ + " into place (" + ec.message() + ")");
    committed_ = true;
  }

 private:
  std::string path_, partial_;
  std::ofstream out_;
  bool committed_ = false;
};

// Six frames ahead keep the decode workers busy (24 MB at 1080p).
constexpr int kDecodeAhead = 6;
// Frames waiting for their data: 1 s at 60 Hz, 4x the 250 ms offsets tried (4 MB a 1080p pair).
constexpr size_t kMaxWaiting = 60;

double percentile(std::vector<double> v, double p) {
  if (v.empty()) return 0;
  std::sort(v.begin(), v.end());
  return v[std::min(v.size() - 1, static_cast<size_t>(p * (v.size() - 1) + 0.5))];
}

// One replay: the odometry (and the optimiser of `full`) fed the sequence's events in their
// order, every estimate written as it comes.
class Replay {
 public:
  Replay(EurocReader& reader, const SequenceCalibration& calib, const OdometryOptions& opt,
         const std::string& out, ReplayStreams streams, FrameSink* sink)
      : reader_(reader),
        odo_(calib, opt),
        streams_(streams),
        sink_(sink),
        tum_file_(out),
        st_file_(statusPath(out)) {
    odo_.expectIr(reader.hasIr() && streams == ReplayStreams::kAll);
    if (sink) odo_.inspect(&inspection_);
    if (opt.optimise) kopt_ = std::make_unique<KeyframeOptimizer>(calib, opt.optimization);
    sum_.optimised = kopt_ != nullptr;
    sum_.tum_path = out;
    sum_.status_path = statusPath(out);
    tum_file_.out() << "# trocar replay " << (opt.optimise ? "full " : "") << toString(opt.variant)
                    << ": T_w_c0, t[s] tx ty tz qx qy qz qw\n";
    st_file_.out()
        << "#t_ns,status,quality,tracked,p_w_trocar_x,p_w_trocar_y,p_w_trocar_z,rejection\n";
  }

  ReplaySummary run(int decode_threads);

 private:
  static std::string statusPath(std::string stem) {
    if (stem.size() > 4 && stem.substr(stem.size() - 4) == ".tum") stem.resize(stem.size() - 4);
    return stem + ".status.csv";
  }
  bool wanted(const SequenceEvent& e) const {
    if (streams_ == ReplayStreams::kFramesOnly) return e.kind == SequenceEvent::Kind::kFrame;
    return streams_ == ReplayStreams::kAll || e.kind != SequenceEvent::Kind::kIr;
  }
  void dispatch(SequenceEvent e, FrameDecoder* decoder);
  void step(const StereoFrame& f);
  void write(const OdometryEstimate& e);
  ReplaySummary finish();

  EurocReader& reader_;
  Odometry odo_;
  ReplayStreams streams_;
  FrameSink* sink_;
  FrameInspection inspection_;
  std::unique_ptr<KeyframeOptimizer> kopt_;
  KeyframeRecord record_;
  MapCorrection correction_;
  ReplaySummary sum_;
  PartialFile tum_file_, st_file_;
  std::vector<double> ms_;
  std::deque<StereoFrame> queue_;  // decoded, waiting for the IMU data up to their stamp
};

// Events are read kDecodeAhead frames ahead of their dispatch, and those frames decoded
// meanwhile; the dispatch itself, and so the output, is as it would be without.
ReplaySummary Replay::run(int decode_threads) {
  FrameDecoder decoder(reader_, decode_threads);
  std::deque<SequenceEvent> ahead;
  int frames_ahead = 0;
  SequenceEvent ev;
  auto readAhead = [&] {
    while (frames_ahead < kDecodeAhead && reader_.next(&ev)) {
      if (!wanted(ev)) continue;
      if (ev.kind == SequenceEvent::Kind::kFrame) decoder.request(ev), ++frames_ahead;
      ahead.push_back(std::move(ev));
    }
  };
  for (readAhead(); !ahead.empty(); readAhead()) {
    if (ahead.front().kind == SequenceEvent::Kind::kFrame) --frames_ahead;
    dispatch(std::move(ahead.front()), &decoder);
    ahead.pop_front();
  }
  for (const StereoFrame& f : queue_) step(f);  // the end: no more IMU data will come
  return finish();
}

void Replay::dispatch(SequenceEvent e, FrameDecoder* decoder) {
  switch (e.kind) {
    case SequenceEvent::Kind::kImu:
      odo_.addImu(e.imu);
      if (kopt_) kopt_->addImu(e.imu);
      break;
    case SequenceEvent::Kind::kMag:
      odo_.addMag(e.mag);
      if (kopt_) kopt_->addMag(e.mag);
      break;
    case SequenceEvent::Kind::kIr:
      odo_.addIr(e.ir);
      break;
    case SequenceEvent::Kind::kFrame:
      queue_.emplace_back();
      decoder->take(&queue_.back());
      ++sum_.frames;
      break;
  }
  // A frame runs once its data are in, or once kMaxWaiting frames wait behind it: data that
  // never come (an IR tracker that stopped, for a variant without IMU) do not hold the
  // sequence's frames in memory.
  while (!queue_.empty() &&
         ((odo_.ready(queue_.front().t_ns) && !odo_.irPairPending(queue_.front().t_ns)) ||
          queue_.size() > kMaxWaiting)) {
    step(queue_.front());
    queue_.pop_front();
  }
}

// One frame: the odometry, then (full) its keyframe's window solved and fed back.
void Replay::step(const StereoFrame& f) {
  const auto t0 = std::chrono::steady_clock::now();
  const OdometryEstimate e = odo_.process(f);
  ms_.push_back(
      std::chrono::duration<double, std::milli>(std::chrono::steady_clock::now() - t0).count());
  CorrectionApplied applied;
  if (kopt_ && odo_.takeKeyframeRecord(&record_) && kopt_->process(record_, &correction_) &&
      odo_.applyCorrection(correction_, &applied)) {
    sum_.largest_correction_mm = std::max(sum_.largest_correction_mm, applied.translation_mm);
    sum_.largest_correction_deg = std::max(sum_.largest_correction_deg, applied.rotation_deg);
    sum_.gyro_bias = correction_.gyro_bias;
  }
  if (sink_) sink_->frame(f, inspection_);
  write(e);
}

void Replay::write(const OdometryEstimate& e) {
  ++sum_.status_counts[toString(e.status)];
  if (e.status != TrackingStatus::kInitialising) tum_file_.out() << tumLine(e.t_ns, e.T_w_c);
  st_file_.out() << e.t_ns << "," << toString(e.status) << "," << formatDouble(e.quality) << ","
                 << e.tracked << "," << formatDouble(e.p_w_trocar.x()) << ","
                 << formatDouble(e.p_w_trocar.y()) << "," << formatDouble(e.p_w_trocar.z()) << ","
                 << toString(e.rejection) << "\n";
}

ReplaySummary Replay::finish() {
  tum_file_.close();
  st_file_.close();
  tum_file_.commit();
  st_file_.commit();
  sum_.median_ms = percentile(ms_, 0.5);
  sum_.p99_ms = percentile(ms_, 0.99);
  if (kopt_) {
    sum_.windows = kopt_->stats();
    sum_.solver = kopt_->solverOptions();
    for (int t = 0; t < kResidualTypeCount; ++t)
      sum_.variance[t] = kopt_->lastResult().cost[t].variance;
  }
  return sum_;
}
}  // namespace

ReplaySummary replaySequence(const std::string& dir, const OdometryOptions& opt,
                             const std::string& out, ReplayStreams streams, int decode_threads,
                             const SequenceCalibration* rig, FrameSink* sink) {
  // Found out before the run, not at its end (the rename onto a directory would fail).
  if (std::filesystem::is_directory(out)) throw InputError(out + ": is a directory");
  EurocReader reader(dir);
  const SequenceCalibration& calib = rig ? *rig : reader.calibration();
  if (streams != ReplayStreams::kFramesOnly &&
      calib.imus.size() != reader.calibration().imus.size()) {
    throw InputError(dir + ": the sequence has " +
                     std::to_string(reader.calibration().imus.size()) +
                     " IMU boards, the calibration given " + std::to_string(calib.imus.size()));
  }
  Replay replay(reader, calib, opt, out, streams, sink);
  return replay.run(decode_threads);
}

}  // namespace trocar
