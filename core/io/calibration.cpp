#include "core/io/calibration.h"

#include <yaml-cpp/yaml.h>

#include <cmath>
#include <fstream>
#include <sstream>

#include "core/util/error.h"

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

/// Strict accessors: a missing or malformed field names the file, line and key.
class Fields {
 public:
  Fields(std::string file) : file_(std::move(file)) {}
  YAML::Node child(const YAML::Node& n, const std::string& key, const std::string& path) const {
    if (!n.IsMap()) fail(n, path, "expected a map");
    YAML::Node c = n[key];
    if (!c) fail(n, path.empty() ? key : path + "." + key, "missing");
    return c;
  }
  double num(const YAML::Node& n, const std::string& key, const std::string& path) const {
    const YAML::Node c = child(n, key, path);
    try {
      const double v = c.as<double>();
      if (!std::isfinite(v)) fail(c, join(path, key), "must be finite");
      return v;
    } catch (const YAML::Exception&) {
      fail(c, join(path, key), "expected a number");
    }
  }
  Eigen::VectorXd vec(const YAML::Node& n, const std::string& key, const std::string& path,
                      int size) const {
    const YAML::Node c = child(n, key, path);
    if (!c.IsSequence() || static_cast<int>(c.size()) != size) {
      fail(c, join(path, key), "expected a list of " + std::to_string(size) + " numbers");
    }
    Eigen::VectorXd v(size);
    for (int i = 0; i < size; ++i) {
      try {
        v[i] = c[i].as<double>();
      } catch (const YAML::Exception&) {
        fail(c, join(path, key), "expected numbers");
      }
      if (!std::isfinite(v[i])) fail(c, join(path, key), "must be finite");
    }
    return v;
  }
  SE3d pose(const YAML::Node& n, const std::string& key, const std::string& path) const {
    const YAML::Node c = child(n, key, path);
    if (!c.IsSequence() || c.size() != 4) fail(c, join(path, key), "expected a 4x4 matrix");
    Eigen::Matrix4d M;
    for (int r = 0; r < 4; ++r) {
      YAML::Node row = c[r];
      if (!row.IsSequence() || row.size() != 4) fail(c, join(path, key), "expected a 4x4 matrix");
      for (int k = 0; k < 4; ++k) M(r, k) = row[k].as<double>();
    }
    const Eigen::Matrix3d R = M.topLeftCorner<3, 3>();
    if ((R.transpose() * R - Eigen::Matrix3d::Identity()).norm() > 1e-6 || R.determinant() < 0) {
      fail(c, join(path, key), "rotation part is not a rotation");
    }
    return SE3d::fromMatrix(M);
  }
  PinholeRadtan camera(const YAML::Node& n, const std::string& key) const {
    const YAML::Node c = child(n, key, "");
    PinholeRadtan cam;
    const Eigen::VectorXd res = vec(c, "resolution", key, 2);
    cam.width = static_cast<int>(res[0]), cam.height = static_cast<int>(res[1]);
    if (cam.width <= 0 || cam.height <= 0) fail(c, key + ".resolution", "must be positive");
    const Eigen::VectorXd k = vec(c, "intrinsics", key, 4);
    cam.fx = k[0], cam.fy = k[1], cam.cx = k[2], cam.cy = k[3];
    if (cam.fx <= 0 || cam.fy <= 0) fail(c, key + ".intrinsics", "focal lengths must be > 0");
    const Eigen::VectorXd d = vec(c, "distortion_k1_k2_p1_p2_k3", key, 5);
    cam.k1 = d[0], cam.k2 = d[1], cam.p1 = d[2], cam.p2 = d[3], cam.k3 = d[4];
    cam.finalize();
    return cam;
  }
  [[noreturn]] void fail(const YAML::Node& n, const std::string& key, const std::string& msg) const {
    throw InputError(where(file_, n.Mark().line + 1, key) + ": " + msg);
  }
  static std::string join(const std::string& a, const std::string& b) {
    return a.empty() ? b : a + "." + b;
  }

 private:
  std::string file_;
};

}  // namespace

