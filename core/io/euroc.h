#pragma once
// Sequences on disk in the EuRoC/ASL layout (DESIGN.md §7), readable by Basalt, OpenVINS,
// ORB-SLAM3 and Kimera unchanged:
//   mav0/cam{0,1}/data.csv + data/<t_ns>.png + sensor.yaml     (grey 8-bit)
//   mav0/imu{k}/data.csv  t_ns, w_xyz [rad/s], a_xyz [m/s²]    + sensor.yaml
//   mav0/state_groundtruth_estimate0/data.csv  EuRoC ground truth of body = imu0
// and beside them, in the same style:
//   mav0/mag{k}/data.csv  t_ns, m_xyz [µT]      (board k's magnetometer, frame i_k)
//   mav0/ir0/data.csv     t_ns, p_xyz [m], q_wxyz  (IR tracker: T_w_c0, stamped late)
//   mav0/trocar.yaml      our calibration (core/io/calibration.h)
//   camchain-imucam.yaml, imu.yaml   Kalibr-style calibration for other systems
//   groundtruth_cam0.tum  exact T_w_c0 at every frame (TUM: t[s] tx ty tz qx qy qz qw)
// The writer builds the sequence in DIR.partial and renames it at commit(), so an interrupted
// run never leaves a directory that looks complete.
#include <cstdint>
#include <fstream>
#include <memory>
#include <string>
#include <vector>

#include "core/io/calibration.h"
#include "core/io/csv.h"
#include "core/io/png_writer.h"
#include "core/types/messages.h"

namespace trocar {

struct GroundTruthSample {
  int64_t t_ns = 0;
  SE3d T_w_c0;
  SE3d T_w_i0;
  Eigen::Vector3d v_w_i0 = Eigen::Vector3d::Zero();
  Eigen::Vector3d b_g = Eigen::Vector3d::Zero();
  Eigen::Vector3d b_a = Eigen::Vector3d::Zero();
};

class EurocWriter {
 public:
  /// Refuses an existing non-empty `dir` unless `overwrite`.
  EurocWriter(const std::string& dir, const SequenceCalibration& calib, bool overwrite);
  ~EurocWriter();  ///< removes the partial directory unless committed

  void writeText(const std::string& relative_path, const std::string& text);
  /// Queues the pair's PNGs for the encoding workers (they share the images' storage: do not
  /// write into them again; ImageU8::allocate gives a new buffer while they are shared).
  void addFrame(const StereoFrame& frame);
  /// The pair as links to existing image files (hard links; symbolic ones, to the absolute
  /// path, across file systems). Returns whether both were hard links. Throws InputError naming
  /// the file it cannot link.
  bool linkFrame(int64_t t_ns, const std::string& left_path, const std::string& right_path);
  void addImu(const ImuSample& s);
  void addMag(const MagSample& s);
  /// An IR row: the tracker's pose of its marker, T_w_m (p.T_w_c holds it).
  void addIr(const PoseStamped& p);
  void addGroundTruth(const GroundTruthSample& g);
  /// Flushes and renames DIR.partial → DIR. Throws on I/O failure.
  void commit();

  const std::string& partialDir() const { return partial_; }
  uint64_t bytesWritten() const { return bytes_; }

 private:
  std::ofstream& open(const std::string& relative, const std::string& header);
  void writeSensorYamls();

  std::string dir_, partial_;
  SequenceCalibration calib_;
  bool committed_ = false;
  uint64_t bytes_ = 0;
  std::vector<std::unique_ptr<std::ofstream>> files_;
  std::ofstream *cam_[2] = {nullptr, nullptr}, *ir_ = nullptr, *gt_ = nullptr, *tum_ = nullptr;
  std::vector<std::ofstream*> imu_, mag_;
  std::unique_ptr<PngWriter> png_;  ///< the images, encoded beside the caller
};

/// One event of a recorded sequence, in stamp order.
struct SequenceEvent {
  enum class Kind { kFrame, kImu, kMag, kIr };
  Kind kind = Kind::kFrame;
  int64_t t_ns = 0;
  ImuSample imu;
  MagSample mag;
  PoseStamped ir;
  std::string left_path, right_path;  ///< kFrame: image files (load with loadFrame)
};

/// Streaming reader: holds one row per stream, never the sequence.
class EurocReader {
 public:
  explicit EurocReader(const std::string& dir);
  ~EurocReader();

  const SequenceCalibration& calibration() const { return calib_; }
  const std::string& dir() const { return dir_; }
  /// Next event across all streams in stamp order; false at the end.
  bool next(SequenceEvent* e);
  /// Loads the images of a kFrame event (grey). Throws InputError naming the file.
  void loadFrame(const SequenceEvent& e, StereoFrame* frame) const;
  /// Ground truth, streamed: exact T_w_c0 (and the EuRoC body state) per row.
  bool nextGroundTruth(GroundTruthSample* g);
  bool hasGroundTruth() const { return gt_ != nullptr; }
  bool hasIr() const;

 private:
  struct Stream;
  bool advance(Stream& s);

  std::string dir_;
  SequenceCalibration calib_;
  SE3d T_m_c_;  ///< IR rows are the marker's pose; events the camera's
  std::vector<std::unique_ptr<Stream>> streams_;
  std::unique_ptr<CsvReader> gt_;
  int64_t frames_ = 0;
};

/// Writes a TUM trajectory line: t[s] tx ty tz qx qy qz qw.
std::string tumLine(int64_t t_ns, const SE3d& T_w_c);

}  // namespace trocar
