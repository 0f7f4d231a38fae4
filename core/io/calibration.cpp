#include "core/io/calibration.h"

#include <sys/stat.h>
#include <yaml-cpp/yaml.h>

#include <Eigen/Eigenvalues>
#include <cerrno>
#include <charconv>
#include <cmath>
#include <fstream>
#include <initializer_list>
#include <limits>
#include <set>
#include <sstream>

#include "core/io/csv.h"
#include "core/util/error.h"
#include "core/util/yaml_file.h"

namespace trocar {

namespace {

void emitVec(YAML::Emitter& e, const Eigen::VectorXd& v) {
  e << YAML::Flow << YAML::BeginSeq;
  for (int i = 0; i < v.size(); ++i) e << v[i];
  e << YAML::EndSeq;
}

void emitPose(YAML::Emitter& e, const SE3d& T) {
  const Eigen::Matrix4d M = T.matrix();
  e << YAML::BeginSeq;
  for (int r = 0; r < 4; ++r) emitVec(e, M.row(r).transpose());
  e << YAML::EndSeq;
}

void emitCamera(YAML::Emitter& e, const PinholeRadtan& c) {
  e << YAML::BeginMap;
  e << YAML::Key << "resolution" << YAML::Value << YAML::Flow << YAML::BeginSeq << c.width
    << c.height << YAML::EndSeq;
  e << YAML::Key << "intrinsics" << YAML::Value;
  emitVec(e, Eigen::Vector4d(c.fx, c.fy, c.cx, c.cy));
  e << YAML::Key << "distortion_k1_k2_p1_p2_k3" << YAML::Value;
  emitVec(e, (Eigen::VectorXd(5) << c.k1, c.k2, c.p1, c.p2, c.k3).finished());
  e << YAML::EndMap;
}

// Sane ranges: wide enough for any real or simulated rig, narrow enough that a typo (or a
// value in the wrong unit) is caught here rather than as a wrong pose.
constexpr double kMaxFocalPx = 1e5;
constexpr double kMaxDistortion = 10;  // |k1..k3|, |p1|, |p2|
constexpr int kMaxImageSide = 16384;
constexpr int64_t kMaxTimeOffsetNs = 3'600'000'000'000;  // ±1 hour (also: no int64 overflow)
constexpr double kMaxTranslationM = 10;                  // extrinsics, shaft point, trocar
constexpr double kMaxRateHz = 10000;

/// Strict accessors, as strict as trocard's configuration: a missing, unknown, duplicate,
/// malformed or out-of-range field names the file, the line and the key.
class Fields {
 public:
  explicit Fields(std::string file) : file_(std::move(file)) {}

