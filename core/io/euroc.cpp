#include "core/io/euroc.h"

#include <cinttypes>
#include <cmath>
#include <cstdio>
#include <filesystem>
#include <opencv2/imgcodecs.hpp>

#include "core/io/kalibr.h"
#include "core/util/error.h"

namespace fs = std::filesystem;

namespace trocar {

namespace {
// Two encoders beside the renderer on a 2-core machine; four images queued at most (16 MB
// at 1080p) before addFrame waits.
constexpr int kPngThreads = 2;
constexpr size_t kPngPending = 4;

std::string quatFields(const SO3d& R) {
  const Eigen::Quaterniond& q = R.quaternion();
  return formatDouble(q.w()) + "," + formatDouble(q.x()) + "," + formatDouble(q.y()) + "," +
         formatDouble(q.z());
}

std::string vecFields(const Eigen::Vector3d& v) {
  return formatDouble(v.x()) + "," + formatDouble(v.y()) + "," + formatDouble(v.z());
}

// A row's quaternion (w x y z from field q) must be unit to 1e-3 (rounding in a text file;
// poseFrom normalises it): a zero or scaled one has no rotation to give.
void checkUnitQuaternion(const CsvReader& csv, const std::vector<double>& v, size_t q) {
  const double n = Eigen::Vector4d(v[q], v[q + 1], v[q + 2], v[q + 3]).norm();
  if (std::abs(n - 1.0) > 1e-3) {
    throw InputError(where(csv.path(), csv.line()) +
                     ": quaternion is not unit (|q| = " + formatDouble(n) + ")");
  }
}

SE3d poseFrom(const std::vector<double>& v, size_t p, size_t q) {
  Eigen::Quaterniond quat(v[q], v[q + 1], v[q + 2], v[q + 3]);
  return SE3d(SO3d(quat), Eigen::Vector3d(v[p], v[p + 1], v[p + 2]));
}

}  // namespace

std::string tumLine(int64_t t_ns, const SE3d& T) {
  char t[32];
  std::snprintf(t, sizeof t, "%" PRId64 ".%09" PRId64, t_ns / 1000000000, t_ns % 1000000000);
  const Eigen::Quaterniond& q = T.so3().quaternion();
  const Eigen::Vector3d& p = T.translation();
  return std::string(t) + " " + formatDouble(p.x()) + " " + formatDouble(p.y()) + " " +
         formatDouble(p.z()) + " " + formatDouble(q.x()) + " " + formatDouble(q.y()) + " " +
         formatDouble(q.z()) + " " + formatDouble(q.w()) + "\n";
}

// ---------------------------------------------------------------- writer

EurocWriter::EurocWriter(const std::string& dir, const SequenceCalibration& calib, bool overwrite)
    : dir_(dir),
      partial_(dir + ".partial"),
      calib_(calib),
      png_(std::make_unique<PngWriter>(kPngThreads, kPngPending)) {
  std::error_code ec;
  if (fs::exists(dir_) && !fs::is_empty(dir_, ec)) {
    if (!overwrite) throw InputError(dir_ + ": exists and is not empty (use --force to replace it)");
  }
  fs::remove_all(partial_, ec);
  if (!fs::create_directories(partial_ + "/mav0", ec) || ec) {
    throw InputError(partial_ + ": cannot create (" + ec.message() + ")");
  }
  for (int c = 0; c < 2; ++c) {
    fs::create_directories(partial_ + "/mav0/cam" + std::to_string(c) + "/data");
    cam_[c] = &open("mav0/cam" + std::to_string(c) + "/data.csv", "#timestamp [ns],filename\n");
  }
  for (size_t k = 0; k < calib_.imus.size(); ++k) {
    const std::string n = std::to_string(k);
    imu_.push_back(&open("mav0/imu" + n + "/data.csv",
                         "#timestamp [ns],w_RS_S_x [rad s^-1],w_RS_S_y [rad s^-1],"
                         "w_RS_S_z [rad s^-1],a_RS_S_x [m s^-2],a_RS_S_y [m s^-2],"
                         "a_RS_S_z [m s^-2]\n"));
    mag_.push_back(&open("mav0/mag" + n + "/data.csv",
                         "#timestamp [ns],m_S_x [uT],m_S_y [uT],m_S_z [uT]\n"));
  }
  ir_ = &open("mav0/ir0/data.csv",
              "#timestamp [ns],p_WC_W_x [m],p_WC_W_y [m],p_WC_W_z [m],q_WC_w [],q_WC_x [],"
              "q_WC_y [],q_WC_z []\n");
  gt_ = &open("mav0/state_groundtruth_estimate0/data.csv",
              "#timestamp,p_RS_R_x [m],p_RS_R_y [m],p_RS_R_z [m],q_RS_w [],q_RS_x [],q_RS_y [],"
              "q_RS_z [],v_RS_R_x [m s^-1],v_RS_R_y [m s^-1],v_RS_R_z [m s^-1],"
              "b_w_RS_S_x [rad s^-1],b_w_RS_S_y [rad s^-1],b_w_RS_S_z [rad s^-1],"
              "b_a_RS_S_x [m s^-2],b_a_RS_S_y [m s^-2],b_a_RS_S_z [m s^-2]\n");
  tum_ = &open("groundtruth_cam0.tum", "# exact T_w_c0: t[s] tx ty tz qx qy qz qw\n");
  writeCalibration(partial_ + "/mav0/trocar.yaml", calib_);
  writeSensorYamls();
}

EurocWriter::~EurocWriter() {
  png_.reset();  // its workers stopped before the directory they write into goes
  if (!committed_) {
    files_.clear();
    std::error_code ec;
    fs::remove_all(partial_, ec);
  }
}

std::ofstream& EurocWriter::open(const std::string& relative, const std::string& header) {
  const fs::path p = fs::path(partial_) / relative;
  fs::create_directories(p.parent_path());
  files_.push_back(std::make_unique<std::ofstream>(p));
  if (!*files_.back()) throw InputError(p.string() + ": cannot write");
  *files_.back() << header;
  return *files_.back();
}

void EurocWriter::writeText(const std::string& relative, const std::string& text) {
  const fs::path p = fs::path(partial_) / relative;
  fs::create_directories(p.parent_path());
  std::ofstream out(p);
  out << text;
  if (!out) throw InputError(p.string() + ": cannot write");
}

void EurocWriter::writeSensorYamls() {
  // Body frame B of EuRoC = imu0 (identity if there is no IMU).
  const SE3d T_c0_b = calib_.imus.empty() ? SE3d() : calib_.imus[0].T_c_i;
  const SE3d T_b_c0 = T_c0_b.inverse();
  const PinholeRadtan* cams[2] = {&calib_.rig.cam0, &calib_.rig.cam1};
  const SE3d T_b_c[2] = {T_b_c0, T_b_c0 * calib_.rig.T_c0_c1};
  for (int c = 0; c < 2; ++c) {
    const PinholeRadtan& k = *cams[c];
    std::string y = "# General sensor definitions.\nsensor_type: camera\ncomment: trocar simulated "
                    "laparoscope, " + std::string(c == 0 ? "left" : "right") + " eye\n\n";
    y += "# Sensor extrinsics wrt. the body-frame (imu0).\nT_BS:\n" + eurocMatrixBlock(T_b_c[c]);
    y += "\n# Camera specific definitions.\nrate_hz: " + formatDouble(calib_.camera_rate_hz) +
         "\nresolution: [" + std::to_string(k.width) + ", " + std::to_string(k.height) +
         "]\ncamera_model: pinhole\nintrinsics: [" + formatDouble(k.fx) + ", " + formatDouble(k.fy) +
         ", " + formatDouble(k.cx) + ", " + formatDouble(k.cy) +
         "] #fu, fv, cu, cv\ndistortion_model: radial-tangential\ndistortion_coefficients: [" +
         formatDouble(k.k1) + ", " + formatDouble(k.k2) + ", " + formatDouble(k.p1) + ", " +
         formatDouble(k.p2) + "]\n# k3 (if non-zero) is in mav0/trocar.yaml\n";
    writeText("mav0/cam" + std::to_string(c) + "/sensor.yaml", y);
  }
  for (size_t i = 0; i < calib_.imus.size(); ++i) {
    const ImuCalibration& m = calib_.imus[i];
    const SE3d T_b_i = T_b_c0 * m.T_c_i;
    std::string y =
        "#Default imu sensor yaml file\nsensor_type: imu\ncomment: trocar simulated "
        "IMU board " +
        std::to_string(i) + "\n\n# Sensor extrinsics wrt. the body-frame.\nT_BS:\n" +
        eurocMatrixBlock(T_b_i) + "rate_hz: " + formatDouble(m.rate_hz) +
        "\n\n# inertial sensor noise model parameters (static)\n"
        "gyroscope_noise_density: " +
        formatDouble(m.noise.gyro_noise_density) +
        "     # [ rad / s / sqrt(Hz) ]\ngyroscope_random_walk: " +
        formatDouble(m.noise.gyro_random_walk) +
        "     # [ rad / s^2 / sqrt(Hz) ]\naccelerometer_noise_density: " +
        formatDouble(m.noise.accel_noise_density) +
        "     # [ m / s^2 / sqrt(Hz) ]\naccelerometer_random_walk: " +
        formatDouble(m.noise.accel_random_walk) + "     # [ m / s^3 / sqrt(Hz) ]\n";
    writeText("mav0/imu" + std::to_string(i) + "/sensor.yaml", y);
  }
  writeText("imu.yaml", kalibrImuYaml(calib_));
  writeText("camchain-imucam.yaml", kalibrCamchainYaml(calib_));
}

void EurocWriter::addFrame(const StereoFrame& f) {
  const std::string name = std::to_string(f.t_ns) + ".png";
  const ImageU8* img[2] = {&f.left, &f.right};
  for (int c = 0; c < 2; ++c) {
    const std::string path = partial_ + "/mav0/cam" + std::to_string(c) + "/data/" + name;
    png_->write(*img[c], path);
    *cam_[c] << f.t_ns << "," << name << "\n";
  }
}

bool EurocWriter::linkFrame(int64_t t_ns, const std::string& left, const std::string& right) {
  const std::string name = std::to_string(t_ns) + ".png";
  const std::string* src[2] = {&left, &right};
  bool hard = true;
  for (int c = 0; c < 2; ++c) {
    const fs::path to = fs::path(partial_) / ("mav0/cam" + std::to_string(c) + "/data") / name;
    std::error_code ec;
    fs::create_hard_link(*src[c], to, ec);
    if (ec) {
      hard = false;
      ec.clear();
      fs::create_symlink(fs::absolute(*src[c]), to, ec);
    }
    if (ec)
      throw InputError(*src[c] + ": cannot link into " + to.string() + " (" + ec.message() + ")");
    *cam_[c] << t_ns << "," << name << "\n";
  }
  return hard;
}

void EurocWriter::addImu(const ImuSample& s) {
  *imu_.at(s.imu) << s.t_ns << "," << vecFields(s.gyro_i) << "," << vecFields(s.accel_i) << "\n";
}

void EurocWriter::addMag(const MagSample& s) {
  *mag_.at(s.imu) << s.t_ns << "," << vecFields(s.mag_i) << "\n";
}

void EurocWriter::addIr(const PoseStamped& p) {
  *ir_ << p.t_ns << "," << vecFields(p.T_w_c.translation()) << "," << quatFields(p.T_w_c.so3())
       << "\n";
}

void EurocWriter::addGroundTruth(const GroundTruthSample& g) {
  *gt_ << g.t_ns << "," << vecFields(g.T_w_i0.translation()) << "," << quatFields(g.T_w_i0.so3())
       << "," << vecFields(g.v_w_i0) << "," << vecFields(g.b_g) << "," << vecFields(g.b_a) << "\n";
  *tum_ << tumLine(g.t_ns, g.T_w_c0);
}

void EurocWriter::commit() {
  bytes_ += png_->finish();
  for (auto& f : files_) {
    f->flush();
    if (!*f) throw InputError(partial_ + ": write failed (disk full?)");
    bytes_ += static_cast<uint64_t>(f->tellp());
    f->close();
  }
  std::error_code ec;
  fs::remove_all(dir_, ec);
  fs::rename(partial_, dir_, ec);
  if (ec) throw InputError(dir_ + ": cannot move the finished sequence into place (" + ec.message() + ")");
  committed_ = true;
}

// ---------------------------------------------------------------- reader

struct EurocReader::Stream {
  SequenceEvent::Kind kind;
  int board = 0;
  std::unique_ptr<CsvReader> csv;
  std::unique_ptr<CsvReader> right;  // cam1 for frames
  bool valid = false;
  SequenceEvent ev;
};

EurocReader::EurocReader(const std::string& dir) : dir_(dir) {
  if (!fs::is_directory(dir)) throw InputError(dir + ": not a directory");
  const std::string m = dir + "/mav0";
  if (!fs::is_directory(m)) throw InputError(dir + ": no mav0/ (not a EuRoC-layout sequence)");
  calib_ = readCalibration(m + "/trocar.yaml");
  T_m_c_ = calib_.T_c_m.inverse();
  auto add = [&](SequenceEvent::Kind k, int board, const std::string& rel, int fields) {
    auto s = std::make_unique<Stream>();
    s->kind = k;
    s->board = board;
    s->csv = std::make_unique<CsvReader>(m + "/" + rel, fields);
    streams_.push_back(std::move(s));
    return streams_.back().get();
  };
  if (!fs::exists(m + "/cam0/data.csv")) throw InputError(m + "/cam0/data.csv: missing");
  Stream* cam = add(SequenceEvent::Kind::kFrame, 0, "cam0/data.csv", 2);
  cam->right = std::make_unique<CsvReader>(m + "/cam1/data.csv", 2);
  for (size_t k = 0; k < calib_.imus.size(); ++k) {
    const std::string n = std::to_string(k);
    if (!fs::exists(m + "/imu" + n + "/data.csv")) {
      throw InputError(m + "/imu" + n + "/data.csv: missing (trocar.yaml lists " +
                       std::to_string(calib_.imus.size()) + " IMUs)");
    }
    add(SequenceEvent::Kind::kImu, static_cast<int>(k), "imu" + n + "/data.csv", 7);
    if (fs::exists(m + "/mag" + n + "/data.csv")) {
      add(SequenceEvent::Kind::kMag, static_cast<int>(k), "mag" + n + "/data.csv", 4);
    }
  }
  if (fs::exists(m + "/ir0/data.csv")) add(SequenceEvent::Kind::kIr, 0, "ir0/data.csv", 8);
  if (fs::exists(m + "/state_groundtruth_estimate0/data.csv")) {
    gt_ = std::make_unique<CsvReader>(m + "/state_groundtruth_estimate0/data.csv", 8, 17);
  }
  for (auto& s : streams_) advance(*s);
  // Nothing to run on: an error, not a replay of "0 frames".
  if (!cam->valid) throw InputError(m + "/cam0/data.csv: no frames");
}

EurocReader::~EurocReader() = default;

bool EurocReader::hasIr() const {
  for (const auto& s : streams_)
    if (s->kind == SequenceEvent::Kind::kIr) return true;
  return false;
}

bool EurocReader::advance(Stream& s) {
  int64_t t = 0;
  std::vector<double> v;
  s.valid = false;
  s.ev.kind = s.kind;
  switch (s.kind) {
    case SequenceEvent::Kind::kFrame: {
      std::vector<std::string> l, r;
      if (!s.csv->nextText(&t, &l)) return false;
      int64_t tr = 0;
      if (!s.right->nextText(&tr, &r)) {
        throw InputError(s.right->path() + ": ends before cam0 (frame " + std::to_string(t) + ")");
      }
      if (tr != t) {
        throw InputError(where(s.right->path(), s.right->line()) + ": stamp " + std::to_string(tr) +
                         " does not match cam0's " + std::to_string(t));
      }
      s.ev.left_path = dir_ + "/mav0/cam0/data/" + l[0];
      s.ev.right_path = dir_ + "/mav0/cam1/data/" + r[0];
      ++frames_;
      break;
    }
    case SequenceEvent::Kind::kImu:
      if (!s.csv->next(&t, &v)) return false;
      s.ev.imu.t_ns = t;
      s.ev.imu.imu = s.board;
      s.ev.imu.gyro_i = Eigen::Vector3d(v[0], v[1], v[2]);
      s.ev.imu.accel_i = Eigen::Vector3d(v[3], v[4], v[5]);
      break;
    case SequenceEvent::Kind::kMag:
      if (!s.csv->next(&t, &v)) return false;
      s.ev.mag.t_ns = t;
      s.ev.mag.imu = s.board;
      s.ev.mag.mag_i = Eigen::Vector3d(v[0], v[1], v[2]);
      break;
    case SequenceEvent::Kind::kIr: {
      if (!s.csv->next(&t, &v)) return false;
      checkUnitQuaternion(*s.csv, v, 3);
      s.ev.ir.t_ns = t;
      s.ev.ir.T_w_c = poseFrom(v, 0, 3) * T_m_c_;  // the file holds the marker's T_w_m
      break;
    }
  }
  s.ev.t_ns = t;
  s.valid = true;
  return true;
}

bool EurocReader::next(SequenceEvent* e) {
  Stream* best = nullptr;
  for (auto& s : streams_) {
    if (s->valid && (!best || s->ev.t_ns < best->ev.t_ns)) best = s.get();
  }
  if (!best) return false;
  *e = best->ev;
  advance(*best);
  return true;
}

namespace {

// The file's bytes, in a buffer each decoding thread keeps (offline: it may grow once).
const std::vector<uint8_t>& readFile(const std::string& path) {
  thread_local std::vector<uint8_t> bytes;
  bytes.clear();
  std::FILE* f = std::fopen(path.c_str(), "rb");
  if (!f) return bytes;
  uint8_t chunk[1 << 16];
  for (size_t n; (n = std::fread(chunk, 1, sizeof chunk, f)) > 0;)
    bytes.insert(bytes.end(), chunk, chunk + n);
  std::fclose(f);
  return bytes;
}

// Hands OpenCV's decoder the frame's own pixels when it asks for an image of their size, so
// it decodes into them. (A cv::Mat header over the pixels would be decoded into too, but
// OpenCV 4.6's imdecode leaves such a header as it was when the bytes are no image at all,
// and a failure would read as the frame's old pixels.) Other sizes get OpenCV's own buffer.
class IntoPixels : public cv::MatAllocator {
 public:
  explicit IntoPixels(ImageU8* image) : image_(image) {}
  cv::UMatData* allocate(int dims, const int* sizes, int type, void* data, size_t* step,
                         cv::AccessFlag flags, cv::UMatUsageFlags usage) const override {
    const bool ours = data == nullptr && dims == 2 && type == CV_8UC1 &&
                      sizes[0] == image_->height && sizes[1] == image_->width;
    if (!ours) return std_->allocate(dims, sizes, type, data, step, flags, usage);
    step[0] = static_cast<size_t>(image_->stride);
    step[1] = 1;
    auto* u = new cv::UMatData(this);
    u->data = u->origdata = image_->data;
    u->size = static_cast<size_t>(image_->stride) * static_cast<size_t>(image_->height);
    u->flags |= cv::UMatData::USER_ALLOCATED;  // the frame owns it
    return u;
  }
  bool allocate(cv::UMatData*, cv::AccessFlag, cv::UMatUsageFlags) const override { return false; }
  void deallocate(cv::UMatData* u) const override { delete u; }

