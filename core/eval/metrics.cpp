#include "core/eval/metrics.h"

#include <filesystem>

#include "core/sim/scenario.h"

#include <Eigen/SVD>
#include <algorithm>
#include <cmath>
#include <limits>
#include <stdexcept>

#include "core/io/csv.h"

namespace trocar {

namespace {

constexpr double kNaN = std::numeric_limits<double>::quiet_NaN();
constexpr double kRadToDeg = 180.0 / M_PI;

/// Index of the stamp in sorted `t` nearest `target` within `tol`, or -1.
long nearest(const std::vector<int64_t>& t, int64_t target, int64_t tol) {
  const auto it = std::lower_bound(t.begin(), t.end(), target);
  long best = -1;
  int64_t best_d = tol + 1;
  if (it != t.end() && *it - target < best_d) {
    best = it - t.begin();
    best_d = *it - target;
  }
  if (it != t.begin() && target - *(it - 1) < best_d) best = (it - 1) - t.begin();
  return best;
}

double rms(const std::vector<double>& v) {
  if (v.empty()) return kNaN;
  double s = 0;
  for (double x : v) s += x * x;
  return std::sqrt(s / static_cast<double>(v.size()));
}

double median(std::vector<double> v) {
  if (v.empty()) return kNaN;
  const size_t m = v.size() / 2;
  std::nth_element(v.begin(), v.begin() + m, v.end());
  if (v.size() % 2) return v[m];
  return 0.5 * (v[m] + *std::max_element(v.begin(), v.begin() + m));
}

}  // namespace

std::vector<std::pair<size_t, size_t>> associate(const Trajectory& gt, const Trajectory& est,
                                                 int64_t tolerance_ns) {
  std::vector<std::pair<size_t, size_t>> pairs;
  for (size_t e = 0; e < est.size(); ++e) {
    const long g = nearest(gt.t_ns, est.t_ns[e], tolerance_ns);
    if (g >= 0) pairs.emplace_back(static_cast<size_t>(g), e);
  }
  return pairs;
}

SE3d umeyamaAlignment(const std::vector<Eigen::Vector3d>& src,
                      const std::vector<Eigen::Vector3d>& dst) {
  if (src.size() != dst.size()) throw std::invalid_argument("umeyamaAlignment: unequal sizes");
  if (src.empty()) return SE3d();
  const double n = static_cast<double>(src.size());
  Eigen::Vector3d mu_s = Eigen::Vector3d::Zero(), mu_d = Eigen::Vector3d::Zero();
  for (size_t i = 0; i < src.size(); ++i) {
    mu_s += src[i];
    mu_d += dst[i];
  }
  mu_s /= n;
  mu_d /= n;
  Eigen::Matrix3d C = Eigen::Matrix3d::Zero();
  for (size_t i = 0; i < src.size(); ++i) C += (dst[i] - mu_d) * (src[i] - mu_s).transpose();
  C /= n;
  const Eigen::JacobiSVD<Eigen::Matrix3d> svd(C, Eigen::ComputeFullU | Eigen::ComputeFullV);
  Eigen::Matrix3d S = Eigen::Matrix3d::Identity();
  // A reflection fits a planar or noisy cloud better than any rotation; flip the weakest axis.
  if (svd.matrixU().determinant() * svd.matrixV().determinant() < 0) S(2, 2) = -1;
  const Eigen::Matrix3d R = svd.matrixU() * S * svd.matrixV().transpose();
  return SE3d(SO3d::fromMatrix(R), mu_d - R * mu_s);
}

namespace {
using Pairs = std::vector<std::pair<size_t, size_t>>;

// Per matched frame: the paper's per-component log error, position and rotation errors; the
// ATE unaligned and after the best rigid alignment.
void absoluteErrors(const Trajectory& gt, const Trajectory& est, const Pairs& pairs,
                    EvalResult* r) {
  std::vector<Eigen::Vector3d> p_gt, p_est;
  for (const auto& [g, e] : pairs) {
    const SE3d& Tg = gt.T_w_c[g];
    const SE3d& Te = est.T_w_c[e];
    r->t_ns.push_back(est.t_ns[e]);
    r->xi.push_back(ominus(Tg.inverse(), Te.inverse()));
    r->pos_err_mm.push_back((Tg.translation() - Te.translation()).norm() * 1e3);
    r->rot_err_deg.push_back((Tg.so3().inverse() * Te.so3()).log().norm() * kRadToDeg);
    p_gt.push_back(Tg.translation());
    p_est.push_back(Te.translation());
  }
  r->ate_rmse_mm = rms(r->pos_err_mm);
  r->ate_median_mm = median(r->pos_err_mm);
  r->ate_max_mm =
      r->pos_err_mm.empty() ? kNaN : *std::max_element(r->pos_err_mm.begin(), r->pos_err_mm.end());
  r->rot_rmse_deg = rms(r->rot_err_deg);

  r->T_gt_est = umeyamaAlignment(p_est, p_gt);
  std::vector<double> aligned;
  for (size_t i = 0; i < p_gt.size(); ++i)
    aligned.push_back((p_gt[i] - r->T_gt_est * p_est[i]).norm() * 1e3);
  r->ate_aligned_rmse_mm = rms(aligned);
}

// RPE over pairs of matched frames rpe_delta_s apart (their stamps are sorted), within half a
// frame (or the association tolerance) of that.
void relativeErrors(const Trajectory& gt, const Trajectory& est, const Pairs& pairs,
                    double rpe_delta_s, EvalResult* r) {
  const int64_t delta_ns = static_cast<int64_t>(std::llround(rpe_delta_s * 1e9));
  std::vector<int64_t> spacing;
  for (size_t i = 1; i < r->t_ns.size(); ++i) spacing.push_back(r->t_ns[i] - r->t_ns[i - 1]);
  int64_t half_frame = 0;
  if (!spacing.empty()) {
    std::nth_element(spacing.begin(), spacing.begin() + spacing.size() / 2, spacing.end());
    half_frame = spacing[spacing.size() / 2] / 2;
  }
  const int64_t pair_tol = std::min(delta_ns / 2, std::max(kAssociationToleranceNs, half_frame));
  std::vector<double> rpe_t, rpe_r;
  if (delta_ns > 0) {
    for (size_t i = 0; i < pairs.size(); ++i) {
      const long j = nearest(r->t_ns, r->t_ns[i] + delta_ns, pair_tol);
      if (j <= static_cast<long>(i)) continue;
      const auto [gi, ei] = pairs[i];
      const auto [gj, ej] = pairs[static_cast<size_t>(j)];
      const SE3d rel_gt = gt.T_w_c[gi].inverse() * gt.T_w_c[gj];
      const SE3d rel_est = est.T_w_c[ei].inverse() * est.T_w_c[ej];
      const SE3d E = rel_gt.inverse() * rel_est;
      rpe_t.push_back(E.translation().norm() * 1e3);
      rpe_r.push_back(E.so3().log().norm() * kRadToDeg);
    }
  }
  r->rpe_pairs = static_cast<int>(rpe_t.size());
  r->rpe_trans_mm = rms(rpe_t);
  r->rpe_rot_deg = rms(rpe_r);
}

// From the replay's status: the share of frames tracking (all, and outside occlusions) and the
// largest error of a frame that said it was tracking.
void statusFigures(const std::vector<FrameStatus>& status, const EvalOptions& options,
                   EvalResult* r) {
  r->status_rows = static_cast<int>(status.size());
  std::vector<int64_t> st;
  int tracking = 0;
  for (const FrameStatus& s : status) {
    st.push_back(s.t_ns);
    tracking += s.status == "tracking";
  }
  r->tracked_fraction = status.empty() ? -1.0 : static_cast<double>(tracking) / status.size();
  int visible = 0, visible_tracking = 0;
  for (const FrameStatus& s : status) {
    bool occluded = false;
    for (const auto& [b, e] : options.occluded_ns) occluded |= s.t_ns >= b && s.t_ns <= e;
    if (occluded) {
      ++r->occluded_frames;
      continue;
    }
    ++visible;
    visible_tracking += s.status == "tracking";
  }
  r->tracked_fraction_visible =
      visible == 0 ? -1.0 : static_cast<double>(visible_tracking) / visible;
  for (size_t i = 0; i < r->t_ns.size(); ++i) {
    const long k = nearest(st, r->t_ns[i], kAssociationToleranceNs);
    if (k >= 0 && status[static_cast<size_t>(k)].status == "tracking")
      r->max_tracking_error_mm = std::max(r->max_tracking_error_mm, r->pos_err_mm[i]);
  }
}
}  // namespace

EvalResult evaluate(const Trajectory& gt, const Trajectory& est,
                    const std::vector<FrameStatus>* status, const EvalOptions& options) {
  EvalResult r;
  r.est_poses = static_cast<int>(est.size());
  r.gt_poses = static_cast<int>(gt.size());
  r.rpe_delta_s = options.rpe_delta_s;
  const Pairs pairs = associate(gt, est);
  r.frames = static_cast<int>(pairs.size());
  absoluteErrors(gt, est, pairs, &r);
  relativeErrors(gt, est, pairs, options.rpe_delta_s, &r);
  if (status) statusFigures(*status, options, &r);
  return r;
}

std::vector<std::pair<int64_t, int64_t>> occlusionsOf(const std::string& dir) {
  std::vector<std::pair<int64_t, int64_t>> out;
  const std::string path = dir + "/scenario.yaml";
  if (!std::filesystem::exists(path)) return out;
  const Scenario sc = loadScenario(path, {});
  for (const Interval& iv : sc.disturbances.occlusions) {
    const int64_t b = sc.start_time_ns + static_cast<int64_t>(iv.start_s * 1e9);
    out.emplace_back(b, b + static_cast<int64_t>(iv.duration_s * 1e9));
  }
  return out;
}

std::string toJson(const EvalResult& r) {
  std::string s = "{";
  const auto add = [&](const char* key, double v) {
    if (s.size() > 1) s += ", ";
    s += "\"" + std::string(key) + "\": " + (std::isfinite(v) ? formatDouble(v) : "null");
  };
  add("frames", r.frames);
  add("est_poses", r.est_poses);
  add("gt_poses", r.gt_poses);
  add("ate_rmse_mm", r.ate_rmse_mm);
  add("ate_median_mm", r.ate_median_mm);
  add("ate_max_mm", r.ate_max_mm);
  add("ate_aligned_rmse_mm", r.ate_aligned_rmse_mm);
  add("rot_rmse_deg", r.rot_rmse_deg);
  add("rpe_delta_s", r.rpe_delta_s);
  add("rpe_pairs", r.rpe_pairs);
  add("rpe_trans_mm", r.rpe_trans_mm);
  add("rpe_rot_deg", r.rpe_rot_deg);
  add("status_rows", r.status_rows);
  add("tracked_fraction", r.tracked_fraction);
  add("tracked_fraction_visible", r.tracked_fraction_visible);
  add("occluded_frames", r.occluded_frames);
  add("max_tracking_error_mm", r.max_tracking_error_mm);
  return s + "}";
}

}  // namespace trocar
