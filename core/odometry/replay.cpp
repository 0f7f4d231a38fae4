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
}  // namespace

ReplaySummary replaySequence(const std::string& dir, const OdometryOptions& opt,
                             const std::string& out, ReplayStreams streams, int decode_threads,
                             const SequenceCalibration* rig, FrameSink* sink) {
  // Found out before the run, not at its end (the rename onto a directory would fail).
  if (std::filesystem::is_directory(out)) throw InputError(out + ": is a directory");
  EurocReader reader(dir);
  const bool frames_only = streams == ReplayStreams::kFramesOnly;
  const SequenceCalibration& calib = rig ? *rig : reader.calibration();
  if (!frames_only && calib.imus.size() != reader.calibration().imus.size()) {
    throw InputError(dir + ": the sequence has " +
                     std::to_string(reader.calibration().imus.size()) +
                     " IMU boards, the calibration given " + std::to_string(calib.imus.size()));
  }
  Odometry odo(calib, opt);
  const bool ir = streams == ReplayStreams::kAll;
  odo.expectIr(reader.hasIr() && ir);
  FrameInspection inspection;
  if (sink) odo.inspect(&inspection);
  std::unique_ptr<KeyframeOptimizer> kopt;
  if (opt.optimise) kopt = std::make_unique<KeyframeOptimizer>(calib, opt.optimization);
  KeyframeRecord record;
  MapCorrection correction;
  ReplaySummary sum;
  sum.optimised = kopt != nullptr;
  sum.tum_path = out;
  std::string stem = out;
  if (stem.size() > 4 && stem.substr(stem.size() - 4) == ".tum") stem.resize(stem.size() - 4);
  sum.status_path = stem + ".status.csv";
  PartialFile tum_file(out), st_file(sum.status_path);
  std::ofstream &tum = tum_file.out(), &st = st_file.out();
  tum << "# trocar replay " << (opt.optimise ? "full " : "") << toString(opt.variant)
      << ": T_w_c0, t[s] tx ty tz qx qy qz qw\n";
  st << "#t_ns,status,quality,tracked,p_w_trocar_x,p_w_trocar_y,p_w_trocar_z,rejection\n";
  std::vector<double> ms;
  auto run = [&](const StereoFrame& f) {
    const auto t0 = std::chrono::steady_clock::now();
    const OdometryEstimate e = odo.process(f);
    ms.push_back(
        std::chrono::duration<double, std::milli>(std::chrono::steady_clock::now() - t0).count());
    CorrectionApplied applied;
    if (kopt && odo.takeKeyframeRecord(&record) && kopt->process(record, &correction) &&
        odo.applyCorrection(correction, &applied)) {
      sum.largest_correction_mm = std::max(sum.largest_correction_mm, applied.translation_mm);
      sum.largest_correction_deg = std::max(sum.largest_correction_deg, applied.rotation_deg);
      sum.gyro_bias = correction.gyro_bias;
    }
    if (sink) sink->frame(f, inspection);
    ++sum.status_counts[toString(e.status)];
    if (e.status != TrackingStatus::kInitialising) tum << tumLine(e.t_ns, e.T_w_c);
    st << e.t_ns << "," << toString(e.status) << "," << formatDouble(e.quality) << "," << e.tracked
       << "," << formatDouble(e.p_w_trocar.x()) << "," << formatDouble(e.p_w_trocar.y()) << ","
       << formatDouble(e.p_w_trocar.z()) << "," << toString(e.rejection) << "\n";
  };
  // Events are read kDecodeAhead frames ahead of their dispatch, and those frames decoded
  // meanwhile; the dispatch itself, and so the output, is as it would be without.
  FrameDecoder decoder(reader, decode_threads);
  std::deque<SequenceEvent> ahead;
  int frames_ahead = 0;
  SequenceEvent ev;
  auto readAhead = [&] {
    while (frames_ahead < kDecodeAhead && reader.next(&ev)) {
      if (frames_only && ev.kind != SequenceEvent::Kind::kFrame) continue;
      if (!ir && ev.kind == SequenceEvent::Kind::kIr) continue;
      if (ev.kind == SequenceEvent::Kind::kFrame) decoder.request(ev), ++frames_ahead;
      ahead.push_back(std::move(ev));
    }
  };
  std::deque<StereoFrame> queue;  // decoded, waiting for the IMU data up to their stamp
  for (readAhead(); !ahead.empty(); readAhead()) {
    const SequenceEvent e = std::move(ahead.front());
    ahead.pop_front();
    switch (e.kind) {
      case SequenceEvent::Kind::kImu:
        odo.addImu(e.imu);
        if (kopt) kopt->addImu(e.imu);
        break;
      case SequenceEvent::Kind::kMag:
        odo.addMag(e.mag);
        if (kopt) kopt->addMag(e.mag);
        break;
      case SequenceEvent::Kind::kIr:
        odo.addIr(e.ir);
        break;
      case SequenceEvent::Kind::kFrame:
        --frames_ahead;
        queue.emplace_back();
        decoder.take(&queue.back());
        ++sum.frames;
        break;
    }
    // A frame runs once its data are in, or once kMaxWaiting frames wait behind it: data that
    // never come (an IR tracker that stopped, for a variant without IMU) do not hold the
    // sequence's frames in memory.
    while (!queue.empty() &&
           ((odo.ready(queue.front().t_ns) && !odo.irPairPending(queue.front().t_ns)) ||
            queue.size() > kMaxWaiting)) {
      run(queue.front());
      queue.pop_front();
    }
  }
  for (const StereoFrame& f : queue) run(f);  // the end: no more IMU data will come
  tum_file.close();
  st_file.close();
  tum_file.commit();
  st_file.commit();
  sum.median_ms = percentile(ms, 0.5);
  sum.p99_ms = percentile(ms, 0.99);
  if (kopt) {
    sum.windows = kopt->stats();
    sum.solver = kopt->solverOptions();
    for (int t = 0; t < kResidualTypeCount; ++t)
      sum.variance[t] = kopt->lastResult().cost[t].variance;
  }
  return sum;
}

}  // namespace trocar