  /// `n` is a map whose keys are all among `known` (an empty list: any key), each once.
  void keys(const YAML::Node& n, const std::string& path,
            std::initializer_list<const char*> known) const {
    if (!n.IsMap()) fail(n, path, "expected a map");
    std::set<std::string> seen;
    for (const auto& kv : n) {
      const std::string key = kv.first.Scalar();
      const std::string at = join(path, key);
      if (!seen.insert(key).second) fail(kv.first, at, "duplicate key");
      bool ok = known.size() == 0;
      for (const char* k : known) ok |= key == k;
      if (!ok) fail(kv.first, at, "unknown key");
    }
  }
  YAML::Node child(const YAML::Node& n, const std::string& key, const std::string& path) const {
    if (!n.IsMap()) fail(n, path, "expected a map");
    YAML::Node c = n[key];
    if (!c) fail(n, join(path, key), "missing");
    return c;
  }
  /// A plain (unquoted) finite number in [lo, hi].
  double num(const YAML::Node& n, const std::string& key, const std::string& path, double lo,
             double hi) const {
    const YAML::Node c = child(n, key, path);
    return number(c, join(path, key), lo, hi);
  }
  /// As num, and > 0.
  double positive(const YAML::Node& n, const std::string& key, const std::string& path,
                  double hi) const {
    const double v = num(n, key, path, 0, hi);
    if (v <= 0) fail(n[key], join(path, key), "must be > 0");
    return v;
  }
  /// A decimal integer in [lo, hi] (read as an integer: no rounding through a double).
  int64_t integer(const YAML::Node& c, const std::string& at, int64_t lo, int64_t hi) const {
    const std::string& s = plain(c) ? c.Scalar() : std::string();
    int64_t v = 0;
    const auto [end, ec] = std::from_chars(s.data(), s.data() + s.size(), v);
    if (s.empty() || ec == std::errc::invalid_argument || end != s.data() + s.size())
      fail(c, at, "expected an integer, got " + shown(c));
    if (ec == std::errc::result_out_of_range || v < lo || v > hi)
      fail(c, at,
           "out of range: " + s + " (expected " + std::to_string(lo) + ".." + std::to_string(hi) +
               ")");
    return v;
  }
  int64_t timeOffset(const YAML::Node& n, const std::string& key, const std::string& path) const {
    return integer(child(n, key, path), join(path, key), -kMaxTimeOffsetNs, kMaxTimeOffsetNs);
  }
  /// A list of `size` numbers, each within ±max_abs.
  Eigen::VectorXd vec(const YAML::Node& n, const std::string& key, const std::string& path,
                      int size, double max_abs) const {
    const YAML::Node c = child(n, key, path);
    const std::string at = join(path, key);
    if (!c.IsSequence() || static_cast<int>(c.size()) != size)
      fail(c, at, "expected a list of " + std::to_string(size) + " numbers");
    Eigen::VectorXd v(size);
    for (int i = 0; i < size; ++i) v[i] = number(c[i], at, -max_abs, max_abs, "must be within ±");
    return v;
  }
  /// A symmetric 3x3 matrix, row-major as 9 numbers, of determinant 1 and axes within
  /// [0.5, 2] (the magnetometer's soft iron).
  Eigen::Matrix3d softIron(const YAML::Node& n, const std::string& key,
                           const std::string& path) const {
    const Eigen::VectorXd v = vec(n, key, path, 9, 2);
    Eigen::Matrix3d S;
    for (int i = 0; i < 9; ++i) S(i / 3, i % 3) = v[i];
    const YAML::Node c = child(n, key, path);
    if ((S - S.transpose()).cwiseAbs().maxCoeff() > 1e-9) fail(c, join(path, key), "not symmetric");
    const Eigen::Vector3d ax = Eigen::SelfAdjointEigenSolver<Eigen::Matrix3d>(S).eigenvalues();
    if (ax.minCoeff() < 0.5 || ax.maxCoeff() > 2)
      fail(c, join(path, key), "its axes must be within [0.5, 2]");
    if (std::abs(S.determinant() - 1) > 1e-6)
      fail(c, join(path, key), "its determinant must be 1 (the scale is d_m's)");
    return S;
  }
  /// A 4x4 rigid transform: finite, its rotation orthonormal, its last row 0 0 0 1.
  SE3d pose(const YAML::Node& n, const std::string& key, const std::string& path) const {
    const YAML::Node c = child(n, key, path);
    const std::string at = join(path, key);
    if (!c.IsSequence() || c.size() != 4) fail(c, at, "expected a 4x4 matrix");
    Eigen::Matrix4d M;
    for (int r = 0; r < 4; ++r) {
      const YAML::Node row = c[r];
      if (!row.IsSequence() || row.size() != 4) fail(c, at, "expected a 4x4 matrix");
      for (int k = 0; k < 4; ++k) M(r, k) = number(row[k], at, -kMaxTranslationM, kMaxTranslationM);
    }
    const Eigen::Matrix3d R = M.topLeftCorner<3, 3>();
    if ((R.transpose() * R - Eigen::Matrix3d::Identity()).norm() > 1e-6 || R.determinant() < 0)
      fail(c, at, "rotation part is not a rotation");
    if ((M.row(3) - Eigen::RowVector4d(0, 0, 0, 1)).norm() > 1e-9)
      fail(c, at, "last row must be 0 0 0 1");
    return SE3d::fromMatrix(M);
  }
  /// Resolution and pinhole intrinsics of camera `key` (no distortion yet).
  PinholeRadtan pinhole(const YAML::Node& c, const std::string& key) const {
    PinholeRadtan cam;
    const YAML::Node res = child(c, "resolution", key);
    if (!res.IsSequence() || res.size() != 2)
      fail(res, key + ".resolution", "expected a list of 2 integers");
    cam.width = static_cast<int>(integer(res[0], key + ".resolution", 1, kMaxImageSide));
    cam.height = static_cast<int>(integer(res[1], key + ".resolution", 1, kMaxImageSide));
    const Eigen::VectorXd k = vec(c, "intrinsics", key, 4, std::numeric_limits<double>::max());
    cam.fx = k[0], cam.fy = k[1], cam.cx = k[2], cam.cy = k[3];
    const YAML::Node at = c["intrinsics"];
    if (!(cam.fx > 0 && cam.fx <= kMaxFocalPx && cam.fy > 0 && cam.fy <= kMaxFocalPx))
      fail(at, key + ".intrinsics", "focal lengths must be in (0, 1e5] px");
    const double w = cam.width, h = cam.height;
    if (std::abs(cam.cx - w / 2) > 2.5 * w || std::abs(cam.cy - h / 2) > 2.5 * h)
      fail(at, key + ".intrinsics", "principal point must lie within 2 image sizes of the image");
    return cam;
  }
  /// `n` distortion coefficients, each |k| < 10.
  Eigen::VectorXd distortion(const YAML::Node& c, const std::string& key, const std::string& path,
                             int n) const {
    return vec(c, key, path, n, kMaxDistortion);
  }
  [[noreturn]] void fail(const YAML::Node& n, const std::string& key, const std::string& msg) const {
    throw InputError(where(file_, n.Mark().line + 1, key) + ": " + msg);
  }
  static std::string join(const std::string& a, const std::string& b) {
    return a.empty() ? b : a + "." + b;
  }

