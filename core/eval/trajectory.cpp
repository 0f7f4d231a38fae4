#include "core/eval/trajectory.h"

#include <charconv>
#include <cinttypes>
#include <cmath>
#include <cstdio>
#include <fstream>

#include "core/io/csv.h"
#include "core/io/euroc.h"
#include "core/odometry/odometry.h"
#include "core/util/error.h"

namespace trocar {

namespace {

std::vector<std::string> splitWhitespace(const std::string& line) {
  std::vector<std::string> out;
  size_t i = 0;
  while (true) {
    i = line.find_first_not_of(" \t", i);
    if (i == std::string::npos) break;
    const size_t j = line.find_first_of(" \t", i);
    out.push_back(line.substr(i, j == std::string::npos ? std::string::npos : j - i));
    if (j == std::string::npos) break;
    i = j;
  }
  return out;
}

bool isDigits(const std::string& s) {
  return s.find_first_not_of("0123456789") == std::string::npos;
}

/// "S[.F]" seconds → ns without going through a double (which cannot hold 1e9 s to the ns).
bool parseSeconds(const std::string& s, int64_t* t_ns) {
  const size_t dot = s.find('.');
  const std::string ip = s.substr(0, dot);
  std::string fp = dot == std::string::npos ? std::string() : s.substr(dot + 1);
  if ((ip.empty() && fp.empty()) || !isDigits(ip) || !isDigits(fp)) return false;
  // int64 ns holds 9.2e9 s; refuse anything near it rather than overflow.
  if (ip.size() > 10 || (!ip.empty() && std::stoll(ip) > 9'000'000'000LL)) return false;
  const bool round_up = fp.size() > 9 && fp[9] >= '5';
  fp.resize(9, '0');
  *t_ns = (ip.empty() ? 0 : std::stoll(ip)) * 1'000'000'000LL + std::stoll(fp) + (round_up ? 1 : 0);
  return true;
}

std::string seconds(int64_t t_ns) {
  char buf[32];
  std::snprintf(buf, sizeof buf, "%" PRId64 ".%09" PRId64, t_ns / 1'000'000'000,
                t_ns % 1'000'000'000);
  return buf;
}

bool parseDouble(const std::string& s, double* v) {
  const auto r = std::from_chars(s.data(), s.data() + s.size(), *v);
  return !s.empty() && r.ec == std::errc() && r.ptr == s.data() + s.size();
}

}  // namespace

Trajectory readTum(const std::string& path) {
  std::ifstream in(path);
  if (!in) throw InputError(path + ": cannot open");
  Trajectory traj;
  std::string line;
  int n = 0;
  while (std::getline(in, line)) {
    ++n;
    if (!line.empty() && line.back() == '\r') line.pop_back();
    const std::vector<std::string> f = splitWhitespace(line);
    if (f.empty() || f[0][0] == '#') continue;
    const std::string at = where(path, n) + ": ";
    if (f.size() != 8) {
      throw InputError(at + "expected 8 fields (t[s] tx ty tz qx qy qz qw), found " +
                       std::to_string(f.size()));
    }
    int64_t t = 0;
    if (!parseSeconds(f[0], &t)) {
      throw InputError(at + "field 1 (t [s]) '" + f[0] + "' is not a time in seconds");
    }
    if (!traj.empty() && t <= traj.t_ns.back()) {
      throw InputError(at + "time " + f[0] + " does not increase (previous " +
                       seconds(traj.t_ns.back()) + ")");
    }
    double v[7];
    for (int k = 0; k < 7; ++k) {
      if (!parseDouble(f[k + 1], &v[k])) {
        throw InputError(at + "field " + std::to_string(k + 2) + " '" + f[k + 1] +
                         "' is not a number");
      }
      if (!std::isfinite(v[k])) {
        throw InputError(at + "field " + std::to_string(k + 2) + " is not finite (" + f[k + 1] +
                         ")");
      }
    }
    const Eigen::Quaterniond q(v[6], v[3], v[4], v[5]);
    if (std::abs(q.norm() - 1.0) > 1e-3) {
      throw InputError(at + "quaternion is not unit (|q| = " + formatDouble(q.norm()) + ")");
    }
    traj.t_ns.push_back(t);
    traj.T_w_c.emplace_back(SO3d(q), Eigen::Vector3d(v[0], v[1], v[2]));
  }
  if (in.bad()) throw InputError(path + ": read error");
  return traj;
}

void writeTum(const std::string& path, const Trajectory& traj) {
  std::ofstream out(path);
  if (!out) throw InputError(path + ": cannot write");
  out << "# t[s] tx ty tz qx qy qz qw (T_w_c)\n";
  for (size_t i = 0; i < traj.size(); ++i) out << tumLine(traj.t_ns[i], traj.T_w_c[i]);
  out.flush();
  if (!out) throw InputError(path + ": write failed");
}

Trajectory readGroundTruth(const std::string& sequence_dir) {
  EurocReader reader(sequence_dir);
  if (!reader.hasGroundTruth()) {
    throw InputError(sequence_dir +
                     ": no ground truth (mav0/state_groundtruth_estimate0/data.csv)");
  }
  Trajectory traj;
  GroundTruthSample g;
  while (reader.nextGroundTruth(&g)) {
    traj.t_ns.push_back(g.t_ns);
    traj.T_w_c.push_back(g.T_w_c0);
  }
  return traj;
}

std::vector<FrameStatus> readStatus(const std::string& path) {
  CsvReader csv(path, 7, 8);  // 8th: why vision rejected the frame (newer files)
  std::vector<FrameStatus> out;
  int64_t t = 0;
  std::vector<std::string> f;
  while (csv.nextText(&t, &f)) {
    const std::string at = where(path, csv.line()) + ": ";
    FrameStatus s;
    s.t_ns = t;
    s.status = f[0];
    if (s.status != "initialising" && s.status != "tracking" && s.status != "degraded" &&
        s.status != "lost") {
      throw InputError(at + "field 2 (status) '" + s.status +
                       "' is not one of initialising, tracking, degraded, lost");
    }
    const auto number = [&](size_t k, const char* name) {
      double v = 0;
      if (!parseDouble(f[k], &v)) {
        throw InputError(at + "field " + std::to_string(k + 2) + " (" + name + ") '" + f[k] +
                         "' is not a number");
      }
      if (std::isinf(v)) {
        throw InputError(at + "field " + std::to_string(k + 2) + " (" + name + ") is infinite");
      }
      return v;
    };
    s.quality = number(1, "quality");
    const std::string& tr = f[2];
    int tracked = 0;
    const auto r = std::from_chars(tr.data(), tr.data() + tr.size(), tracked);
    if (tr.empty() || r.ec != std::errc() || r.ptr != tr.data() + tr.size() || tracked < 0) {
      throw InputError(at + "field 4 (tracked) '" + tr + "' is not a non-negative integer");
    }
    s.tracked = tracked;
    s.p_w_trocar = Eigen::Vector3d(number(3, "p_w_trocar_x"), number(4, "p_w_trocar_y"),
                                   number(5, "p_w_trocar_z"));
    if (f.size() > 6) {
      s.rejection = f[6];
      bool known = false;
      for (int k = 0; k < kRejectionCount; ++k)
        known |= s.rejection == toString(static_cast<Rejection>(k));
      if (!known) {
        throw InputError(at + "field 8 (rejection) '" + s.rejection +
                         "' is not one of images, few-tracks, pnp, pivot, inliers, rms, "
                         "rotation, held-rms or empty");
      }
    }
    out.push_back(s);
  }
  return out;
}

}  // namespace trocar