void writeCalibration(const std::string& path, const SequenceCalibration& c) {
  YAML::Emitter e;
  e.SetDoublePrecision(17);
  e << YAML::Comment("trocar sequence calibration. Frames: w = world with the trocar at the origin, z against gravity; c0/c1 = left/right camera; i<k> = IMU board k. T_a_b maps points of b into a. Time: stamp = true time + time_offset_ns.");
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

SequenceCalibration readCalibration(const std::string& path) {
  std::ifstream in(path);
  if (!in) throw InputError(path + ": missing calibration (cannot open)");
  std::stringstream ss;
  ss << in.rdbuf();
  YAML::Node root;
  try {
    root = YAML::Load(ss.str());
  } catch (const YAML::ParserException& e) {
    throw InputError(where(path, e.mark.line + 1) + ": " + e.msg);
  }
  const Fields f(path);
  if (!root.IsMap()) f.fail(root, "", "expected a map");
  SequenceCalibration c;
  c.camera_rate_hz = f.num(root, "camera_rate_hz", "");
  if (c.camera_rate_hz <= 0) f.fail(root["camera_rate_hz"], "camera_rate_hz", "must be > 0");
  c.rig.cam0 = f.camera(root, "cam0");
  c.rig.cam1 = f.camera(root, "cam1");
  c.rig.T_c0_c1 = f.pose(root, "T_c0_c1", "");
  const YAML::Node shaft = f.child(root, "shaft", "");
  const Eigen::Vector3d d_c = f.vec(shaft, "d_c", "shaft", 3);
  if (d_c.norm() < 1e-6) f.fail(shaft, "shaft.d_c", "must not be zero");
  c.constraint = TrocarConstraint(f.vec(shaft, "o_c", "shaft", 3), d_c);
  c.p_w_trocar = f.vec(root, "p_w_trocar", "", 3);
  c.g_w = f.vec(root, "g_w", "", 3);
  c.m_w = f.vec(root, "m_w_ut", "", 3);
  c.ir_time_offset_ns = static_cast<int64_t>(f.num(root, "ir_time_offset_ns", ""));
  const YAML::Node imus = f.child(root, "imus", "");
  if (!imus.IsSequence()) f.fail(imus, "imus", "expected a list");
  for (size_t k = 0; k < imus.size(); ++k) {
    const std::string p = "imus[" + std::to_string(k) + "]";
    const YAML::Node n = imus[k];
    ImuCalibration imu;
    imu.T_c_i = f.pose(n, "T_c_i", p);
    imu.time_offset_ns = static_cast<int64_t>(f.num(n, "time_offset_ns", p));
    imu.rate_hz = f.num(n, "rate_hz", p);
    imu.mag_rate_hz = f.num(n, "mag_rate_hz", p);
    if (imu.rate_hz <= 0 || imu.mag_rate_hz <= 0) f.fail(n, p + ".rate_hz", "rates must be > 0");
    imu.intrinsics.b_g = f.vec(n, "b_g", p, 3);
    imu.intrinsics.b_a = f.vec(n, "b_a", p, 3);
    imu.intrinsics.d_a = f.num(n, "d_a", p);
    imu.intrinsics.b_m = f.vec(n, "b_m", p, 3);
    imu.intrinsics.d_m = f.num(n, "d_m", p);
    if (imu.intrinsics.d_a <= 0 || imu.intrinsics.d_m <= 0) f.fail(n, p + ".d_a", "scales must be > 0");
    imu.noise.gyro_noise_density = f.num(n, "gyro_noise_density", p);
    imu.noise.gyro_random_walk = f.num(n, "gyro_random_walk", p);
    imu.noise.accel_noise_density = f.num(n, "accel_noise_density", p);
    imu.noise.accel_random_walk = f.num(n, "accel_random_walk", p);
    imu.noise.mag_noise_ut = f.num(n, "mag_noise_ut", p);
    c.imus.push_back(imu);
  }
  return c;
}

namespace {

// One camera of a Kalibr camchain: pinhole with radtan (k1 k2 r1 r2) or no distortion.
PinholeRadtan kalibrCamera(const Fields& f, const YAML::Node& root, const std::string& key) {
  const YAML::Node c = f.child(root, key, "");
  const YAML::Node model = f.child(c, "camera_model", key);
  if (model.as<std::string>("") != "pinhole")
    f.fail(model, key + ".camera_model", "only pinhole cameras are supported, got '" + model.as<std::string>("") + "'");
  PinholeRadtan cam;
  const Eigen::VectorXd res = f.vec(c, "resolution", key, 2);
  cam.width = static_cast<int>(res[0]), cam.height = static_cast<int>(res[1]);
  if (cam.width <= 0 || cam.height <= 0) f.fail(c, key + ".resolution", "must be positive");
  const Eigen::VectorXd k = f.vec(c, "intrinsics", key, 4);
  cam.fx = k[0], cam.fy = k[1], cam.cx = k[2], cam.cy = k[3];
  if (cam.fx <= 0 || cam.fy <= 0) f.fail(c, key + ".intrinsics", "focal lengths must be > 0");
  const YAML::Node dm = c["distortion_model"];
  const std::string model_name = dm ? dm.as<std::string>("") : "none";
  if (model_name == "radtan") {
    const Eigen::VectorXd d = f.vec(c, "distortion_coeffs", key, 4);
    cam.k1 = d[0], cam.k2 = d[1], cam.p1 = d[2], cam.p2 = d[3];
  } else if (model_name != "none") {
    f.fail(dm, key + ".distortion_model", "only radtan (or none) is supported, got '" + model_name + "'");
  }
  cam.finalize();
  return cam;
}

SequenceCalibration readKalibrCamchain(const std::string& path, const YAML::Node& root) {
  const Fields f(path);
  SequenceCalibration c;
  c.rig.cam0 = kalibrCamera(f, root, "cam0");
  c.rig.cam1 = kalibrCamera(f, root, "cam1");
  c.rig.T_c0_c1 = f.pose(f.child(root, "cam1", ""), "T_cn_cnm1", "cam1").inverse();  // T_c1_c0
  return c;
}

}  // namespace

SequenceCalibration readRigCalibration(const std::string& path) {
  YAML::Node root;
  try {
    root = YAML::LoadFile(path);
  } catch (const YAML::BadFile&) {
    throw InputError(path + ": missing calibration (cannot open)");
  } catch (const YAML::ParserException& e) {
    throw InputError(where(path, e.mark.line + 1) + ": " + e.msg);
  }
  if (root.IsMap() && root["format"]) return readCalibration(path);
  if (root.IsMap() && root["cam0"] && root["cam0"].IsMap() && root["cam0"]["camera_model"])
    return readKalibrCamchain(path, root);
  throw InputError(path + ": neither a trocar-calibration-1 file (format:) nor a Kalibr camchain "
                   "(cam0.camera_model:)");
}

}  // namespace trocar