 private:
  // Numbers must be plain: a quoted "42" is a string, so a typo shows (as in trocard.yaml).
  static bool plain(const YAML::Node& c) { return c.IsScalar() && c.Tag() != "!"; }
  static std::string shown(const YAML::Node& c) {
    if (c.IsNull()) return "nothing";
    if (c.IsMap()) return "a map";
    if (c.IsSequence()) return "a list";
    const std::string s = c.Scalar().size() > 40 ? c.Scalar().substr(0, 40) + "..." : c.Scalar();
    return (c.Tag() == "!" ? "the string '" : "'") + s + "'";
  }
  double number(const YAML::Node& c, const std::string& at, double lo, double hi,
                const char* within = nullptr) const {
    double v = 0;
    if (!plain(c) || !YAML::convert<double>::decode(c, v))
      fail(c, at, "expected a number, got " + shown(c));
    if (!std::isfinite(v)) fail(c, at, "must be finite");
    if (v < lo || v > hi) {
      if (within) fail(c, at, within + formatDouble(hi) + ", got " + c.Scalar());
      fail(c, at,
           "out of range: " + c.Scalar() + " (expected " + formatDouble(lo) + ".." +
               formatDouble(hi) + ")");
    }
    return v;
  }

  std::string file_;
};

}  // namespace

void writeCalibration(const std::string& path, const SequenceCalibration& c) {
  YAML::Emitter e;
  e.SetDoublePrecision(17);
  e << YAML::Comment(
      "trocar sequence calibration. Frames: w = world with the trocar at the origin, z against "
      "gravity; c0/c1 = left/right camera; i<k> = IMU board k; m = the IR tracker's marker. T_a_b "
      "maps points of b into a. Time: stamp = true time + time_offset_ns.");
  e << YAML::BeginMap;
  e << YAML::Key << "format" << YAML::Value << "trocar-calibration-1";
  e << YAML::Key << "camera_rate_hz" << YAML::Value << c.camera_rate_hz;
  e << YAML::Key << "cam0" << YAML::Value;
  emitCamera(e, c.rig.cam0);
  e << YAML::Key << "cam1" << YAML::Value;
  emitCamera(e, c.rig.cam1);
  e << YAML::Key << "T_c0_c1" << YAML::Value;
  emitPose(e, c.rig.T_c0_c1);
  e << YAML::Key << "shaft" << YAML::Value << YAML::BeginMap;
  e << YAML::Key << "o_c" << YAML::Value;
  emitVec(e, c.constraint.o_c());
  e << YAML::Key << "d_c" << YAML::Value;
  emitVec(e, c.constraint.d_c());
  e << YAML::EndMap;
  e << YAML::Key << "p_w_trocar" << YAML::Value;
  emitVec(e, c.p_w_trocar);
  e << YAML::Key << "g_w" << YAML::Value;
  emitVec(e, c.g_w);
  e << YAML::Key << "m_w_ut" << YAML::Value;
  emitVec(e, c.m_w);
  e << YAML::Key << "ir_time_offset_ns" << YAML::Value << c.ir_time_offset_ns;
  e << YAML::Key << "T_c_m" << YAML::Value;
  emitPose(e, c.T_c_m);
  e << YAML::Key << "imus" << YAML::Value << YAML::BeginSeq;
  for (const ImuCalibration& imu : c.imus) {
    e << YAML::BeginMap;
    e << YAML::Key << "T_c_i" << YAML::Value;
    emitPose(e, imu.T_c_i);
    e << YAML::Key << "time_offset_ns" << YAML::Value << imu.time_offset_ns;
    e << YAML::Key << "rate_hz" << YAML::Value << imu.rate_hz;
    e << YAML::Key << "mag_rate_hz" << YAML::Value << imu.mag_rate_hz;
    e << YAML::Key << "b_g" << YAML::Value;
    emitVec(e, imu.intrinsics.b_g);
    e << YAML::Key << "b_a" << YAML::Value;
    emitVec(e, imu.intrinsics.b_a);
    e << YAML::Key << "d_a" << YAML::Value << imu.intrinsics.d_a;
    e << YAML::Key << "b_m" << YAML::Value;
    emitVec(e, imu.intrinsics.b_m);
    e << YAML::Key << "d_m" << YAML::Value << imu.intrinsics.d_m;
    if (!imu.intrinsics.mag_soft_iron.isIdentity(0)) {
      const Eigen::Matrix3d& S = imu.intrinsics.mag_soft_iron;
      e << YAML::Key << "mag_soft_iron" << YAML::Value << YAML::Flow << YAML::BeginSeq;
      for (int i = 0; i < 9; ++i) e << S(i / 3, i % 3);
      e << YAML::EndSeq;
    }
    e << YAML::Key << "gyro_noise_density" << YAML::Value << imu.noise.gyro_noise_density;
    e << YAML::Key << "gyro_random_walk" << YAML::Value << imu.noise.gyro_random_walk;
    e << YAML::Key << "accel_noise_density" << YAML::Value << imu.noise.accel_noise_density;
    e << YAML::Key << "accel_random_walk" << YAML::Value << imu.noise.accel_random_walk;
    e << YAML::Key << "mag_noise_ut" << YAML::Value << imu.noise.mag_noise_ut;
    e << YAML::EndMap;
  }
  e << YAML::EndSeq;
  e << YAML::EndMap;
  std::ofstream out(path);
  out << e.c_str() << "\n";
  if (!out) throw InputError(path + ": cannot write");
}

namespace {

// The file's one YAML document (a second one would be silently ignored: refused).
// Read as trocard reads its configuration: a FIFO (which would block start-up for ever), a
// device or a directory is refused before a byte is read.
YAML::Node loadDocument(const std::string& path) {
  struct stat st {};
  if (stat(path.c_str(), &st) != 0 && errno == ENOENT)
    throw InputError(path + ": missing calibration (cannot open)");
  const std::string text = readRegularFile(path, "calibration", size_t{1} << 20);
  std::vector<YAML::Node> docs;
  try {
    docs = YAML::LoadAll(text);
  } catch (const YAML::ParserException& e) {
    throw InputError(where(path, e.mark.line + 1) + ": " + e.msg);
  }
  if (docs.empty()) throw InputError(path + ": empty (expected a calibration)");
  if (docs.size() > 1) {
    throw InputError(where(path, docs[1].Mark().line + 1) +
                     ": a second document (one calibration per file)");
  }
  return docs[0];
}

PinholeRadtan ourCamera(const Fields& f, const YAML::Node& root, const std::string& key) {
  const YAML::Node c = f.child(root, key, "");
  f.keys(c, key, {"resolution", "intrinsics", "distortion_k1_k2_p1_p2_k3"});
  PinholeRadtan cam = f.pinhole(c, key);
  const Eigen::VectorXd d = f.distortion(c, "distortion_k1_k2_p1_p2_k3", key, 5);
  cam.k1 = d[0], cam.k2 = d[1], cam.p1 = d[2], cam.p2 = d[3], cam.k3 = d[4];
  cam.finalize();
  return cam;
}

ImuCalibration readImu(const Fields& f, const YAML::Node& n, const std::string& p) {
  f.keys(n, p,
         {"T_c_i", "time_offset_ns", "rate_hz", "mag_rate_hz", "b_g", "b_a", "d_a", "b_m", "d_m",
          "mag_soft_iron", "gyro_noise_density", "gyro_random_walk", "accel_noise_density",
          "accel_random_walk", "mag_noise_ut"});
  ImuCalibration imu;
  imu.T_c_i = f.pose(n, "T_c_i", p);
  imu.time_offset_ns = f.timeOffset(n, "time_offset_ns", p);
  imu.rate_hz = f.positive(n, "rate_hz", p, kMaxRateHz);
  imu.mag_rate_hz = f.positive(n, "mag_rate_hz", p, kMaxRateHz);
  imu.intrinsics.b_g = f.vec(n, "b_g", p, 3, 10);    // rad/s
  imu.intrinsics.b_a = f.vec(n, "b_a", p, 3, 50);    // m/s²
  imu.intrinsics.d_a = f.num(n, "d_a", p, 0.5, 2);   // scale divisors, as the simulator's
  imu.intrinsics.b_m = f.vec(n, "b_m", p, 3, 1000);  // µT
  imu.intrinsics.d_m = f.num(n, "d_m", p, 0.5, 2);
  if (n["mag_soft_iron"]) imu.intrinsics.mag_soft_iron = f.softIron(n, "mag_soft_iron", p);
  // >= 0, not > 0: a noiseless simulation writes 0 (nothing divides by them).
  imu.noise.gyro_noise_density = f.num(n, "gyro_noise_density", p, 0, 1);
  imu.noise.gyro_random_walk = f.num(n, "gyro_random_walk", p, 0, 1);
  imu.noise.accel_noise_density = f.num(n, "accel_noise_density", p, 0, 10);
  imu.noise.accel_random_walk = f.num(n, "accel_random_walk", p, 0, 10);
  imu.noise.mag_noise_ut = f.num(n, "mag_noise_ut", p, 0, 100);
  return imu;
}

SequenceCalibration readOurs(const std::string& path, const YAML::Node& root) {
  const Fields f(path);
  f.keys(root, "",
         {"format", "camera_rate_hz", "cam0", "cam1", "T_c0_c1", "shaft", "p_w_trocar", "g_w",
          "m_w_ut", "ir_time_offset_ns", "T_c_m", "imus"});
  const YAML::Node format = f.child(root, "format", "");
  if (!format.IsScalar() || format.Scalar() != "trocar-calibration-1")
    f.fail(format, "format",
           "expected trocar-calibration-1, got '" + format.as<std::string>("") + "'");
  SequenceCalibration c;
  c.camera_rate_hz = f.positive(root, "camera_rate_hz", "", 1000);
  c.rig.cam0 = ourCamera(f, root, "cam0");
  c.rig.cam1 = ourCamera(f, root, "cam1");
  c.rig.T_c0_c1 = f.pose(root, "T_c0_c1", "");
  const YAML::Node shaft = f.child(root, "shaft", "");
  f.keys(shaft, "shaft", {"o_c", "d_c"});
  const Eigen::Vector3d d_c = f.vec(shaft, "d_c", "shaft", 3, 1e3);
  if (d_c.norm() < 1e-6) f.fail(shaft, "shaft.d_c", "must not be zero");
  c.constraint = TrocarConstraint(f.vec(shaft, "o_c", "shaft", 3, kMaxTranslationM), d_c);
  c.p_w_trocar = f.vec(root, "p_w_trocar", "", 3, kMaxTranslationM);
  c.g_w = f.vec(root, "g_w", "", 3, 20);
  if (c.g_w.norm() < 9 || c.g_w.norm() > 10.5)
    f.fail(root["g_w"], "g_w",
           "|g| must be in [9, 10.5] m/s² (Earth's gravity), got " + formatDouble(c.g_w.norm()));
  c.m_w = f.vec(root, "m_w_ut", "", 3, 1000);
  c.ir_time_offset_ns = f.timeOffset(root, "ir_time_offset_ns", "");
  if (root["T_c_m"]) c.T_c_m = f.pose(root, "T_c_m", "");  // optional: files before it had none
  const YAML::Node imus = f.child(root, "imus", "");
  if (!imus.IsSequence()) f.fail(imus, "imus", "expected a list");
  for (size_t k = 0; k < imus.size(); ++k)
    c.imus.push_back(readImu(f, imus[k], "imus[" + std::to_string(k) + "]"));
  return c;
}

}  // namespace

SequenceCalibration readCalibration(const std::string& path) {
  return readOurs(path, loadDocument(path));
}

namespace {

// One camera of a Kalibr camchain: pinhole with radtan (k1 k2 r1 r2) or no distortion. Its
// other keys (rostopic, T_cam_imu, ...) are not ours to refuse; duplicates are.
PinholeRadtan kalibrCamera(const Fields& f, const YAML::Node& root, const std::string& key) {
  const YAML::Node c = f.child(root, key, "");
  f.keys(c, key, {});
  const YAML::Node model = f.child(c, "camera_model", key);
  if (model.as<std::string>("") != "pinhole")
    f.fail(model, key + ".camera_model", "only pinhole cameras are supported, got '" + model.as<std::string>("") + "'");
  PinholeRadtan cam = f.pinhole(c, key);
  const YAML::Node dm = c["distortion_model"];
  const std::string model_name = dm ? dm.as<std::string>("") : "none";
  if (model_name == "radtan") {
    const Eigen::VectorXd d = f.distortion(c, "distortion_coeffs", key, 4);
    cam.k1 = d[0], cam.k2 = d[1], cam.p1 = d[2], cam.p2 = d[3];
  } else if (model_name != "none") {
    f.fail(dm, key + ".distortion_model", "only radtan (or none) is supported, got '" + model_name + "'");
  }
  cam.finalize();
  return cam;
}

SequenceCalibration readKalibrCamchain(const std::string& path, const YAML::Node& root) {
  const Fields f(path);
  f.keys(root, "", {});
  SequenceCalibration c;
  c.rig.cam0 = kalibrCamera(f, root, "cam0");
  c.rig.cam1 = kalibrCamera(f, root, "cam1");
  c.rig.T_c0_c1 = f.pose(f.child(root, "cam1", ""), "T_cn_cnm1", "cam1").inverse();  // T_c1_c0
  return c;
}

}  // namespace

SequenceCalibration readRigCalibration(const std::string& path) {
  const YAML::Node root = loadDocument(path);
  if (root.IsMap() && root["format"]) return readOurs(path, root);
  if (root.IsMap() && root["cam0"] && root["cam0"].IsMap() && root["cam0"]["camera_model"])
    return readKalibrCamchain(path, root);
  throw InputError(path + ": neither a trocar-calibration-1 file (format:) nor a Kalibr camchain "
                   "(cam0.camera_model:)");
}

namespace {

// A Kalibr camchain into `c`: the cameras and T_c0_c1, and, when it is a camera-IMU chain,
// imu0's T_c_i (T_cam_imu of cam0) and time offset (timeshift_cam_imu: t_imu = t_cam + shift,
// our time_offset_ns). Boards are added as needed.
void importKalibrCamchain(const std::string& path, const YAML::Node& root, SequenceCalibration* c) {
  const Fields f(path);
  const SequenceCalibration cams = readKalibrCamchain(path, root);
  c->rig = cams.rig;
  const YAML::Node cam0 = root["cam0"];
  if (cam0["T_cam_imu"]) {
    if (c->imus.empty()) c->imus.resize(1);
    c->imus[0].T_c_i = f.pose(cam0, "T_cam_imu", "cam0");
  }
  if (cam0["timeshift_cam_imu"]) {
    if (c->imus.empty()) c->imus.resize(1);
    const double s = f.num(cam0, "timeshift_cam_imu", "cam0", -3600, 3600);
    c->imus[0].time_offset_ns = static_cast<int64_t>(std::llround(s * 1e9));
  }
}

// A Kalibr IMU chain into `c`: each imuN's noise figures, rate and time offset, its pose
// against imu0 (T_i_b, the body being imu0; so imu0 must already be placed in c0, by the
// camchain, for the others to be), and our raw-reading keys when present.
void importKalibrImu(const std::string& path, const YAML::Node& root, SequenceCalibration* c) {
  const Fields f(path);
  f.keys(root, "", {});
  for (int i = 0; root["imu" + std::to_string(i)]; ++i) {
    const std::string key = "imu" + std::to_string(i);
    const YAML::Node n = root[key];
    f.keys(n, key,
           {"T_i_b", "accelerometer_noise_density", "accelerometer_random_walk",
            "gyroscope_noise_density", "gyroscope_random_walk", "model", "rostopic", "time_offset",
            "update_rate", "trocar_gyroscope_bias", "trocar_accelerometer_bias",
            "trocar_accelerometer_scale_divisor"});
    if (c->imus.size() <= static_cast<size_t>(i)) c->imus.resize(static_cast<size_t>(i) + 1);
    ImuCalibration& b = c->imus[static_cast<size_t>(i)];
    b.noise.accel_noise_density = f.num(n, "accelerometer_noise_density", key, 0, 10);
    b.noise.accel_random_walk = f.num(n, "accelerometer_random_walk", key, 0, 10);
    b.noise.gyro_noise_density = f.num(n, "gyroscope_noise_density", key, 0, 1);
    b.noise.gyro_random_walk = f.num(n, "gyroscope_random_walk", key, 0, 1);
    if (n["update_rate"]) b.rate_hz = f.positive(n, "update_rate", key, kMaxRateHz);
    if (n["time_offset"])
      b.time_offset_ns =
          static_cast<int64_t>(std::llround(f.num(n, "time_offset", key, -3600, 3600) * 1e9));
    if (n["T_i_b"] && i > 0) b.T_c_i = c->imus[0].T_c_i * f.pose(n, "T_i_b", key).inverse();
    if (n["trocar_gyroscope_bias"])
      b.intrinsics.b_g = f.vec(n, "trocar_gyroscope_bias", key, 3, 10);
    if (n["trocar_accelerometer_bias"])
      b.intrinsics.b_a = f.vec(n, "trocar_accelerometer_bias", key, 3, 50);
    if (n["trocar_accelerometer_scale_divisor"])
      b.intrinsics.d_a = f.num(n, "trocar_accelerometer_scale_divisor", key, 0.5, 2);
  }
}

// A 3x3 or 3x4 matrix of a ROS camera_info file: {rows, cols, data}.
Eigen::MatrixXd rosMatrix(const Fields& f, const YAML::Node& n, const std::string& key, int rows,
                          int cols) {
  const YAML::Node m = f.child(n, key, "");
  f.keys(m, key, {"rows", "cols", "data"});
  const Eigen::VectorXd d = f.vec(m, "data", key, rows * cols, 1e7);
  Eigen::MatrixXd M(rows, cols);
  for (int r = 0; r < rows; ++r)
    for (int k = 0; k < cols; ++k) M(r, k) = d[r * cols + k];
  return M;
}

struct RosCamera {
  PinholeRadtan cam;
  Eigen::Matrix3d R_rect;  ///< rectification_matrix: the camera into the rectified frame
  Eigen::Matrix<double, 3, 4> P;
};

RosCamera readRosCamera(const std::string& path) {
  const YAML::Node n = loadDocument(path);
  const Fields f(path);
  f.keys(n, "",
         {"image_width", "image_height", "camera_name", "camera_matrix", "distortion_model",
          "distortion_coefficients", "rectification_matrix", "projection_matrix"});
  RosCamera r;
  r.cam.width = static_cast<int>(f.positive(n, "image_width", "", kMaxImageSide));
  r.cam.height = static_cast<int>(f.positive(n, "image_height", "", kMaxImageSide));
  const Eigen::MatrixXd K = rosMatrix(f, n, "camera_matrix", 3, 3);
  r.cam.fx = K(0, 0), r.cam.fy = K(1, 1), r.cam.cx = K(0, 2), r.cam.cy = K(1, 2);
  const YAML::Node model = f.child(n, "distortion_model", "");
  if (model.as<std::string>("") != "plumb_bob")
    f.fail(model, "distortion_model",
           "only plumb_bob (k1 k2 p1 p2 k3) is supported, got '" + model.as<std::string>("") + "'");
  const Eigen::MatrixXd D = rosMatrix(f, n, "distortion_coefficients", 1, 5);
  r.cam.k1 = D(0), r.cam.k2 = D(1), r.cam.p1 = D(2), r.cam.p2 = D(3), r.cam.k3 = D(4);
  r.cam.finalize();
  r.R_rect = rosMatrix(f, n, "rectification_matrix", 3, 3);
  r.P = rosMatrix(f, n, "projection_matrix", 3, 4);
  return r;
}

}  // namespace

void importRosStereo(const std::string& left, const std::string& right, SequenceCalibration* c) {
  const RosCamera l = readRosCamera(left), r = readRosCamera(right);
  // Both rectified frames are parallel, the right one B along x: p_rl = p_rr + (B, 0, 0) with
  // P_right(0, 3) = −fx' B. So p_c0 = R1ᵀ (R2 p_c1 + B e_x).
  const double B = -r.P(0, 3) / r.P(0, 0);
  if (!(std::abs(B) > 1e-6 && std::abs(B) < kMaxTranslationM))
    throw InputError(right + ": projection_matrix: its P[0][3] = -fx B gives no baseline (B = " +
                     formatDouble(B) + " m); is this the right camera's file?");
  const Eigen::Matrix3d R = l.R_rect.transpose() * r.R_rect;
  c->rig.cam0 = l.cam;
  c->rig.cam1 = r.cam;
  c->rig.T_c0_c1 = SE3d(SO3d::fromMatrix(R), l.R_rect.transpose() * Eigen::Vector3d(B, 0, 0));
}

void importCalibration(const std::string& path, SequenceCalibration* c) {
  const YAML::Node root = loadDocument(path);
  if (root.IsMap() && root["format"]) {
    *c = readOurs(path, root);
  } else if (root.IsMap() && root["cam0"] && root["cam0"].IsMap() && root["cam0"]["camera_model"]) {
    importKalibrCamchain(path, root, c);
  } else if (root.IsMap() && root["imu0"] && root["imu0"].IsMap()) {
    importKalibrImu(path, root, c);
  } else {
    throw InputError(path +
                     ": not a calibration trocar reads: ours (format:), a Kalibr camchain "
                     "(cam0.camera_model:) or IMU chain (imu0:); a ROS camera_info pair and an "
                     "OpenCV FileStorage file have their own options");
  }
}

}  // namespace trocar