 private:
  ImageU8* image_;
  const cv::MatAllocator* std_ = cv::Mat::getStdAllocator();
};

}  // namespace

// No second image and no copy, and a buffer the frame already has of the right size is used
// again.
void EurocReader::loadFrame(const SequenceEvent& e, StereoFrame* f) const {
  const std::string* paths[2] = {&e.left_path, &e.right_path};
  ImageU8* out[2] = {&f->left, &f->right};
  for (int c = 0; c < 2; ++c) {
    const PinholeRadtan& cam = c == 0 ? calib_.rig.cam0 : calib_.rig.cam1;
    out[c]->allocate(cam.width, cam.height);
    IntoPixels into(out[c]);
    cv::Mat m;
    m.allocator = &into;
    const std::vector<uint8_t>& bytes = readFile(*paths[c]);
    if (!bytes.empty()) cv::imdecode(bytes, cv::IMREAD_GRAYSCALE, &m);
    if (m.empty()) throw InputError(*paths[c] + ": missing or unreadable image");
    if (m.cols != cam.width || m.rows != cam.height) {
      throw InputError(*paths[c] + ": image is " + std::to_string(m.cols) + "x" +
                       std::to_string(m.rows) + ", calibration says " + std::to_string(cam.width) +
                       "x" + std::to_string(cam.height));
    }
    if (m.data != out[c]->data)  // decoded elsewhere (an orientation applied): copied in
      for (int y = 0; y < m.rows; ++y) std::copy_n(m.ptr<uint8_t>(y), m.cols, out[c]->row(y));
  }
  f->t_ns = e.t_ns;
}

bool EurocReader::nextGroundTruth(GroundTruthSample* g) {
  if (!gt_) return false;
  int64_t t = 0;
  std::vector<double> v;
  if (!gt_->next(&t, &v)) return false;
  checkUnitQuaternion(*gt_, v, 3);
  g->t_ns = t;
  g->T_w_i0 = poseFrom(v, 0, 3);
  if (v.size() >= 16) {
    g->v_w_i0 = Eigen::Vector3d(v[7], v[8], v[9]);
    g->b_g = Eigen::Vector3d(v[10], v[11], v[12]);
    g->b_a = Eigen::Vector3d(v[13], v[14], v[15]);
  }
  const SE3d T_i0_c0 = calib_.imus.empty() ? SE3d() : calib_.imus[0].T_c_i.inverse();
  g->T_w_c0 = g->T_w_i0 * T_i0_c0;
  return true;
}

}  // namespace trocar
