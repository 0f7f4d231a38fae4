#include "core/optimization/window_optimizer.h"

#include <ceres/ceres.h>

#include <algorithm>
#include <chrono>
#include <cmath>

#include "core/optimization/bias_residual.h"
#include "core/optimization/field_residual.h"
#include "core/optimization/gravity_residual.h"
#include "core/optimization/gyro_residual.h"
#include "core/optimization/pivot_residual.h"
#include "core/optimization/pose_manifold.h"
#include "core/optimization/reprojection_cost.h"

namespace trocar {

const char* toString(ResidualType t) {
  switch (t) {
    case ResidualType::kPivot:
      return "pivot";
    case ResidualType::kGravity:
      return "accelerometer";
    case ResidualType::kField:
      return "magnetometer";
    case ResidualType::kReprojection:
      return "reprojection";
    case ResidualType::kGyro:
      return "gyroscope";
  }
  return "?";
}

const char* unitOf(ResidualType t) {
  switch (t) {
    case ResidualType::kPivot:
      return "cm";
    case ResidualType::kGravity:
      return "g";
    case ResidualType::kField:
      return "uT";
    case ResidualType::kReprojection:
      return "px";
    case ResidualType::kGyro:
      return "rad";
  }
  return "?";
}

namespace {

constexpr double kDegToRad = M_PI / 180.0;

bool finite(const Eigen::Vector2d& v) { return v.allFinite(); }
bool finite(const Eigen::Vector3d& v) { return v.allFinite(); }

/// The Ceres problem of one window: parameter blocks, then one add*() per residual type.
class WindowProblem {
 public:
  WindowProblem(const Window& w, const StereoRig& rig, const TrocarConstraint& constraint,
                const WindowOptions& opt, WindowResult* result)
      : w_(w), rig_(rig), constraint_(constraint), opt_(opt), res_(result) {}

  void build() {
    addPoses();
    addLandmarks();
    addBiases();
    addPivot();
    addImuMeans();
    addReprojection();
    addGyro();
    fixGauge();
  }
  ceres::Problem& problem() { return problem_; }
  const std::vector<ceres::ResidualBlockId>& ids(ResidualType t) const {
    return ids_[static_cast<int>(t)];
  }
  template <class F>
  void eachComponent(ResidualType t, F f);
  double robustVariance(ResidualType t);
  /// r of every block of type t without its loss, over α: moments, the normalised cost and,
  /// with keep_residuals, every component.
  void measure(ResidualType t, ResidualMoments* m, double* normalised, std::vector<float>* kept);
  void collect(WindowResult* r) const;
  /// Landmarks first (eliminated by the Schur complement), then poses and biases: every
  /// residual on a landmark is then 2 rows on a 3-block and 6-dof poses, a size Ceres has a
  /// fixed-size kernel for (its automatic ordering also eliminated biases: dynamic kernels).
  ceres::ParameterBlockOrdering* ordering();

 private:
  /// N_k of α = β / (N_k √Var_k): the paper's count, or 1 without normalise_counts.
  double count(size_t n) const { return opt_.normalise_counts ? static_cast<double>(n) : 1.0; }
  void add(ResidualType t, ceres::ResidualBlockId id, double alpha) {
    ids_[static_cast<int>(t)].push_back(id);
    alphas_[static_cast<int>(t)].push_back(alpha);
  }
  double* pose(int k) { return poses_[k].data(); }
  double* bias(int k, int board) { return biases_[k][board].data(); }
  int boards() const { return static_cast<int>(w_.bias_prior.size()); }

  void addPoses();
  void addLandmarks();
  void addBiases();
  void addPivot();
  void addImuMeans();
  bool fieldUndisturbed(const Eigen::Vector3d& m_c, const Eigen::Vector3d& g_c) const;
  void addReprojection();
  void addGyro();
  void fixGauge();

