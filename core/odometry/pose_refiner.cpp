#include "core/odometry/pose_refiner.h"

#include <Eigen/Cholesky>
#include <cmath>

namespace trocar {

PoseRefiner::PoseRefiner(const StereoRig& rig, const PoseRefinerOptions& o)
    : rig_(rig), T_c1_c0_(rig.T_c0_c1.inverse()), opt_(o) {}

double PoseRefiner::refine(const std::vector<Observation>& obs, const TrocarConstraint* cs,
                           const Eigen::Vector3d& p_w_trocar, const SO3d* R_pred, SE3d* T_c_w,
                           std::vector<uint8_t>* inlier, double sigma_rot_rad) const {
  const double sigma_rot = sigma_rot_rad > 0 ? sigma_rot_rad : opt_.sigma_rot_rad;
  const SE3d T_w_t(SO3d(), p_w_trocar);  // trocar frame: the world moved to the trocar
  SE3d T = *T_c_w;
  for (int it = 0; it < opt_.iterations; ++it) {
    Mat6 H = Mat6::Zero();
    Vec6 g = Vec6::Zero();
    addReprojection(obs, T, &H, &g);
    if (cs) addPivot(*cs, T * T_w_t, &H, &g);  // a left perturbation of T_c_w perturbs T_c_t alike
    if (R_pred) addRotationPrior(T.so3(), *R_pred, sigma_rot, &H, &g);
    H.diagonal().array() += 1e-9;
    const Vec6 delta = -H.ldlt().solve(g);
    if (!delta.allFinite()) break;
    T = SE3d::exp(delta) * T;
    if (delta.norm() < 1e-10) break;
  }
  *T_c_w = T;
  return finalErrors(obs, T, inlier);
}

// eq_res2D, Huber by IRLS: dp_c/dδ = [-[p_c]×, I], through c1 for the right eye.
void PoseRefiner::addReprojection(const std::vector<Observation>& obs, const SE3d& T, Mat6* H,
                                  Vec6* g) const {
  const Eigen::Matrix3d R10 = T_c1_c0_.so3().matrix();
  for (const Observation& o : obs) {
    const Eigen::Vector3d p_c = T * o.p_w;
    Eigen::Vector3d p_k = p_c;
    Eigen::Matrix3d dk = Eigen::Matrix3d::Identity();
    if (o.cam == 1) p_k = T_c1_c0_ * p_c, dk = R10;
    Eigen::Vector2d u;
    Eigen::Matrix<double, 2, 3> J_u;
    const PinholeRadtan& cam = o.cam == 0 ? rig_.cam0 : rig_.cam1;
    if (!cam.project(p_k, &u, &J_u)) continue;
    const Eigen::Vector2d r = (u - o.u) / opt_.sigma_px;
    Eigen::Matrix<double, 3, 6> J_p;
    J_p.leftCols<3>() = -SO3d::hat(p_c);
    J_p.rightCols<3>().setIdentity();
    const Eigen::Matrix<double, 2, 6> J = J_u * dk * J_p / opt_.sigma_px;
    const double n = r.norm();
    const double w = n <= opt_.huber ? 1.0 : opt_.huber / n;  // IRLS weight of Huber
    *H += w * J.transpose() * J;
    *g += w * J.transpose() * r;
  }
}

// eq_respivot: r = B (t - o_c); t' = R_δ t + υ → dr/dω = -B [t]×, dr/dυ = B.
void PoseRefiner::addPivot(const TrocarConstraint& cs, const SE3d& T_c_t, Mat6* H, Vec6* g) const {
  const Eigen::Matrix<double, 2, 3> B = cs.pivotBasis();
  const Eigen::Vector2d r = cs.pivotResidual(T_c_t) / opt_.sigma_pivot_m;
  Eigen::Matrix<double, 2, 6> J;
  J.leftCols<3>() = -B * SO3d::hat(T_c_t.translation());
  J.rightCols<3>() = B;
  J /= opt_.sigma_pivot_m;
  *H += J.transpose() * J;
  *g += J.transpose() * r;
}

// The gyro prior: r = Log(R R_pred⁻¹) / σ_rot, dr/dω = J_l⁻¹(r σ_rot) / σ_rot.
void PoseRefiner::addRotationPrior(const SO3d& R, const SO3d& R_pred, double sigma_rot, Mat6* H,
                                   Vec6* g) {
  const Eigen::Vector3d r = (R * R_pred.inverse()).log() / sigma_rot;
  const Eigen::Matrix3d J = SO3d::leftJacobianInverse(r * sigma_rot) / sigma_rot;
  H->topLeftCorner<3, 3>() += J.transpose() * J;
  g->head<3>() += J.transpose() * r;
}

double PoseRefiner::finalErrors(const std::vector<Observation>& obs, const SE3d& T,
                                std::vector<uint8_t>* inlier) const {
  double se = 0;
  int n = 0;
  if (inlier) inlier->assign(obs.size(), 0);
  for (size_t j = 0; j < obs.size(); ++j) {
    const Observation& o = obs[j];
    Eigen::Vector3d p_k = T * o.p_w;
    if (o.cam == 1) p_k = T_c1_c0_ * p_k;
    Eigen::Vector2d u;
    if (!(o.cam == 0 ? rig_.cam0 : rig_.cam1).project(p_k, &u, nullptr)) continue;
    const double e = (u - o.u).norm();
    se += e * e;
    ++n;
    if (inlier) (*inlier)[j] = e / opt_.sigma_px <= opt_.huber;
  }
  return n ? std::sqrt(se / n) : 1e9;
}

}  // namespace trocar
