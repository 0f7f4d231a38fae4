// trocar calibrate imu | mag: each board's sensor errors under the paper's models (§V-B, Fig. 1)
// from a recording of the scope set down in many orientations (the `imu-calibration`
// scenario): the accelerometer's readings at rest and all the magnetometer's readings lie on a
// sphere once corrected (core/calib/sphere_fit.h); the gyroscope reads its bias at rest.
#include <Eigen/Eigenvalues>
#include <algorithm>
#include <cmath>
#include <cstdio>
#include <string>
#include <vector>

#include "core/calib/rest_intervals.h"
#include "core/calib/sphere_fit.h"
#include "core/eval/calib_plots.h"
#include "core/io/euroc.h"
#include "core/util/error.h"
#include "tools/trocar/calibrate.h"

namespace trocar::cli {
namespace {

constexpr double kDeg = 180 / M_PI;
// Rests whose gravity is this far apart count as different orientations; the fit needs 6.
constexpr double kDistinctRad = 20 / kDeg;
constexpr int kMinOrientations = 6;
// A rest this many of its own σ off the sphere the others fit did not hold still (bumped, or
// slid): dropped (dropOffSphereRest), up to kMaxDropped of them.
constexpr double kOffSphereSigmas = 6;
constexpr double kFitsChi2 = 4;  // chi2/dof below: the rests fit one sphere
constexpr int kMaxDropped = 2;

struct BoardData {
  ImuSeries imu;
  std::vector<int64_t> mag_t;
  std::vector<Eigen::Vector3d> mag;
};

std::vector<BoardData> readBoards(const std::string& seq, size_t boards) {
  EurocReader reader(seq);
  std::vector<BoardData> d(boards);
  SequenceEvent e;
  while (reader.next(&e)) {
    if (e.kind == SequenceEvent::Kind::kImu && e.imu.imu >= 0 &&
        static_cast<size_t>(e.imu.imu) < boards && e.imu.gyro_i.allFinite() &&
        e.imu.accel_i.allFinite()) {
      ImuSeries& s = d[static_cast<size_t>(e.imu.imu)].imu;
      if (!s.t_ns.empty() && e.imu.t_ns <= s.t_ns.back()) continue;  // a repeated stamp
      s.t_ns.push_back(e.imu.t_ns);
      s.gyro.push_back(e.imu.gyro_i);
      s.accel.push_back(e.imu.accel_i);
    } else if (e.kind == SequenceEvent::Kind::kMag && e.mag.imu >= 0 &&
               static_cast<size_t>(e.mag.imu) < boards && e.mag.mag_i.allFinite()) {
      d[static_cast<size_t>(e.mag.imu)].mag_t.push_back(e.mag.t_ns);
      d[static_cast<size_t>(e.mag.imu)].mag.push_back(e.mag.mag_i);
    }
  }
  return d;
}

RestOptions restOptions(const Args& a) {
  RestOptions o;
  o.min_rest_s = a.number("min-rest-s", o.min_rest_s);
  o.accel_std_max = a.number("accel-std-max", o.accel_std_max);
  o.gyro_std_max = a.number("gyro-std-max", o.gyro_std_max);
  if (!(o.min_rest_s >= 0.3 && o.min_rest_s <= 60))
    throw InputError("--min-rest-s: within [0.3, 60]");
  if (!(o.accel_std_max > 0 && o.accel_std_max <= 2))
    throw InputError("--accel-std-max: within (0, 2]");
  if (!(o.gyro_std_max > 0 && o.gyro_std_max <= 0.5))
    throw InputError("--gyro-std-max: within (0, 0.5]");
  return o;
}

// How many of the rests' gravity directions are kDistinctRad or more from all counted before.
int distinctOrientations(const std::vector<RestInterval>& rests) {
  std::vector<Eigen::Vector3d> seen;
  for (const RestInterval& r : rests) {
    const Eigen::Vector3d u = r.accel.normalized();
    if (std::none_of(seen.begin(), seen.end(), [&](const Eigen::Vector3d& v) {
          return std::acos(std::clamp(u.dot(v), -1.0, 1.0)) < kDistinctRad;
        }))
      seen.push_back(u);
  }
  return static_cast<int>(seen.size());
}

struct AccelFit {
  std::vector<RestInterval> rests;  ///< the ones fitted
  int dropped = 0;
  SphereFitResult fit;
  Eigen::Vector3d b_g = Eigen::Vector3d::Zero(), b_g_sigma = Eigen::Vector3d::Zero();
  double rest_s = 0;
};

// The noise of a rest's mean reading, from its own samples.
double restSigma(const RestInterval& r) {
  return std::max(1e-5, r.accel_std.mean() / std::sqrt(static_cast<double>(r.count)));
}

SphereFitResult fitRests(const std::vector<RestInterval>& rests, double g,
                         const std::string& name) {
  std::vector<Eigen::Vector3d> p;
  std::vector<double> sigma;
  for (const RestInterval& r : rests) {
    p.push_back(r.accel);
    sigma.push_back(restSigma(r));
  }
  return fitSphere(p, sigma, g, (name + "'s accelerometer").c_str(), 0.05);
}

// A rest off the sphere pulls a least-squares fit towards it and spreads its misfit over every
// rest, so its own residual need not stand out (a rest 5 % off left all twelve 0.1 m/s² off).
// So each rest is left out in turn. When the others then fit one sphere (chi2/dof below
// kFitsChi2, from above it), and the rest left out is more than kOffSphereSigmas of its σ off
// their sphere, it is dropped. A model error all rests share (the axes' own scales) fits no
// better without any one of them: nothing is dropped, and the chi2 warning says so.
bool dropOffSphereRest(AccelFit* a, double g, const std::string& name) {
  if (a->fit.chi2_dof <= kFitsChi2) return false;
  size_t worst = a->rests.size();
  SphereFitResult best;
  best.chi2_dof = a->fit.chi2_dof;
  for (size_t k = 0; k < a->rests.size(); ++k) {
    std::vector<RestInterval> kept = a->rests;
    kept.erase(kept.begin() + static_cast<std::ptrdiff_t>(k));
    if (distinctOrientations(kept) < kMinOrientations) continue;
    try {
      SphereFitResult f = fitRests(kept, g, name);
      if (f.chi2_dof < best.chi2_dof) best = std::move(f), worst = k;
    } catch (const InputError&) {  // the others alone are degenerate
    }
  }
  if (worst == a->rests.size() || best.chi2_dof > kFitsChi2) return false;
  const RestInterval& r = a->rests[worst];
  const double off = best.d * (r.accel - best.b).norm() - g;
  if (std::abs(off) <= kOffSphereSigmas * restSigma(r)) return false;
  a->rests.erase(a->rests.begin() + static_cast<std::ptrdiff_t>(worst));
  a->fit = std::move(best);
  return true;
}

AccelFit fitAccelerometer(const std::string& name, const ImuSeries& s, const RestOptions& o,
                          double g) {
  AccelFit a;
  a.rests = findRests(s, o);
  const int distinct = distinctOrientations(a.rests);
  if (distinct < kMinOrientations)
    throw InputError(name + ": " + std::to_string(a.rests.size()) + " rests of " +
                     std::to_string(o.min_rest_s) + " s or more, gravity along " +
                     std::to_string(distinct) + " distinct direction(s); the fit needs " +
                     std::to_string(kMinOrientations) +
                     ": set the scope down still, 2 s or more each, in more orientations "
                     "(upside down and on each side)");
  a.fit = fitRests(a.rests, g, name);
  while (a.dropped < kMaxDropped && dropOffSphereRest(&a, g, name)) ++a.dropped;
  // The gyro reads its bias at rest: every rest sample weighs the same.
  double n = 0;
  Eigen::Vector3d var = Eigen::Vector3d::Zero();
  for (const RestInterval& r : a.rests) {
    a.b_g += r.count * r.gyro;
    var += r.count * r.gyro_std.cwiseProduct(r.gyro_std);
    n += r.count;
    a.rest_s += (r.t1_ns - r.t0_ns) * 1e-9;
  }
  a.b_g /= n;
  a.b_g_sigma = (var / n).cwiseSqrt() / std::sqrt(n);
  return a;
}

std::string vec(const Eigen::Vector3d& v, double scale, const char* fmt = "%.4f") {
  std::string s = "[";
  char buf[32];
  for (int i = 0; i < 3; ++i) {
    std::snprintf(buf, sizeof buf, fmt, v(i) * scale);
    s += (i ? " " : "") + std::string(buf);
  }
  return s + "]";
}

void printAccel(const std::string& name, const AccelFit& a) {
  const SphereFitResult& f = a.fit;
  std::printf(
      "  %s: %zu rests (%.1f s)%s, directions spread %.2f (0.33 even)\n", name.c_str(),
      a.rests.size(), a.rest_s,
      a.dropped ? (", " + std::to_string(a.dropped) + " dropped off the sphere").c_str() : "",
      f.spread);
  std::printf("    b_a %s m/s^2 (1 sigma %s)   d_a %.5f (1 sigma %.5f)\n", vec(f.b, 1).c_str(),
              vec(f.b_sigma, 1).c_str(), f.d, f.d_sigma);
  std::printf("    b_g %s deg/s (1 sigma %s)\n", vec(a.b_g, kDeg).c_str(),
              vec(a.b_g_sigma, kDeg).c_str());
  std::printf("    rests off the sphere: RMS %.4f m/s^2, at most %.4f (chi2/dof %.2f)\n", f.rms,
              f.max_abs, f.chi2_dof);
  if (f.chi2_dof > 9)
    std::printf(
        "    warning: the rests are %.1f times further off one sphere than their noise allows: "
        "the board moved during a rest, or its axes need scales of their own (beyond the "
        "paper's model)\n",
        std::sqrt(f.chi2_dof));
  // Beyond 0.01 m/s² or 0.01 °/s (what a good calibration reaches) the rests were too few.
  if (f.b_sigma.maxCoeff() > 0.01 || a.b_g_sigma.maxCoeff() * kDeg > 0.01)
    std::printf(
        "    warning: known to %.4f m/s^2 and %.4f deg/s only: rest longer, in more orientations\n",
        f.b_sigma.maxCoeff(), a.b_g_sigma.maxCoeff() * kDeg);
}

SpherePanel accelPanel(const std::string& name, const AccelFit& a, const ImuIntrinsics& x) {
  SpherePanel p;
  p.name = name + " accelerometer at rest, / g";
  p.unit = "g";
  p.radius = 1;
  for (const RestInterval& r : a.rests) {
    p.corrected.push_back(x.correctAccel(r.accel) / kGravityNorm);
    p.raw.push_back(r.accel / kGravityNorm);
  }
  char l[3][160];
  std::snprintf(l[0], sizeof l[0], "b_a %s m/s^2, d_a %.5f", vec(a.fit.b, 1).c_str(), a.fit.d);
  std::snprintf(l[1], sizeof l[1], "%zu rests, RMS %.4f m/s^2 off the sphere", a.rests.size(),
                a.fit.rms);
  std::snprintf(l[2], sizeof l[2], "b_g %s deg/s", vec(a.b_g, kDeg).c_str());
  p.summary = {l[0], l[1], l[2]};
  return p;
}

int imuUsage(bool help) {
  std::fputs(
      "usage: trocar calibrate imu RECORDING --out FILE [--calibration FILE] [--plot PNG]\n"
      "                            [--min-rest-s 1] [--accel-std-max 0.08] [--gyro-std-max "
      "0.006]\n\n"
      "Each board's accelerometer bias b_a and scale d_a (the paper's model: the corrected\n"
      "readings at rest lie on a sphere of radius g) and its gyro bias b_g, from the rests of\n"
      "a recording: set the scope down still, 2 s or more each, in 6 orientations or more\n"
      "spread over the sphere (upside down and on each side; `trocar simulate --scenario\n"
      "imu-calibration` records one). Everything else in the file is kept.\n\n"
      "  --calibration FILE   the numbers found go into it (default: mav0/trocar.yaml)\n"
      "  --out FILE           the calibration with the numbers found (trocar-calibration-1)\n"
      "  --plot PNG           the corrected readings on their sphere (default <stem>.imu.png)\n"
      "  --min-rest-s S       a rest lasts this long at least (default 1)\n"
      "  --accel-std-max A    a rest's accelerometer varies less, m/s^2 per axis (default 0.08)\n"
      "  --gyro-std-max W     and its gyro, rad/s per axis (default 0.006)\n",
      help ? stdout : stderr);
  return help ? 0 : 2;
}

// The field's dip below the horizon at each rest, from the corrected accelerometer (up) and
// magnetometer: mean and spread, in radians; NaN with fewer than 3 rests.
struct Dip {
  double mean = NAN, spread = NAN;
  int rests = 0;
};

Dip fieldDip(const BoardData& d, const ImuIntrinsics& x, const RestOptions& o) {
  const std::vector<RestInterval> rests = findRests(d.imu, o);
  // The board's magnetometer shares its clock: the samples stamped within each rest.
  std::vector<double> dips;
  for (const RestInterval& r : rests) {
    Eigen::Vector3d m = Eigen::Vector3d::Zero();
    int n = 0;
    for (size_t k = 0; k < d.mag.size(); ++k)
      if (d.mag_t[k] >= r.t0_ns && d.mag_t[k] <= r.t1_ns) m += x.correctMag(d.mag[k]), ++n;
    if (n < 3) continue;
    const Eigen::Vector3d up = x.correctAccel(r.accel).normalized();
    dips.push_back(std::asin(std::clamp(-up.dot(m.normalized()), -1.0, 1.0)));
  }
  Dip dip;
  dip.rests = static_cast<int>(dips.size());
  if (dips.size() < 3) return dip;
  double s = 0, s2 = 0;
  for (double v : dips) s += v, s2 += v * v;
  dip.mean = s / dips.size();
  dip.spread = std::sqrt(std::max(0.0, s2 / dips.size() - dip.mean * dip.mean));
  return dip;
}

SpherePanel magPanel(const std::string& name, const BoardData& d, const SphereFitResult& f,
                     double field, const ImuIntrinsics& x) {
  SpherePanel p;
  p.name = name + " magnetometer";
  p.unit = "uT";
  p.radius = field;
  for (const Eigen::Vector3d& m : d.mag) {
    p.corrected.push_back(x.correctMag(m));
    p.raw.push_back(m);
  }
  char l[2][160];
  std::snprintf(l[0], sizeof l[0], "b_m %s uT, d_m %.4f", vec(f.b, 1, "%.2f").c_str(), f.d);
  std::snprintf(l[1], sizeof l[1], "%zu samples, RMS %.2f uT off the sphere of %.1f uT",
                d.mag.size(), f.rms, field);
  p.summary = {l[0], l[1]};
  return p;
}

int magUsage(bool help) {
  std::fputs(
      "usage: trocar calibrate mag RECORDING --out FILE [--calibration FILE] [--plot PNG]\n"
      "                            [--field-ut F] [--ellipsoid]\n\n"
      "Each board's magnetometer bias b_m and scale d_m (the paper's model: the corrected\n"
      "readings lie on a sphere of the local field's strength), from a recording that turns\n"
      "the scope through every orientation, away from steel (the rests of `calibrate imu`'s\n"
      "recording do). With the accelerometer calibrated first, the field's dip below the\n"
      "horizon at the rests sets the world's field m_w. Warns when the field is too distorted\n"
      "to use, so the odometry can drop its magnetometer residual.\n\n"
      "  --calibration FILE   the numbers found go into it (default: mav0/trocar.yaml)\n"
      "  --out FILE           the calibration with the numbers found (trocar-calibration-1)\n"
      "  --plot PNG           the corrected readings on their sphere (default <stem>.mag.png)\n"
      "  --field-ut F         the local field's strength (default: the file's |m_w|)\n"
      "  --ellipsoid          fit a soft-iron matrix too (an ellipsoid, beyond the paper)\n",
      help ? stdout : stderr);
  return help ? 0 : 2;
}

// The field's residual RMS above which it is too distorted to use, in µT: 1.5 times the
// noise (which alone gives 1.0), 0.5 µT at least. The bias found is about that far off: a
// steel table's dipole that left 0.76 µT RMS (noise 0.4) put b_m 0.7 µT off, beyond 0.5.
double distortionLimit(double noise_ut) { return std::max(0.5, 1.5 * noise_ut); }

SphereFitResult fitMagnetometer(const std::string& name, const BoardData& d, double field,
                                double noise_ut, bool ellipsoid) {
  if (d.mag.size() < 50)
    throw InputError(name + ": " + std::to_string(d.mag.size()) +
                     " magnetometer samples; record 20 s or more, turning the scope");
  const std::vector<double> sigma(d.mag.size(), std::max(0.05, noise_ut));
  const SphereFitResult s =
      fitSphere(d.mag, sigma, field, (name + "'s magnetometer").c_str(), 0.05);
  if (!ellipsoid) return s;
  if (s.spread < 0.1)
    throw InputError(name + ": an ellipsoid needs readings over the whole sphere (spread " +
                     std::to_string(s.spread) + ", at least 0.1): turn the scope every way");
  return fitEllipsoid(d.mag, sigma, field, s);
}

void printMag(const std::string& name, const SphereFitResult& f, double noise_ut, size_t n) {
  std::printf("  %s: %zu samples, directions spread %.2f (0.33 even)\n", name.c_str(), n, f.spread);
  std::printf("    b_m %s uT (1 sigma %s)   d_m %.5f", vec(f.b, 1, "%.3f").c_str(),
              vec(f.b_sigma, 1, "%.3f").c_str(), f.d);
  if (std::isfinite(f.d_sigma)) std::printf(" (1 sigma %.5f)", f.d_sigma);
  std::printf("\n    off the sphere: RMS %.3f uT, at most %.3f (noise %.2f)\n", f.rms, f.max_abs,
              noise_ut);
  if (!f.W.isApprox(f.d * Eigen::Matrix3d::Identity(), 1e-12)) {
    const Eigen::Vector3d ax =
        Eigen::SelfAdjointEigenSolver<Eigen::Matrix3d>(f.W / f.d).eigenvalues();
    std::printf("    soft iron: axes %.4f %.4f %.4f of the sphere's\n", ax(0), ax(1), ax(2));
  }
  if (f.rms > distortionLimit(noise_ut))
    std::printf(
        "    warning: the field is distorted where the scope moved (%.2f uT RMS off one sphere, "
        "%.2f allowed): steel or a magnet nearby. Calibrate away from it; if the operating room "
        "is like this, drop the magnetometer residual (optimization.var_field: 1e6)\n",
        f.rms, distortionLimit(noise_ut));
}

}  // namespace

int calibrateImu(int argc, char** argv) {
  const Args a(argc, argv, 3,
               {"out", "calibration", "plot", "min-rest-s", "accel-std-max", "gyro-std-max"},
               {"help"});
  if (a.has("help") || a.positional().size() != 1 || !a.has("out")) return imuUsage(a.has("help"));
  const std::string seq = a.positional()[0], out = a.get("out");
  const RestOptions o = restOptions(a);
  SequenceCalibration calib = startingCalibration(a, seq, out);
  const double g = calib.g_w.norm();
  const std::vector<BoardData> boards = readBoards(seq, calib.imus.size());
  std::printf("calibrate imu %s (g = %.4f m/s^2)\n", seq.c_str(), g);
  std::vector<SpherePanel> panels;
  for (size_t b = 0; b < boards.size(); ++b) {
    const std::string name = "imu" + std::to_string(b);
    if (boards[b].imu.t_ns.size() < 100) {
      std::printf("  %s: no samples, left as it was\n", name.c_str());
      continue;
    }
    const AccelFit fit = fitAccelerometer(seq + ": " + name, boards[b].imu, o, g);
    ImuIntrinsics& x = calib.imus[b].intrinsics;
    x.b_a = fit.fit.b;
    x.d_a = fit.fit.d;
    x.b_g = fit.b_g;
    printAccel(name, fit);
    panels.push_back(accelPanel(name, fit, x));
  }
  if (panels.empty()) throw InputError(seq + ": no board has IMU samples");
  writeCalibration(out, calib);
  const std::string png = a.get("plot", stemOf(out) + ".imu.png");
  writeSpherePlot(png, panels);
  std::printf("wrote %s and %s\n", out.c_str(), png.c_str());
  return 0;
}

int calibrateMag(int argc, char** argv) {
  const Args a(argc, argv, 3, {"out", "calibration", "plot", "field-ut"}, {"help", "ellipsoid"});
  if (a.has("help") || a.positional().size() != 1 || !a.has("out")) return magUsage(a.has("help"));
  const std::string seq = a.positional()[0], out = a.get("out");
  SequenceCalibration calib = startingCalibration(a, seq, out);
  const double field = a.number("field-ut", calib.m_w.norm());
  if (!(field >= 20 && field <= 70)) throw InputError("--field-ut: the earth's field is 20-70 uT");
  const std::vector<BoardData> boards = readBoards(seq, calib.imus.size());
  std::printf("calibrate mag %s (field %.2f uT)\n", seq.c_str(), field);
  std::vector<SpherePanel> panels;
  std::vector<Dip> dips;
  for (size_t b = 0; b < boards.size(); ++b) {
    const std::string name = "imu" + std::to_string(b);
    if (boards[b].mag.empty()) {
      std::printf("  %s: no magnetometer samples, left as it was\n", name.c_str());
      continue;
    }
    const double noise = calib.imus[b].noise.mag_noise_ut;
    const SphereFitResult f =
        fitMagnetometer(seq + ": " + name, boards[b], field, noise, a.has("ellipsoid"));
    ImuIntrinsics& x = calib.imus[b].intrinsics;
    x.b_m = f.b;
    x.d_m = f.d;
    x.mag_soft_iron = f.W / f.d;  // identity for the sphere
    printMag(name, f, noise, boards[b].mag.size());
    dips.push_back(fieldDip(boards[b], x, RestOptions{}));
    if (dips.back().rests >= 3)
      std::printf("    field's dip below the horizon %.2f deg (spread %.2f over %d rests)\n",
                  dips.back().mean * kDeg, dips.back().spread * kDeg, dips.back().rests);
    panels.push_back(magPanel(name, boards[b], f, field, x));
  }
  if (panels.empty()) throw InputError(seq + ": no board has magnetometer samples");
  // The world's field: the file's horizontal direction, the dip measured (boards averaged).
  double dip = 0;
  int with = 0;
  for (const Dip& d : dips)
    if (d.rests >= 3) dip += d.mean, ++with;
  Eigen::Vector3d h = calib.m_w - calib.m_w.dot(calib.g_w.normalized()) * calib.g_w.normalized();
  if (h.norm() < 1e-6) h = Eigen::Vector3d::UnitX();
  const double incl =
      with ? dip / with : std::asin(calib.m_w.normalized().dot(calib.g_w.normalized()));
  calib.m_w = field * (std::cos(incl) * h.normalized() + std::sin(incl) * calib.g_w.normalized());
  writeCalibration(out, calib);
  const std::string png = a.get("plot", stemOf(out) + ".mag.png");
  writeSpherePlot(png, panels);
  std::printf("wrote %s (m_w %s uT) and %s\n", out.c_str(), vec(calib.m_w, 1, "%.2f").c_str(),
              png.c_str());
  return 0;
}

}  // namespace trocar::cli