  const Window& w_;
  const StereoRig& rig_;
  const TrocarConstraint& constraint_;
  const WindowOptions& opt_;
  WindowResult* res_;
  ceres::Problem problem_;
  std::vector<std::array<double, kPoseBlockSize>> poses_;
  std::vector<std::array<double, 3>> landmarks_;
  std::vector<std::vector<std::array<double, 3>>> biases_;  ///< [keyframe][board]
  std::vector<std::vector<bool>> bias_used_;
  std::array<std::vector<ceres::ResidualBlockId>, kResidualTypeCount> ids_;
  std::array<std::vector<double>, kResidualTypeCount> alphas_;  ///< α of each block
  bool any_field_ = false;
};

void WindowProblem::addPoses() {
  poses_.resize(w_.keyframes.size());
  auto* manifold = new PoseManifold;  // shared; the problem owns (and frees) it once
  for (size_t k = 0; k < w_.keyframes.size(); ++k) {
    toPoseBlock(w_.keyframes[k].T_c_w, poses_[k].data());
    problem_.AddParameterBlock(pose(static_cast<int>(k)), kPoseBlockSize, manifold);
    if (w_.keyframes[k].fixed) problem_.SetParameterBlockConstant(pose(static_cast<int>(k)));
  }
}

void WindowProblem::addLandmarks() {
  landmarks_.resize(w_.landmarks.size());
  for (size_t i = 0; i < w_.landmarks.size(); ++i)
    for (int j = 0; j < 3; ++j) landmarks_[i][j] = w_.landmarks[i].x_c[j];
}

// One bias per board and keyframe that starts a gyro interval; consecutive ones of a board are
// tied by the random walk, the first by the prior (bias_residual.h).
void WindowProblem::addBiases() {
  const size_t n = w_.keyframes.size();
  biases_.assign(n, std::vector<std::array<double, 3>>(boards()));
  bias_used_.assign(n, std::vector<bool>(boards(), false));
  for (const WindowGyro& g : w_.gyro)
    if (g.from >= 0 && g.from + 1 < static_cast<int>(n) && g.board >= 0 && g.board < boards())
      bias_used_[g.from][g.board] = true;
  for (int b = 0; b < boards(); ++b) {
    int prev = -1;
    for (int k = 0; k < static_cast<int>(n); ++k) {
      if (!bias_used_[k][b]) continue;
      for (int j = 0; j < 3; ++j) biases_[k][b][j] = w_.bias_prior[b][j];
      problem_.AddParameterBlock(bias(k, b), 3);
      if (!opt_.estimate_gyro_bias) {
        problem_.SetParameterBlockConstant(bias(k, b));
      } else if (prev < 0) {
        auto* f = new BiasPriorResidual{w_.bias_prior[b], 1.0 / w_.bias_prior_sigma[b]};
        problem_.AddResidualBlock(new ceres::AutoDiffCostFunction<BiasPriorResidual, 3, 3>(f),
                                  nullptr, bias(k, b));
      } else {
        const double dt = 1e-9 * double(w_.keyframes[k].t_ns - w_.keyframes[prev].t_ns);
        auto* f =
            new BiasWalkResidual{1.0 / (opt_.gyro_random_walk * std::sqrt(std::max(dt, 1e-3)))};
        problem_.AddResidualBlock(new ceres::AutoDiffCostFunction<BiasWalkResidual, 3, 3, 3>(f),
                                  nullptr, bias(prev, b), bias(k, b));
      }
      prev = k;
    }
  }
}

void WindowProblem::addPivot() {
  if (!w_.has_trocar) return;
  const double alpha = 1.0 / std::sqrt(opt_.var_pivot);  // β = 1, N = 1
  for (size_t k = 0; k < w_.keyframes.size(); ++k) {
    if (w_.keyframes[k].fixed) continue;
    auto* f = new PivotResidual{constraint_.pivotBasis(), constraint_.o_c(), w_.p_w_trocar, alpha};
    add(ResidualType::kPivot,
        problem_.AddResidualBlock(new ceres::AutoDiffCostFunction<PivotResidual, 2, 7>(f), nullptr,
                                  pose(static_cast<int>(k))),
        alpha);
  }
}

bool WindowProblem::fieldUndisturbed(const Eigen::Vector3d& m_c, const Eigen::Vector3d& g_c) const {
  const double m = m_c.norm(), m_ref = w_.m_w.norm();
  if (!(std::abs(m - m_ref) <= opt_.field_magnitude_tolerance * m_ref)) return false;
  // The angle between field and gravity does not depend on the pose: compare it with the world's.
  const double incl = std::acos(std::clamp(m_c.dot(g_c) / (m * g_c.norm()), -1.0, 1.0));
  const double incl_ref =
      std::acos(std::clamp(w_.m_w.dot(w_.g_w) / (m_ref * w_.g_w.norm()), -1.0, 1.0));
  return std::abs(incl - incl_ref) <= opt_.field_inclination_tolerance_deg * kDegToRad;
}

void WindowProblem::addImuMeans() {
  const double g = w_.g_w.norm();
  for (size_t k = 0; k < w_.keyframes.size(); ++k) {
    const WindowKeyframe& kf = w_.keyframes[k];
    if (kf.fixed) continue;
    std::vector<const WindowImuMean*> grav, field;
    for (const WindowImuMean& m : kf.imu) {
      if ((m.has_gravity && !finite(m.g_c)) || (m.has_field && !finite(m.m_c))) {
        ++res_->skipped;
        continue;
      }
      const bool g_ok =
          m.has_gravity && std::abs(m.g_c.norm() - g) <= opt_.gravity_magnitude_tolerance;
      if (m.has_gravity && !g_ok) ++res_->gated_gravity;
      if (g_ok) grav.push_back(&m);
      if (m.has_field && !(g_ok && fieldUndisturbed(m.m_c, m.g_c)))
        ++res_->gated_field;
      else if (m.has_field)
        field.push_back(&m);
    }
    for (const WindowImuMean* m : grav) {
      const double alpha = 1.0 / (count(grav.size()) * std::sqrt(opt_.var_gravity));
      auto* f = new GravityResidual{m->g_c, w_.g_w, alpha};
      add(ResidualType::kGravity,
          problem_.AddResidualBlock(new ceres::AutoDiffCostFunction<GravityResidual, 3, 7>(f),
                                    nullptr, pose(static_cast<int>(k))),
          alpha);
    }
    for (const WindowImuMean* m : field) {
      const double alpha = 1.0 / (count(field.size()) * std::sqrt(opt_.var_field));
      auto* f = new FieldResidual{m->m_c, w_.m_w, alpha};
      add(ResidualType::kField,
          problem_.AddResidualBlock(new ceres::AutoDiffCostFunction<FieldResidual, 3, 7>(f),
                                    nullptr, pose(static_cast<int>(k))),
          alpha);
      any_field_ = true;
    }
  }
}

void WindowProblem::addReprojection() {
  const double beta = 1.0 - opt_.gamma;
  if (beta <= 0) return;
  const int n_kf = static_cast<int>(w_.keyframes.size());
  const int n_lm = static_cast<int>(w_.landmarks.size());
  auto valid = [&](const WindowObservation& o) {
    return o.keyframe >= 0 && o.keyframe < n_kf && o.landmark >= 0 && o.landmark < n_lm &&
           (o.eye == 0 || o.eye == 1) && finite(o.u) && finite(w_.landmarks[o.landmark].x_c) &&
           w_.landmarks[o.landmark].anchor >= 0 && w_.landmarks[o.landmark].anchor < n_kf;
  };
  std::vector<int> per_kf(n_kf, 0);
  for (const WindowObservation& o : w_.observations)
    if (valid(o)) ++per_kf[o.keyframe];
  const SE3d T_c1_c0 = rig_.T_c0_c1.inverse();
  for (const WindowObservation& o : w_.observations) {
    if (!valid(o)) {
      ++res_->skipped;
      continue;
    }
    const double n = count(per_kf[o.keyframe]);
    const double alpha = beta / (n * std::sqrt(opt_.var_reprojection));
    const ReprojectionResidual base{o.eye == 0 ? &rig_.cam0 : &rig_.cam1,
                                    o.eye == 0 ? SE3d() : T_c1_c0, o.u, alpha};
    auto* loss = new ceres::HuberLoss(opt_.huber_delta * beta / n);
    double* x = landmarks_[o.landmark].data();
    const int anchor = w_.landmarks[o.landmark].anchor;
    ceres::ResidualBlockId id;
    if (anchor == o.keyframe) {
      id = problem_.AddResidualBlock(
          new ceres::AutoDiffCostFunction<AnchorReprojectionResidual, 2, 3>(
              new AnchorReprojectionResidual{base}),
          loss, x);
    } else {
      id = problem_.AddResidualBlock(new ReprojectionCost(base), loss, pose(o.keyframe),
                                     pose(anchor), x);
    }
    add(ResidualType::kReprojection, id, alpha);
    if (!opt_.optimise_landmarks) problem_.SetParameterBlockConstant(x);
  }
}

void WindowProblem::addGyro() {
  const double beta = opt_.gamma;
  if (beta <= 0) return;
  const int n_kf = static_cast<int>(w_.keyframes.size());
  std::vector<int> per_interval(n_kf, 0);
  for (const WindowGyro& g : w_.gyro)
    if (g.from >= 0 && g.from + 1 < n_kf && g.board >= 0 && g.board < boards())
      ++per_interval[g.from];
  for (const WindowGyro& g : w_.gyro) {
    if (!(g.from >= 0 && g.from + 1 < n_kf && g.board >= 0 && g.board < boards())) {
      ++res_->skipped;
      continue;
    }
    const GyroPreintegration& p = g.preintegration;
    const double alpha = beta / (count(per_interval[g.from]) * std::sqrt(opt_.var_gyro));
    auto* f = new GyroResidual{p.dR(), p.J_bias(), p.bias0(), alpha};
    add(ResidualType::kGyro,
        problem_.AddResidualBlock(new ceres::AutoDiffCostFunction<GyroResidual, 3, 7, 7, 3>(f),
                                  nullptr, pose(g.from), pose(g.from + 1), bias(g.from, g.board)),
        alpha);
  }
}

// f(r_j / α, r_j) for every component r_j of every block of type t, without its loss:
// r_j / α is the residual in Table II's units.
template <class F>
void WindowProblem::eachComponent(ResidualType t, F f) {
  const auto& ids = ids_[static_cast<int>(t)];
  const auto& alphas = alphas_[static_cast<int>(t)];
  double r[3], cost = 0;
  for (size_t i = 0; i < ids.size(); ++i) {
    const int n = problem_.GetCostFunctionForResidualBlock(ids[i])->num_residuals();
    if (n > 3 || alphas[i] <= 0 ||
        !problem_.EvaluateResidualBlock(ids[i], false, &cost, r, nullptr))
      continue;
    for (int j = 0; j < n; ++j) f(r[j] / alphas[i], r[j]);
  }
}

double WindowProblem::robustVariance(ResidualType t) {
  std::vector<double> abs_r;
  eachComponent(t, [&](double r, double) { abs_r.push_back(std::abs(r)); });
  if (abs_r.empty()) return 0;
  const auto mid = abs_r.begin() + static_cast<std::ptrdiff_t>(abs_r.size() / 2);
  std::nth_element(abs_r.begin(), mid, abs_r.end());
  const double sigma = 1.4826 * *mid;
  return sigma * sigma;
}

// α r / β = r / (N √Var): the normalised residual with β taken out.
void WindowProblem::measure(ResidualType t, ResidualMoments* m, double* normalised,
                            std::vector<float>* kept) {
  const double beta = t == ResidualType::kGyro           ? opt_.gamma
                      : t == ResidualType::kReprojection ? 1.0 - opt_.gamma
                                                         : 1.0;
  *normalised = 0;
  eachComponent(t, [&](double r, double weighted) {
    m->add(r);
    if (opt_.keep_residuals) kept->push_back(static_cast<float>(r));
    *normalised += 0.5 * (weighted / beta) * (weighted / beta);
  });
}

ceres::ParameterBlockOrdering* WindowProblem::ordering() {
  // Landmarks in group 0 (eliminated), then one group per pose and bias in index order.
  // Ceres orders the members of a group by address, and Problem::GetParameterBlocks() too:
  // the bias arrays lie wherever the heap put them, so a grouping by address made two solves
  // of one window in one process differ in their last bits (replay's determinism broke).
  auto* o = new ceres::ParameterBlockOrdering;
  for (auto& x : landmarks_)
    if (problem_.HasParameterBlock(x.data())) o->AddElementToGroup(x.data(), 0);
  int group = 1;
  for (auto& p : poses_)
    if (problem_.HasParameterBlock(p.data())) o->AddElementToGroup(p.data(), group++);
  for (auto& per_board : biases_)
    for (auto& b : per_board)
      if (problem_.HasParameterBlock(b.data())) o->AddElementToGroup(b.data(), group++);
  return o;
}

void WindowProblem::fixGauge() {
  bool any_fixed = false;
  for (const WindowKeyframe& kf : w_.keyframes) any_fixed |= kf.fixed;
  if (!any_fixed && (!any_field_ || opt_.hold_oldest) && !w_.keyframes.empty())
    problem_.SetParameterBlockConstant(pose(0));
}

void WindowProblem::collect(WindowResult* r) const {
  r->T_c_w.clear();
  for (const auto& p : poses_) r->T_c_w.push_back(fromPoseBlock(p.data()));
  r->x_c.clear();
  for (const auto& x : landmarks_) r->x_c.emplace_back(x[0], x[1], x[2]);
  r->bias.assign(poses_.size(),
                 std::vector<Eigen::Vector3d>(biases_.empty() ? 0 : biases_[0].size()));
  for (size_t k = 0; k < biases_.size(); ++k)
    for (size_t b = 0; b < biases_[k].size(); ++b)
      r->bias[k][b] = bias_used_[k][b]
                          ? Eigen::Vector3d(biases_[k][b][0], biases_[k][b][1], biases_[k][b][2])
                          : Eigen::Vector3d(w_.bias_prior[b]);
}

double typeCost(ceres::Problem& problem, const std::vector<ceres::ResidualBlockId>& ids) {
  if (ids.empty()) return 0;
  ceres::Problem::EvaluateOptions eo;
  eo.residual_blocks = ids;
  double cost = 0;
  problem.Evaluate(eo, &cost, nullptr, nullptr, nullptr);
  return cost;
}

}  // namespace

WindowOptimizer::WindowOptimizer(const StereoRig& rig, const TrocarConstraint& constraint,
                                 const WindowOptions& options)
    : rig_(rig), constraint_(constraint), opt_(options) {}

WindowResult WindowOptimizer::process(const Window& window) const {
  WindowResult r;
  const auto t0 = std::chrono::steady_clock::now();
  if (window.keyframes.size() < 2) {
    r.why = "too few keyframes";
    return r;
  }
  WindowProblem wp(window, rig_, constraint_, opt_, &r);
  wp.build();
  ceres::Problem& problem = wp.problem();
  for (int t = 0; t < kResidualTypeCount; ++t) {
    r.cost[t].count = static_cast<int>(wp.ids(ResidualType(t)).size());
    r.cost[t].before = typeCost(problem, wp.ids(ResidualType(t)));
    WindowTypeCost& c = r.cost[t];
    wp.measure(ResidualType(t), &c.moments_before, &c.normalised_before, &c.samples_before);
  }
  ceres::Solver::Options so;
  so.linear_solver_type = opt_.optimise_landmarks ? ceres::DENSE_SCHUR : ceres::DENSE_QR;
  if (opt_.optimise_landmarks && !window.landmarks.empty())
    so.linear_solver_ordering.reset(wp.ordering());
  so.max_num_iterations = opt_.max_iterations;
  so.initial_trust_region_radius = opt_.initial_trust_region_radius;
  so.num_threads = opt_.threads;
  so.logging_type = ceres::SILENT;
  ceres::Solver::Summary summary;
  ceres::Solve(so, &problem, &summary);
  r.iterations = static_cast<int>(summary.iterations.size());
  for (int t = 0; t < kResidualTypeCount; ++t) {
    r.cost[t].after = typeCost(problem, wp.ids(ResidualType(t)));
    r.cost[t].variance = wp.robustVariance(ResidualType(t));
    WindowTypeCost& c = r.cost[t];
    wp.measure(ResidualType(t), &c.moments_after, &c.normalised_after, &c.samples_after);
  }
  r.solve_ms =
      std::chrono::duration<double, std::milli>(std::chrono::steady_clock::now() - t0).count();
  if (summary.termination_type == ceres::FAILURE || !std::isfinite(summary.final_cost)) {
    r.why = "no convergence";
  } else if (summary.final_cost > summary.initial_cost) {
    r.why = "cost rose";
  } else {
    r.ok = true;
  }
  wp.collect(&r);
  return r;
}

}  // namespace trocar
