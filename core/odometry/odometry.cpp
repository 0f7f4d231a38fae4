#include "core/odometry/odometry.h"

#include <algorithm>
#include <atomic>
#include <cmath>
#include <opencv2/calib3d.hpp>

#include "core/rt/helper.h"
#include "core/util/error.h"

namespace trocar {

namespace {
constexpr double kDeg = M_PI / 180.0;
constexpr size_t kIrCapacity = 512;  // IR poses held: the start's, then the alignment's
constexpr int64_t kIrPairWaitNs = 200'000'000;  // IMU past a frame without IR: none is coming
constexpr size_t kMagWindow = 64;    // magnetometer samples averaged for the initial heading
constexpr size_t kMagInit = 16;      // ... and at least this many (0.64 s at 25 Hz)
// After a held attitude vision rejects, the attitude filter averages as if it had seen only this
// many updates (gain 1/31: about half a second at 60 Hz), then decays to its steady gain again.
constexpr int kAttitudeRecoverFrames = 30;
// Frames in a row with enough tracked landmarks that fit no sane pose (rms, held-rms) before the
// map is dropped and rebuilt at the IMU pose (a quarter of a second at 60 Hz).
constexpr int kMapRefreshFrames = 15;
// The helper is woken as the step starts its left eye, and has that eye's time (~2 ms at
// 1080p) to take the right one: one that has not by then is starved or gone, and the step
// tracks the eye itself at once (waiting longer would only add to the serial time).
constexpr int64_t kHelperPickupNs = 0;
}  // namespace

const char* toString(Rejection r) {
  switch (r) {
    case Rejection::kNone:
      return "";
    case Rejection::kImages:
      return "images";
    case Rejection::kFewTracks:
      return "few-tracks";
    case Rejection::kPnp:
      return "pnp";
    case Rejection::kPivot:
      return "pivot";
    case Rejection::kInliers:
      return "inliers";
    case Rejection::kRms:
      return "rms";
    case Rejection::kRotation:
      return "rotation";
    case Rejection::kHeldRms:
      return "held-rms";
  }
  return "?";
}

const char* describe(Rejection r) {
  switch (r) {
    case Rejection::kNone:
      return "";
    case Rejection::kImages:
      return "the images could not be tracked (LK refused them)";
    case Rejection::kFewTracks:
      return "fewer tracked landmarks than min_inliers";
    case Rejection::kPnp:
      return "PnP-RANSAC found no pose with min_inliers inliers";
    case Rejection::kPivot:
      return "PnP's translation is off the trocar constraint by more than sanity_pivot_m";
    case Rejection::kInliers:
      return "the refined pose kept fewer than min_inliers landmarks";
    case Rejection::kRms:
      return "the refined reprojection RMS is above max_rms_px";
    case Rejection::kRotation:
      return "the refined rotation is off the gyro's by more than sanity_rotation_deg";
    case Rejection::kHeldRms:
      return "at the gyro's fused attitude the RMS is above max_rms_px";
  }
  return "?";
}

const char* toString(TrackingStatus s) {
  switch (s) {
    case TrackingStatus::kInitialising:
      return "initialising";
    case TrackingStatus::kTracking:
      return "tracking";
    case TrackingStatus::kDegraded:
      return "degraded";
    case TrackingStatus::kLost:
      return "lost";
  }
  return "?";
}

const char* toString(Variant v) {
  switch (v) {
    case Variant::kV1:
      return "V1";
    case Variant::kV2:
      return "V2";
    case Variant::kV3:
      return "V3";
    case Variant::kV4:
      return "V4";
  }
  return "?";
}

Variant parseVariant(const std::string& s) {
  std::string u = s;
  for (char& c : u) c = static_cast<char>(std::toupper(static_cast<unsigned char>(c)));
  if (u == "V1") return Variant::kV1;
  if (u == "V2") return Variant::kV2;
  if (u == "V3") return Variant::kV3;
  if (u == "V4") return Variant::kV4;
  throw InputError("unknown variant '" + s + "' (expected V1, V2, V3 or V4)");
}

// Per-frame buffers, sized once: the tracking step allocates nothing once warmed up.
struct Odometry::Scratch {
  std::vector<int> pidx, who;
  std::vector<uint8_t> in, good, good_loose, keep;
  std::vector<Eigen::Vector3d> p_w;
  std::vector<Eigen::Vector2d> x_n;
  std::vector<Observation> obs;
  explicit Scratch(size_t n) {
    pidx.reserve(n), who.reserve(2 * n);
    in.reserve(n), keep.reserve(n);
    good.reserve(2 * n), good_loose.reserve(2 * n);
    p_w.reserve(n), x_n.reserve(n), obs.reserve(2 * n);
  }
};

// A keyframe's stereo matching, handed from track() to runKeyframeJob() (possibly another
// thread) and back. The state is the only shared word: the odometry thread writes the job and
// the LK keyframe pyramids only while kIdle, the matcher only while kRunning.
struct Odometry::KeyframeJob {
  enum State { kIdle, kRequested, kRunning, kDone };
  std::atomic<int> state{kIdle};
  int64_t t_ns = 0;
  SE3d T_c_w;
  std::vector<Eigen::Vector2d> occupied;  // live landmarks, tracked-level pixels
  std::vector<StereoPoint> points;        // written by the matcher
};

// General PnP-RANSAC (OpenCV; allocates) for the frames without a gyro rotation. Fills
// scratch_->in like KnownRotationPnp.
bool Odometry::generalPnp(const SE3d& T_init, SE3d* T_pnp) {
  Scratch& sc = *scratch_;
  std::vector<cv::Point3d> obj;
  std::vector<cv::Point2d> img;
  for (size_t j = 0; j < sc.p_w.size(); ++j) {
    obj.emplace_back(sc.p_w[j].x(), sc.p_w[j].y(), sc.p_w[j].z());
    img.emplace_back(sc.x_n[j].x(), sc.x_n[j].y());
  }
  const Eigen::Vector3d rv = T_init.so3().log();
  cv::Mat rvec = (cv::Mat_<double>(3, 1) << rv.x(), rv.y(), rv.z());
  cv::Mat tvec = (cv::Mat_<double>(3, 1) << T_init.translation().x(), T_init.translation().y(),
                  T_init.translation().z());
  std::vector<int> in;
  const bool ok = cv::solvePnPRansac(
      obj, img, cv::Mat::eye(3, 3, CV_64F), cv::noArray(), rvec, tvec, true, opt_.ransac_iterations,
      opt_.ransac_px / calib_.rig.cam0.fx, 0.99, in, cv::SOLVEPNP_ITERATIVE);
  if (!ok || static_cast<int>(in.size()) < opt_.min_inliers) return false;
  sc.in.assign(sc.p_w.size(), 0);
  for (int i : in) sc.in[static_cast<size_t>(i)] = 1;
  *T_pnp =
      SE3d(SO3d::exp(Eigen::Vector3d(rvec.at<double>(0), rvec.at<double>(1), rvec.at<double>(2))),
           Eigen::Vector3d(tvec.at<double>(0), tvec.at<double>(1), tvec.at<double>(2)));
  return true;
}

Odometry::Odometry(const SequenceCalibration& calib, const OdometryOptions& o)
    : calib_(calib),
      opt_(o),
      gyro_(calib.imus),
      down_(LkTracker::trackedLevelFor(calib.rig.cam0.width, o.lk.max_width)),
      matcher_(std::make_unique<StereoMatcher>(
          StereoRig{calib.rig.cam0.downsampled(down_), calib.rig.cam1.downsampled(down_),
                    calib.rig.T_c0_c1},
          o.stereo)),
      refiner_(calib.rig, o.refine),
      trocar_est_(calib.constraint, o.trocar),
      pnp_({.iterations = o.ransac_iterations, .threshold = o.ransac_px / calib.rig.cam0.fx}),
      scratch_(std::make_unique<Scratch>(
          static_cast<size_t>(std::max({o.max_landmarks, o.stereo.max_features, 1})))),
      job_(std::make_unique<KeyframeJob>()) {
  job_->occupied.reserve(static_cast<size_t>(std::max(o.max_landmarks, 1)));
  record_.reserve(static_cast<size_t>(std::max({o.max_landmarks, o.stereo.max_features, 1})));
  gyro_.setMaxExtrapolation(o.max_gyro_extrapolation_ns);
  lms_.reserve(static_cast<size_t>(std::max(o.max_landmarks, 1)));
  bias_next_.reserve(calib.imus.size());
  ir_.reserve(kIrCapacity);
  pnp_.reserve(static_cast<size_t>(std::max(o.max_landmarks, 1)));
  mag_c_.reserve(kMagWindow + 1);
  lk_[0] = std::make_unique<LkTracker>(o.lk);
  lk_[1] = std::make_unique<LkTracker>(o.lk);
  for (int k = 0; k < 2; ++k)
    eye_job_[k] = std::make_unique<EyeJob>(
        this, k, static_cast<size_t>(std::max({o.max_landmarks, o.stereo.max_features, 1})));
  if (usesImu() && calib.imus.empty()) {
    throw InputError(std::string("variant ") + toString(o.variant) +
                     " needs an IMU; the calibration has none");
  }
}

Odometry::~Odometry() = default;

void Odometry::addMag(const MagSample& s) {
  if (s.imu < 0 || s.imu >= static_cast<int>(calib_.imus.size()) || !s.mag_i.allFinite()) return;
  const ImuCalibration& c = calib_.imus[s.imu];
  mag_c_.push_back(c.T_c_i.so3() * c.intrinsics.correctMag(s.mag_i));
  if (mag_c_.size() > kMagWindow) mag_c_.erase(mag_c_.begin());
}

void Odometry::addIr(const PoseStamped& p) {
  if ((initialised_ && !ir_align_.active) || !p.T_w_c.translation().allFinite()) return;
  if (ir_.size() == ir_.capacity())  // reserved once: never allocates; the oldest half goes
    ir_.erase(ir_.begin(), ir_.begin() + static_cast<ptrdiff_t>(ir_.size() / 2));
  PoseStamped q = p;
  q.t_ns -= calib_.ir_time_offset_ns;
  ir_.push_back(q);
}

bool Odometry::ready(int64_t t) const {
  if (!initialised_ && expect_ir_ && (ir_.empty() || ir_.back().t_ns < t - opt_.ir_match_ns))
    return false;
  return !usesImu() || gyro_.coveredUntil() >= t - opt_.max_gyro_extrapolation_ns;
}

bool Odometry::irPairPending(int64_t t) const {
  // IR stamped on time (an exported copy, a tracker on the cameras' clock) comes after the
  // frame it pairs with; one stamped late comes before the late IMU data the frame waits for.
  return ir_align_.active && (ir_.empty() || ir_.back().t_ns < t + opt_.ir_match_ns) &&
         (!usesImu() || gyro_.coveredUntil() < t + kIrPairWaitNs);
}

bool Odometry::trocarKnown() const {
  return opt_.variant == Variant::kV1 || opt_.variant == Variant::kV3 ||
         (opt_.variant == Variant::kV4 && trocar_est_.trusted());
}

Eigen::Vector3d Odometry::trocar() const {
  return opt_.variant == Variant::kV4 ? trocar_est_.p_w_trocar() : calib_.p_w_trocar;
}

bool Odometry::initialise(int64_t t, SE3d* T_c_w) {
  // Algorithm 1's input: the first pose from the IR tracker when there is one ...
  for (const PoseStamped& p : ir_) {
    if (std::llabs(p.t_ns - t) <= opt_.ir_match_ns) {
      *T_c_w = p.T_w_c.inverse();
      // The tracker's rotation (~0.1 deg) is trusted as much as the steady state of the
      // attitude filter: no fast averaging of early vision rotations.
      attitude_updates_ = static_cast<int>(1.0 / opt_.attitude_gain);
      return true;
    }
  }
  if (expect_ir_ || !ir_.empty()) return false;  // the IR pose of this frame is missing
  // Vision alone, with neither a tracker nor an IMU (a live camera without boards): nothing
  // fixes the world frame, so it is where the first frame is, on the shaft at the nominal
  // depth with the camera's axes as the world's; poses are relative to it.
  if (!usesImu() && mag_c_.empty() && gyro_.coveredUntil() <= 0) {
    *T_c_w =
        calib_.constraint.pose(SO3d(), opt_.initial_insertion_m) * SE3d(SO3d(), -calib_.p_w_trocar);
    return true;
  }
  // ... otherwise gravity and the magnetic field fix the rotation (TRIAD) and the constraint
  // with a nominal insertion depth fixes the position.
  // Both averaged over a settled window: a live rig's boards start streaming with the camera,
  // and one magnetometer sample (0.4 µT of noise in 48 µT) would put the heading half a degree
  // off for good. Until then the frames wait, initialising.
  constexpr int64_t kGravityWindowNs = 200'000'000;
  Eigen::Vector3d f_c;
  if (mag_c_.size() < kMagInit || gyro_.oldest() > t - kGravityWindowNs ||
      !gyro_.meanSpecificForce(t, kGravityWindowNs, &f_c))
    return false;
  Eigen::Vector3d m_c = Eigen::Vector3d::Zero();
  for (const auto& m : mag_c_) m_c += m;
  // At rest f = -g, so in c: R_c_w (-g_w) = f_c, and R_c_w m_w = m_c.
  auto triad = [](const Eigen::Vector3d& a, const Eigen::Vector3d& b) {
    Eigen::Matrix3d M;
    M.col(0) = a.normalized();
    M.col(1) = a.cross(b).normalized();
    M.col(2) = M.col(0).cross(M.col(1));
    return M;
  };
  const Eigen::Matrix3d Mc = triad(f_c, m_c), Mw = triad(-calib_.g_w, calib_.m_w);
  const SO3d R_c_w = SO3d::fromMatrix(Mc * Mw.transpose());
  *T_c_w =
      calib_.constraint.pose(R_c_w, opt_.initial_insertion_m) * SE3d(SO3d(), -calib_.p_w_trocar);
  return true;
}

OdometryEstimate Odometry::process(const StereoFrame& f) {
  const OdometryEstimate e = track(f);
  if (e.keyframe) runKeyframeJob(helper_);  // between two steps the eye helper is idle
  return e;
}

bool Odometry::keyframeJobRequested() const {
  return job_->state.load(std::memory_order_acquire) == KeyframeJob::kRequested;
}

bool Odometry::runKeyframeJob(Helper* helper) {
  int expected = KeyframeJob::kRequested;
  if (!job_->state.compare_exchange_strong(expected, KeyframeJob::kRunning,
                                           std::memory_order_acq_rel))
    return false;
  // Matched on the level LK tracks (at 1080p the half-resolution images its pyramid holds): a
  // quarter of the pixels for FAST and ORB; the sub-pixel stereo refinement keeps the depth
  // error within what the tracking level can use anyway.
  job_->points =
      matcher_->match(lk_[0]->keyframeImage(), lk_[1]->keyframeImage(), job_->occupied, helper);
  job_->state.store(KeyframeJob::kDone, std::memory_order_release);
  return true;
}

// The first frame the odometry can place (Algorithm 1's input): it starts the map.
OdometryEstimate Odometry::startTracking(const StereoFrame& f, const SE3d& T) {
  const int64_t t = f.t_ns;
  initialised_ = true;
  ir_align_ = {};
  ir_align_.active = !ir_.empty() && opt_.ir_align_s > 0;
  ir_align_.until_ns = t + static_cast<int64_t>(opt_.ir_align_s * 1e9);
  ir_align_.settle_ns = t + static_cast<int64_t>(std::min(opt_.ir_settle_s, opt_.ir_align_s) * 1e9);
  if (!ir_align_.active) ir_.clear();
  t_prev_ = t;
  T_c_w_prev_ = T;
  R_att_c_w_ = T.so3();
  bias_jacobian_.setZero();
  insertion_rate_ = 0;
  lk_[0]->push(f.left);
  lk_[1]->push(f.right);
  deferKeyframe(t, T, true, opt_.variant == Variant::kV4);
  OdometryEstimate out;
  out.t_ns = t;
  out.T_w_c = published(T.inverse());
  out.status = TrackingStatus::kTracking;
  out.quality = 1;
  out.keyframe = true;
  out.p_w_trocar = trocar();
  out.trocar_trusted = trocarKnown();
  return out;
}

OdometryEstimate Odometry::track(const StereoFrame& f) {
  if (f.left.empty() || f.right.empty())
    throw InputError("frame " + std::to_string(f.t_ns) + ": empty image");
  if (inspect_) inspect_->clear(), inspect_new_id_ = next_landmark_id_;
  if (!initialised_) {
    SE3d T;
    OdometryEstimate out;
    if (initialise(f.t_ns, &T)) {
      out = startTracking(f, T);
    } else {
      lk_[0]->push(f.left);
      lk_[1]->push(f.right);
      out.t_ns = f.t_ns;
      out.status = TrackingStatus::kInitialising;
    }
    if (inspect_) finishInspection(FrameStep{}, out);
    return out;
  }
  // The right eye goes to the helper after the prediction: wake it now, not then.
  if (helper_ && usesVision()) helper_->prewake();
  if (ir_align_.active && !ir_align_.settled && f.t_ns >= ir_align_.settle_ns) settleIrAlignment();
  if (ir_align_.active && f.t_ns >= ir_align_.until_ns) applyIrAlignment();
  FrameStep s;
  s.t = f.t_ns;
  predict(&s);
  if (usesVision()) {
    trackLandmarks(f, &s);
    SE3d T_pnp;
    if (solvePnp(s, &T_pnp, &s.why) && pivotSane(T_pnp, &s.why)) refinePose(T_pnp, &s);
    if (s.why == Rejection::kNone) {
      s.status = TrackingStatus::kTracking;
    } else {
      s.T = s.T_pred;
    }
  }
  if (usesImu() && !s.have_gyro) {
    // The gyro missed this frame (a gap): its attitude restarts from the pose, and is averaged
    // with vision's quickly again, as after an initialisation without the IR tracker.
    R_att_c_w_ = s.T.so3();
    attitude_updates_ = 0;
    bias_jacobian_.setZero();
  }
  const bool keyframe = decideKeyframe(s);
  updateInsertionRate(s);
  t_prev_ = s.t;
  T_c_w_prev_ = s.T;
  if (ir_align_.active) accumulateIrAlignment(s.t, s.status == TrackingStatus::kTracking);
  OdometryEstimate e = estimate(s, keyframe);
  e.T_w_c = published(e.T_w_c);
  if (inspect_) finishInspection(s, e);
  return e;
}

Eigen::Vector3d Odometry::pivotPoint() const {
  if (trocarKnown() || trocar_est_.lines() >= 3) return trocar();
  return T_c_w_prev_.inverse() *
         (calib_.constraint.o_c() + opt_.initial_insertion_m * calib_.constraint.d_c());
}

void Odometry::updateInsertionRate(const FrameStep& s) {
  const double dt = 1e-9 * static_cast<double>(s.t - t_prev_);
  if (dt <= 0) return;
  if (s.status != TrackingStatus::kTracking || opt_.insertion_rate_tau_s <= 0) {
    insertion_rate_ *= opt_.insertion_coast_s > 0 ? std::exp(-dt / opt_.insertion_coast_s) : 0.0;
    return;
  }
  const SE3d T_w_t(SO3d(), pivotPoint());
  const TrocarConstraint& shaft = calib_.constraint;
  const double rate = (shaft.depth(s.T * T_w_t) - shaft.depth(T_c_w_prev_ * T_w_t)) / dt;
  insertion_rate_ += std::min(1.0, dt / opt_.insertion_rate_tau_s) * (rate - insertion_rate_);
}

// 1. Gyro update on the sphere about the trocar (eq. update_imu). Before V4 trusts its
// estimate it still pivots about the best guess: the estimate once a few shaft lines exist,
// else the point the nominal insertion depth puts behind the lens. Pivoting about the lens
// itself would be a guess wrong by the whole insertion depth.
void Odometry::predict(FrameStep* s) {
  s->T_pred = T_c_w_prev_;
  SO3d dR;
  s->have_gyro = usesImu() && gyro_.integrate(t_prev_, s->t, &dR);
  if (s->have_gyro) {
    R_att_c_w_ = dR.inverse() * R_att_c_w_;
    const double dt = 1e-9 * static_cast<double>(s->t - t_prev_);
    bias_jacobian_ -= R_att_c_w_.inverse().matrix() * dt;
    const SE3d T_w_t(SO3d(), pivotPoint());
    const TrocarConstraint& shaft = calib_.constraint;
    const SE3d T_c_t = shaft.propagate(T_c_w_prev_ * T_w_t, dR);
    s->T_pred =
        shaft.pose(T_c_t.so3(), shaft.depth(T_c_t) + insertion_rate_ * dt) * T_w_t.inverse();
  }
  gyro_.prune(s->t);
  s->status = s->have_gyro ? TrackingStatus::kDegraded : TrackingStatus::kLost;
  s->T = s->T_pred;
}

// One eye's share of step 2, handed to the helper for the right eye (Helper::Job).
struct Odometry::EyeJob {
  Odometry* odo = nullptr;
  int k = 0;
  const ImageU8* image = nullptr;
  SE3d T_ck_w;  ///< this eye's predicted pose
  bool pushed = false;
  std::vector<Eigen::Vector2f> prev, cur;
  std::vector<int> idx;
  std::vector<uint8_t> status;
  /// false: the live landmarks (trackEye); true: the first `kf_points` of the finished
  /// keyframe's points (trackKeyframePoints).
  bool merging = false;
  size_t kf_points = 0;
  std::vector<Eigen::Vector2f> kf_from, kf_to;  ///< ... from the keyframe's, into this one
  std::vector<uint8_t> kf_status;
  EyeJob(Odometry* o, int eye, size_t n) : odo(o), k(eye) {
    for (auto* v : {&prev, &cur, &kf_from, &kf_to}) v->reserve(n);
    idx.reserve(n), status.reserve(n), kf_status.reserve(n);
  }
  static void run(void* job) {
    auto* j = static_cast<EyeJob*>(job);
    j->merging ? j->odo->trackKeyframePoints(*j) : j->odo->trackEye(*j);
  }
};

void Odometry::trackEye(EyeJob& job) {
  const int k = job.k;
  job.pushed = lk_[k]->push(*job.image);
  job.prev.clear();
  job.cur.clear();
  job.idx.clear();
  if (!job.pushed) return;
  const PinholeRadtan& cam = k == 0 ? calib_.rig.cam0 : calib_.rig.cam1;
  for (size_t j = 0; j < lms_.size(); ++j) {
    if (!lms_[j].seen[k]) continue;
    Eigen::Vector2d u;
    if (!cam.project(job.T_ck_w * lms_[j].p_w, &u, nullptr)) u = lms_[j].u[k].cast<double>();
    job.prev.push_back(lms_[j].u[k]);
    job.cur.push_back(u.cast<float>());
    job.idx.push_back(static_cast<int>(j));
  }
  if (!job.prev.empty()) lk_[k]->track(job.prev, &job.cur, &job.status);
}

// The finished keyframe's stereo points that have room among the landmarks, tracked from the
// keyframe's image of this eye into the current one (their predicted projections as the
// initial flow).
void Odometry::trackKeyframePoints(EyeJob& job) {
  const KeyframeJob& j = *job_;
  const int k = job.k;
  const SE3d T_w_kf = j.T_c_w.inverse();
  const PinholeRadtan& cam = k == 0 ? calib_.rig.cam0 : calib_.rig.cam1;
  job.kf_from.clear();
  job.kf_to.clear();
  for (size_t i = 0; i < job.kf_points; ++i) {
    const StereoPoint& p = j.points[i];
    job.kf_from.push_back(toFullResolution(k == 0 ? p.u0 : p.u1));
    Eigen::Vector2d u;
    if (!cam.project(job.T_ck_w * (T_w_kf * p.p_c0), &u, nullptr))
      u = job.kf_from.back().cast<double>();
    job.kf_to.push_back(u.cast<float>());
  }
  lk_[k]->trackFromKeyframe(job.kf_from, &job.kf_to, &job.kf_status);
}

Eigen::Vector2f Odometry::toFullResolution(const Eigen::Vector2d& x) const {
  const double k = static_cast<double>(1 << down_);
  return ((x.array() + 0.5) * k - 0.5).matrix().cast<float>();
}

// 2. LK tracking of every live landmark from the previous frame in each eye, initialised by
// the predicted projections (the right eye on the helper, if there is one); landmarks lost in
// both eyes die; a finished keyframe's points join.
void Odometry::trackLandmarks(const StereoFrame& f, FrameStep* s) {
  EyeJob &left = *eye_job_[0], &right = *eye_job_[1];
  left.image = &f.left, right.image = &f.right;
  left.T_ck_w = s->T_pred;
  right.T_ck_w = calib_.rig.T_c0_c1.inverse() * s->T_pred;
  left.merging = right.merging = false;
  // A finished keyframe's points are tracked right after: the helper stays awake for them.
  bothEyes(job_->state.load(std::memory_order_acquire) == KeyframeJob::kDone);
  s->images_ok = left.pushed && right.pushed;
  for (const EyeJob* e : {&left, &right}) {
    for (size_t i = 0; i < e->idx.size() && s->images_ok; ++i) {
      Landmark& l = lms_[e->idx[i]];
      l.seen[e->k] = e->status[i] != 0;
      if (l.seen[e->k]) l.u[e->k] = e->cur[i];
    }
  }
  if (inspect_) {
    for (const Landmark& l : lms_)
      if (!l.seen[0] && !l.seen[1]) inspectPoint(l, PointFate::kLost);
  }
  lms_.erase(std::remove_if(lms_.begin(), lms_.end(),
                            [](const Landmark& l) { return !l.seen[0] && !l.seen[1]; }),
             lms_.end());
  if (s->images_ok && job_->state.load(std::memory_order_acquire) == KeyframeJob::kDone) {
    const size_t room =
        static_cast<size_t>(std::max(0, opt_.max_landmarks - static_cast<int>(lms_.size())));
    left.kf_points = right.kf_points = std::min(job_->points.size(), room);
    left.merging = right.merging = true;
    bothEyes(false);
    mergeKeyframe();
  }
}

// The right eye on the helper while the left runs here, or both here without one; `again`: a
// second job follows at once.
void Odometry::bothEyes(bool again) {
  if (helper_) helper_->post(&EyeJob::run, eye_job_[1].get());
  EyeJob::run(eye_job_[0].get());
  if (helper_) {
    helper_->finish(kHelperPickupNs);
    if (again) helper_->prewake();
  } else {
    EyeJob::run(eye_job_[1].get());
  }
}

uint64_t Odometry::eyesTakenBack() const { return helper_ ? helper_->takenBack() : 0; }

// 3a. PnP in RANSAC on the left eye. With the gyro, the rotation is the prediction's and
// RANSAC searches the translation only (KnownRotationPnp); without it (V2, a gyro gap),
// OpenCV's general PnP-RANSAC, initialised by the previous pose.
bool Odometry::solvePnp(const FrameStep& s, SE3d* T_pnp, Rejection* why) {
  Scratch& sc = *scratch_;
  sc.p_w.clear();
  sc.x_n.clear();
  sc.pidx.clear();
  for (size_t j = 0; j < lms_.size(); ++j) {
    if (!lms_[j].seen[0]) continue;
    Eigen::Vector2d xn;
    if (!calib_.rig.cam0.undistort(lms_[j].u[0].cast<double>(), &xn)) continue;
    sc.p_w.push_back(lms_[j].p_w);
    sc.x_n.push_back(xn);
    sc.pidx.push_back(static_cast<int>(j));
  }
  if (!s.images_ok) {
    *why = Rejection::kImages;
    return false;
  }
  if (static_cast<int>(sc.p_w.size()) < opt_.min_inliers) {
    *why = Rejection::kFewTracks;
    return false;
  }
  const bool pnp =
      s.have_gyro ? pnp_.solve(sc.p_w, sc.x_n, s.T_pred.so3(), T_pnp, &sc.in) >= opt_.min_inliers
                  : generalPnp(s.T_pred, T_pnp);
  if (!pnp) *why = Rejection::kPnp;
  return pnp;
}

// 3b. Sanity check of the translation against the constraint (paper §IV-B; the rotation is
// checked on the refined pose): a pose locked on instruments or moving tissue fails it.
bool Odometry::pivotSane(const SE3d& T_pnp, Rejection* why) const {
  if (!trocarKnown() || !usesImu()) return true;
  const bool sane =
      calib_.constraint.pivotResidual(T_pnp * SE3d(SO3d(), trocar())).norm() < opt_.sanity_pivot_m;
  if (!sane) *why = Rejection::kPivot;
  return sane;
}

// 3c. Refinement with the pivot and gyro priors on PnP's inliers (both eyes), the landmarks
// that do not fit dropped, and the checks: inliers, reprojection RMS, rotation against the gyro.
void Odometry::refinePose(const SE3d& T_pnp, FrameStep* s) {
  Scratch& sc = *scratch_;
  sc.obs.clear();
  sc.who.clear();
  for (size_t i = 0; i < sc.in.size(); ++i) {
    if (!sc.in[i]) continue;
    const int j = sc.pidx[i];
    const Landmark& l = lms_[j];
    sc.obs.push_back({l.p_w, l.u[0].cast<double>(), 0});
    sc.who.push_back(j);
    if (l.seen[1]) sc.obs.push_back({l.p_w, l.u[1].cast<double>(), 1}), sc.who.push_back(j);
  }
  s->T = s->have_gyro ? s->T_pred : T_pnp;
  s->refined = true;
  const bool prior = usesImu() && trocarKnown();
  // Rotation prior: the prediction (with gyro_attitude that is the fused attitude propagated by
  // the gyro; without, pulled towards the gyro-only attitude).
  const SO3d R_pred = opt_.gyro_attitude
                          ? s->T_pred.so3()
                          : SO3d::interpolate(s->T_pred.so3(), R_att_c_w_, opt_.attitude_blend);
  s->rms = refiner_.refine(sc.obs, prior ? &calib_.constraint : nullptr, trocar(),
                           s->have_gyro ? &R_pred : nullptr, &s->T, &sc.good);
  // The per-frame gyro prior is tight (refine.sigma_rot_rad): when the fused attitude has
  // drifted from what the scene says, it holds the pose off the landmarks and every frame fails
  // on RMS (a 10-minute run: 24 s degraded at a stretch). Vision's own rotation, as far as the
  // rotation check allows, decides instead; the attitude then re-converges.
  bool attitude_drift = false;
  if (s->have_gyro && opt_.gyro_attitude && s->rms > opt_.max_rms_px) {
    SE3d T_loose = s->T_pred;
    const double rms_loose =
        refiner_.refine(sc.obs, prior ? &calib_.constraint : nullptr, trocar(), &R_pred, &T_loose,
                        &sc.good_loose, opt_.sanity_rotation_deg * kDeg / 3);
    if (rms_loose <= opt_.max_rms_px) {
      s->T = T_loose;
      s->rms = rms_loose;
      sc.good.swap(sc.good_loose);
      attitude_drift = true;
    }
  }
  keepSupportingLandmarks(s);
  if (s->inliers < opt_.min_inliers) {
    s->why = Rejection::kInliers;
  } else if (s->rms > opt_.max_rms_px) {
    s->why = Rejection::kRms;
  } else if (s->have_gyro && (s->T.so3() * s->T_pred.so3().inverse()).log().norm() >=
                                 opt_.sanity_rotation_deg * kDeg) {
    s->why = Rejection::kRotation;
  }
  if (s->why == Rejection::kNone && s->have_gyro && opt_.gyro_attitude)
    fuseAttitude(attitude_drift, s);
}

// Keep only landmarks consistent with the refined pose (and those the left eye did not see).
void Odometry::keepSupportingLandmarks(FrameStep* s) {
  Scratch& sc = *scratch_;
  sc.keep.assign(lms_.size(), 0);
  for (size_t j = 0; j < sc.obs.size(); ++j)
    if (sc.good[j] && sc.obs[j].cam == 0) sc.keep[sc.who[j]] = 1, ++s->inliers;
  if (inspect_) {
    std::vector<uint8_t> in_pnp(lms_.size(), 0);
    for (size_t i = 0; i < sc.in.size() && i < sc.pidx.size(); ++i) in_pnp[sc.pidx[i]] = sc.in[i];
    for (size_t j = 0; j < lms_.size(); ++j) {
      if (sc.keep[j] || !lms_[j].seen[0]) continue;
      inspectPoint(lms_[j], in_pnp[j] ? PointFate::kRefineOutlier : PointFate::kRansacOutlier);
    }
  }
  size_t w = 0;
  for (size_t j = 0; j < lms_.size(); ++j)
    if (sc.keep[j] || !lms_[j].seen[0]) lms_[w++] = lms_[j];
  lms_.resize(w);
}

// 3d. The attitude is the gyro's, corrected towards vision's with a small gain (a complementary
// filter, time constant 1 / (gain * rate)): tissue that moves (breathing) or a slowly biased
// landmark map cannot turn it, only a persistent disagreement can. Averaging from the start:
// the gain begins at 1/2 and decays to attitude_gain. Then the translation again, with the
// rotation held there; vision must support the held attitude too.
void Odometry::fuseAttitude(bool attitude_drift, FrameStep* s) {
  Scratch& sc = *scratch_;
  if (attitude_drift) attitude_updates_ = std::min(attitude_updates_, kAttitudeRecoverFrames);
  ++attitude_updates_;
  const double gain = std::max(opt_.attitude_gain, 1.0 / (1.0 + attitude_updates_));
  R_att_c_w_ = SO3d::interpolate(R_att_c_w_, s->T.so3(), gain);
  bias_jacobian_ *= 1.0 - gain;
  const Eigen::Vector3d c_w = -(s->T.so3().inverse() * s->T.translation());  // same centre
  SE3d T_att(R_att_c_w_, -(R_att_c_w_ * c_w));
  const bool prior = usesImu() && trocarKnown();
  s->rms = refiner_.refine(sc.obs, prior ? &calib_.constraint : nullptr, trocar(), &R_att_c_w_,
                           &T_att, &sc.good, 1e-7);
  s->T = T_att;
  if (!(s->rms <= opt_.max_rms_px)) {
    // Vision's own pose passed every check but the held attitude does not fit the scene: the
    // attitude has drifted (gyro bias, the map's own drift), not the tissue. Re-converge within
    // ~kAttitudeRecoverFrames instead of the filter's 10 s, which would leave the pose degraded
    // all that time (seen in a 10-minute run: 16 s).
    s->why = Rejection::kHeldRms;
    attitude_updates_ = std::min(attitude_updates_, kAttitudeRecoverFrames);
  }
}

// 4. Keyframes (Algorithm 1 lines 6-7, deferred to runKeyframeJob).
bool Odometry::decideKeyframe(const FrameStep& s) {
  const double since_kf = (s.t - t_kf_) * 1e-9;
  const double rot_kf = (s.T.so3() * T_c_w_kf_.so3().inverse()).log().norm();
  const bool job_idle = job_->state.load(std::memory_order_acquire) == KeyframeJob::kIdle;
  // Plenty of landmarks tracked, yet no sane pose fits them, frame after frame: the map has
  // drifted from the pose (the constraint and the gyro hold the pose; nothing holds the map
  // before the windowed optimisation). Rebuild it at the current pose, as after an occlusion,
  // rather than stay degraded until the old landmarks die out (seen: 24 s in a 10-minute run).
  map_conflicts_ =
      s.why == Rejection::kRms || s.why == Rejection::kHeldRms ? map_conflicts_ + 1 : 0;
  const bool refresh = job_idle && map_conflicts_ >= kMapRefreshFrames;
  if (refresh) {
    if (inspect_) {
      inspect_->map_refreshed = true;
      for (const Landmark& l : lms_) inspectPoint(l, PointFate::kLost);
    }
    lms_.clear();
    map_conflicts_ = 0;
  }
  // One keyframe at a time: the next is decided once the last one's landmarks are in.
  const bool keyframe =
      usesVision() && job_idle &&
      (refresh || static_cast<int>(lms_.size()) < opt_.keyframe_min_tracked ||
       since_kf > opt_.keyframe_max_interval_s || rot_kf > opt_.keyframe_max_rotation_deg * kDeg);
  const bool tracking = s.status == TrackingStatus::kTracking;
  if (keyframe) deferKeyframe(s.t, s.T, tracking, opt_.variant == Variant::kV4 && tracking);
  return keyframe;
}

OdometryEstimate Odometry::estimate(const FrameStep& s, bool keyframe) const {
  OdometryEstimate out;
  out.t_ns = s.t;
  out.T_w_c = s.T.inverse();
  out.status = s.status;
  out.tracked = s.inliers;
  out.rms_px = s.rms;
  out.rejection = s.status == TrackingStatus::kTracking ? Rejection::kNone : s.why;
  out.quality = s.status == TrackingStatus::kTracking
                    ? std::min(1.0, s.inliers / 100.0) * std::exp(-0.5 * s.rms * s.rms)
                    : 0.0;
  out.keyframe = keyframe;
  out.p_w_trocar = trocar();
  out.trocar_trusted = trocarKnown();
  return out;
}

void Odometry::deferKeyframe(int64_t t, const SE3d& T_c_w, bool tracking, bool shaft_line) {
  // The keyframe policy's clocks start now.
  t_kf_ = t;
  T_c_w_kf_ = T_c_w;
  if (shaft_line) trocar_est_.add(T_c_w.inverse());
  if (!usesVision()) return;
  lk_[0]->saveKeyframe();
  lk_[1]->saveKeyframe();
  KeyframeJob& j = *job_;
  j.t_ns = t;
  j.T_c_w = T_c_w;
  j.occupied.clear();
  const float inv_k = 1.0f / static_cast<float>(1 << down_);
  for (const Landmark& l : lms_)
    if (l.seen[0]) j.occupied.push_back(((l.u[0].array() + 0.5f) * inv_k - 0.5f).cast<double>());
  startRecord(t, T_c_w, tracking);
  j.state.store(KeyframeJob::kRequested, std::memory_order_release);
}

// The keyframe's record for the optimisation: what it sees now; mergeKeyframe adds what it made.
void Odometry::startRecord(int64_t t, const SE3d& T_c_w, bool tracking) {
  record_.clear();
  record_ready_ = false;
  record_.index = keyframes_;
  record_.t_ns = t;
  record_.T_c_w = T_c_w;
  record_.tracking = tracking;
  record_.T_total = T_total_;
  record_.T_align = T_align_;
  record_.world_settled = !ir_align_.active || ir_align_.settled;
  record_.p_w_trocar = trocar();
  record_.trocar_known = trocarKnown();
  for (const Landmark& l : lms_)
    record_.observed.push_back({l.id, {l.u[0], l.u[1]}, {l.seen[0], l.seen[1]}});
}

bool Odometry::takeKeyframeRecord(KeyframeRecord* out) {
  if (!record_ready_) return false;
  std::swap(*out, record_);
  record_ready_ = false;
  return true;
}

// Feedback from the windowed optimisation (map_correction.h). D maps the world the odometry
// is in to the window's: p_w_new = D p_w. Poses T_c_w become T_c_w D^-1.
// The attitude's error from integrating with the old biases (bias_jacobian_), as a world map
// about the camera's centre: T_c_w D^-1 turns the attitude by it and keeps the centre.
SE3d Odometry::biasAttitudeMap() const {
  Eigen::Vector3d delta_c = Eigen::Vector3d::Zero();
  for (int b = 0; b < static_cast<int>(bias_next_.size()); ++b)
    delta_c += gyro_.board(b).T_c_i.so3() * (gyro_.gyroBias(b) - bias_next_[b]);
  if (bias_next_.empty()) return SE3d();
  const double n = static_cast<double>(bias_next_.size());
  const SO3d R = SO3d::exp(bias_jacobian_ * (delta_c / n));  // R_c_w(true) = R_c_w(est) R
  // R_c_w' = R_c_w R about the camera's centre (measured: about the trocar, the depth the
  // translation held went wrong instead: 2.9 mm against 0.84 mm).
  const Eigen::Vector3d centre = T_c_w_prev_.inverse().translation();
  const SE3d D_inv(R, centre - R * centre);
  return D_inv.inverse();
}

namespace {
// Of a correction of `size`, the share to apply when the estimate that asks for it is good to
// `resolution` (both > 0): Wiener's max(0, 1 - res^2 / size^2).
double shrinkFactor(double size, double resolution) {
  if (resolution <= 0) return 1.0;
  if (size <= resolution) return 0.0;
  return 1.0 - (resolution * resolution) / (size * size);
}
}  // namespace

void Odometry::shrinkBiases(const MapCorrection& c) {
  bias_next_.clear();
  const int n = std::min(static_cast<int>(c.gyro_bias.size()), gyro_.boards());
  for (int b = 0; b < n; ++b) {
    const Eigen::Vector3d old = gyro_.gyroBias(b);
    if (!c.gyro_bias[b].allFinite()) {
      bias_next_.push_back(old);
      continue;
    }
    const Eigen::Vector3d change = c.gyro_bias[b] - old;
    bias_next_.push_back(old +
                         shrinkFactor(change.norm(), opt_.bias_resolution_dps * kDeg) * change);
  }
}

SE3d Odometry::shrinkWorldMap(const SE3d& D, bool* shrunk) const {
  const Eigen::Vector3d centre = T_c_w_prev_.inverse().translation();
  const Eigen::Vector3d move = D * centre - centre;
  const double k = shrinkFactor(D.so3().log().norm(), opt_.correction_resolution_deg * kDeg);
  const double k_move = shrinkFactor(1e3 * move.norm(), opt_.correction_resolution_mm);
  *shrunk = k < 1.0 || k_move < 1.0;
  if (!*shrunk) return D;
  // The camera's centre goes part of the way to where the window put it, the rotation about it
  // part of the way too, each by its own resolution.
  const SO3d R = SO3d::exp(k * D.so3().log());
  const Eigen::Vector3d to = k_move < 1.0 ? Eigen::Vector3d(centre + k_move * move) : D * centre;
  return SE3d(R, to - R * centre);
}

bool Odometry::applyCorrection(const MapCorrection& c, CorrectionApplied* out) {
  if (c.window <= correction_window_) return false;
  // Biases alone: the attitude (and the pose) turn by what the old bias did to them; the map
  // stays, so vision keeps the tracks it has (measured: moving the landmarks with the pose,
  // 1.87 mm against 0.84 mm on the sweep with its gyro calibration off).
  const bool bias_only = !c.moves_world;
  shrinkBiases(c);
  const SE3d D_bias = bias_only && opt_.bias_attitude ? biasAttitudeMap() : SE3d();
  bias_jacobian_.setZero();
  const SE3d D_asked = c.T_total * T_total_.inverse() * D_bias;
  bool shrunk = false;
  const SE3d D = bias_only ? D_asked : shrinkWorldMap(D_asked, &shrunk);
  // The window's landmarks are in the world it asked for; in the one applied they move by this.
  const SE3d D_held = D * D_asked.inverse();
  CorrectionApplied a;
  a.window = c.window;
  const Eigen::Vector3d centre = T_c_w_prev_.inverse().translation();
  a.translation_mm = 1e3 * (D * centre - centre).norm();
  a.rotation_deg = D.so3().log().norm() / kDeg;
  for (Landmark& l : lms_) {
    const auto it =
        std::lower_bound(c.landmarks.begin(), c.landmarks.end(), l.id,
                         [](const CorrectedLandmark& x, uint32_t id) { return x.id < id; });
    if (it != c.landmarks.end() && it->id == l.id && it->p_w.allFinite()) {
      l.p_w = shrunk ? D_held * it->p_w : it->p_w;
      ++a.landmarks;
    } else if (!bias_only) {
      l.p_w = D * l.p_w;
      ++a.moved;
    }
  }
  moveState(D, !bias_only);
  // The world this odometry now lives in: the window's, or part of the way to it.
  const SE3d T_total = shrunk ? D * T_total_ : c.T_total;
  record_.T_total = T_total;
  for (int b = 0; b < static_cast<int>(bias_next_.size()); ++b) gyro_.setGyroBias(b, bias_next_[b]);
  T_total_ = T_total;
  correction_window_ = c.window;
  if (out) *out = a;
  return true;
}

void Odometry::moveState(const SE3d& D, bool world) {
  const SE3d D_inv = D.inverse();
  // A window's world move while the IR pairs are held (after settling): they move with it.
  if (world && ir_align_.active && ir_align_.settled) ir_align_.after.moveOdometryWorld(D);
  T_c_w_prev_ = T_c_w_prev_ * D_inv;
  T_c_w_kf_ = T_c_w_kf_ * D_inv;
  R_att_c_w_ = R_att_c_w_ * D_inv.so3();
  job_->T_c_w = job_->T_c_w * D_inv;  // the odometry thread's alone (the matcher reads images)
  record_.T_c_w = record_.T_c_w * D_inv;
  if (world) {
    record_.p_w_trocar = D * record_.p_w_trocar;
    trocar_est_.transform(D);
  }
  // The published pose stays where it was and follows over correction_frames.
  T_blend0_ =
      (blend_step_ < opt_.correction_frames
           ? SE3d::exp((1.0 - double(blend_step_) / opt_.correction_frames) * T_blend0_.log())
           : SE3d()) *
      D_inv;
  blend_step_ = 0;
}

void Odometry::accumulateIrAlignment(int64_t t, bool tracking) {
  // IR poses older than this frame's match can go (the vector never reallocates).
  size_t k = 0;
  while (k < ir_.size() && ir_[k].t_ns < t - opt_.ir_match_ns) ++k;
  ir_.erase(ir_.begin(), ir_.begin() + static_cast<ptrdiff_t>(k));
  if (!tracking || ir_.empty() || std::llabs(ir_.front().t_ns - t) > opt_.ir_match_ns) return;
  const SE3d& T_w_c_ir = ir_.front().T_w_c;
  const SE3d T_w_c = T_c_w_prev_.inverse();
  (ir_align_.settled ? ir_align_.after : ir_align_.before).add(T_w_c_ir, T_w_c);
}

// The world map D with T_w_c(IR) ≈ D T_w_c over the pairs (ir_alignment.h), in two steps.
// At ir_settle_s the pairs so far: windows may be solved from then on. At ir_align_s the
// centres of the pairs since, in the world the first step made, where those before it have a
// mean of zero: so the mean over all of them is the later pairs', scaled by their share.
void Odometry::settleIrAlignment() {
  ir_align_.settled = true;
  record_.world_settled = true;  // the record being filled: windows may be solved over it
  moveWorld(ir_align_.before.solve());
}

void Odometry::applyIrAlignment() {
  ir_align_.active = false;
  ir_.clear();
  record_.world_settled = true;
  if (!ir_align_.settled) return moveWorld(ir_align_.before.solve());
  // The second step moves the centre alone. Over the breath the pairs' rotations take in the
  // odometry's own error (a gyro calibration 0.47 deg/s off: full's rotation 0.302 deg with
  // the first second's rotation, 0.363 with the breath's), while the tissue's lift is all in
  // the centres.
  const IrAlignment& a = ir_align_.after;
  const double share =
      static_cast<double>(a.pairs()) / std::max(1, a.pairs() + ir_align_.before.pairs());
  moveWorld(SE3d(SO3d(), share * a.solveTranslation()));
}

void Odometry::moveWorld(const SE3d& D) {
  for (Landmark& l : lms_) l.p_w = D * l.p_w;
  moveState(D, true);  // the record being filled too: it is in the aligned world now
  T_align_ = D * T_align_;
  record_.T_align = T_align_;
}

SE3d Odometry::published(const SE3d& T_w_c) {
  if (blend_step_ >= opt_.correction_frames) return T_w_c;
  ++blend_step_;
  const double s = 1.0 - double(blend_step_) / opt_.correction_frames;
  return SE3d::exp(s * T_blend0_.log()) * T_w_c;
}

void Odometry::mergeKeyframe() {
  // Tracked into the current images by trackKeyframePoints: in process() that is the next
  // frame; in the daemon, whichever frame runs when the matching thread is done.
  KeyframeJob& j = *job_;
  const EyeJob &e0 = *eye_job_[0], &e1 = *eye_job_[1];
  const SE3d T_w_kf = j.T_c_w.inverse();
  const size_t n = e0.kf_points;
  if (inspect_) {
    inspect_->keyframe_t_ns = j.t_ns;
    inspect_->keyframe_matches = static_cast<int>(j.points.size());
  }
  for (size_t i = 0; i < n; ++i) {
    if (!e0.kf_status[i] && !e1.kf_status[i]) continue;
    const StereoPoint& p = j.points[i];
    Landmark l;
    l.id = next_landmark_id_++;
    l.x_c = p.p_c0;
    l.p_w = T_w_kf * p.p_c0;
    l.anchor = keyframes_;
    l.u[0] = e0.kf_to[i];
    l.u[1] = e1.kf_to[i];
    l.seen[0] = e0.kf_status[i] != 0;
    l.seen[1] = e1.kf_status[i] != 0;
    lms_.push_back(l);
    record_.created.push_back({l.id, l.x_c});
    record_.created_seen.push_back(
        {l.id, {toFullResolution(p.u0), toFullResolution(p.u1)}, {true, true}});
  }
  record_ready_ = record_.index == keyframes_;
  ++keyframes_;
  j.state.store(KeyframeJob::kIdle, std::memory_order_release);
}

void Odometry::inspectPoint(const Landmark& l, PointFate fate) {
  FrameInspection::Point& p = inspect_->points.emplace_back();
  p.id = l.id;
  p.u[0] = l.u[0], p.u[1] = l.u[1];
  p.seen[0] = l.seen[0], p.seen[1] = l.seen[1];
  p.fate = fate;
  p.p_w = l.p_w;
}

// The frame's outcome and its live landmarks: new, inlier (the left eye's, when the pose was
// refined on them) or merely tracked.
void Odometry::finishInspection(const FrameStep& s, const OdometryEstimate& e) {
  FrameInspection& in = *inspect_;
  in.t_ns = e.t_ns;
  in.status = e.status;
  in.rejection = e.rejection;
  in.keyframe = e.keyframe;
  in.refined = s.refined;
  in.tracked = e.tracked;
  in.rms_px = e.rms_px;
  in.T_w_c = e.T_w_c;
  in.p_w_trocar = e.p_w_trocar;
  in.trocar_trusted = e.trocar_trusted;
  in.trocar_estimated = opt_.variant == Variant::kV4;
  in.trocar_lines = trocar_est_.lines();
  for (const Landmark& l : lms_) {
    inspectPoint(l, l.id >= inspect_new_id_  ? PointFate::kNew
                    : s.refined && l.seen[0] ? PointFate::kInlier
                                             : PointFate::kTracked);
  }
}

}  // namespace trocar
