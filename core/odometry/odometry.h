#pragma once
// Constrained visual-inertial odometry: the paper's Algorithm 1, one stereo frame at a time.
//   1 gyro update on the sphere about the trocar (eq. update_imu)
//   2 Lucas-Kanade tracking of every live landmark in each eye, initialised by the prediction
//   3 PnP in RANSAC from the prediction, refinement with the pivot and gyro priors, and the
//     sanity checks (rotation against the gyro, translation against the constraint)
//   4 on a keyframe: ORB stereo matching, triangulation, landmarks anchored in the keyframe
//     (eq_res2D_new), and (V4) a new shaft line for the trocar estimate.
// Variants (paper Table tab_fig4): V1 gyro only; V2 LK/PnP only; V3 both, trocar given;
// V4 both, trocar estimated online. Callable synchronously: process(frame) -> estimate.
#include <Eigen/Core>
#include <cstdint>
#include <memory>
#include <string>
#include <vector>

#include "core/frontend/lk_tracker.h"
#include "core/frontend/stereo_matcher.h"
#include "core/io/calibration.h"
#include "core/odometry/frame_inspection.h"
#include "core/odometry/gyro_integrator.h"
#include "core/odometry/ir_alignment.h"
#include "core/odometry/keyframe_record.h"
#include "core/odometry/known_rotation_pnp.h"
#include "core/odometry/map_correction.h"
#include "core/odometry/pose_refiner.h"
#include "core/odometry/trocar_estimator.h"
#include "core/optimization/optimization_options.h"
#include "core/types/messages.h"

namespace trocar {

class Helper;  // core/rt/helper.h

enum class Variant { kV1, kV2, kV3, kV4 };
enum class TrackingStatus { kInitialising, kTracking, kDegraded, kLost };
const char* toString(TrackingStatus s);
/// Why vision did not support a frame's pose (kNone when it did, or the variant uses no vision).
enum class Rejection {
  kNone,
  kImages,     ///< the images could not be tracked (LK pyramid refused them)
  kFewTracks,  ///< fewer tracked landmarks than min_inliers
  kPnp,        ///< PnP-RANSAC found no pose with min_inliers inliers
  kPivot,      ///< PnP translation off the trocar constraint by more than sanity_pivot_m
  kInliers,    ///< refined pose kept fewer than min_inliers landmarks
  kRms,        ///< refined reprojection RMS above max_rms_px
  kRotation,   ///< refined rotation off the gyro prediction by more than sanity_rotation_deg
  kHeldRms,    ///< with the rotation held at the fused attitude, RMS above max_rms_px
};
constexpr int kRejectionCount = static_cast<int>(Rejection::kHeldRms) + 1;
/// "", "images", "few-tracks", "pnp", "pivot", "inliers", "rms", "rotation", "held-rms".
const char* toString(Rejection r);
/// The check that failed, in a sentence naming its option ("" for kNone).
const char* describe(Rejection r);
/// "V1".."V4" (case-insensitive); throws InputError otherwise.
Variant parseVariant(const std::string& s);
const char* toString(Variant v);

struct OdometryOptions {
  Variant variant = Variant::kV4;
  LkOptions lk;
  StereoMatcherOptions stereo;
  PoseRefinerOptions refine;
  TrocarEstimatorOptions trocar;
  int min_inliers = 25;            ///< fewer: vision does not support the pose
  int keyframe_min_tracked = 150;  ///< fewer live landmarks: new keyframe
  double keyframe_max_interval_s = 0.5;
  double keyframe_max_rotation_deg = 8.0;
  int max_landmarks = 300;
  double ransac_px = 2.0;
  int ransac_iterations = 60;
  double sanity_rotation_deg = 1.5;  ///< refined rotation vs gyro prediction
  double sanity_pivot_m = 0.003;     ///< PnP translation vs the constraint
  double max_rms_px = 1.5;
  /// Per frame, how far the rotation prior moves from the prediction towards the gyro-only
  /// attitude (0: never; 0.1: a time constant of ~10 frames). Chosen on simulated data, whose
  /// gyro calibration is exact: real gyro bias drift may want less.
  double attitude_blend = 0.1;
  /// With the gyro: the pose's rotation is the gyro-propagated attitude, pulled towards the
  /// vision rotation by attitude_gain per frame (10 s at 60 Hz); vision then fixes the
  /// translation (the insertion depth, with the pivot prior). false: the refined rotation as is.
  bool gyro_attitude = true;
  double attitude_gain = 1.0 / 600;
  /// When a window's gyro bias arrives without its world (feedback_pose off): rotate the
  /// attitude by what the old bias made it integrate, J δ (see bias_jacobian_), instead of
  /// leaving the filter 10 s to forget it.
  bool bias_attitude = true;
  double initial_insertion_m = 0.085;  ///< without an IR tracker: nominal depth at start
  /// The insertion depth's rate, from the frames vision supports (smoothed over this time
  /// constant), carries the gyro's prediction along the shaft; through frames vision does not
  /// support (an occlusion, smoke) it decays over insertion_coast_s. A hand that moves the
  /// scope in or out does not stop when the view goes: held still instead, the depth was 1.7
  /// mm off after the occlusion scenario's 1 s. 0: the depth is held.
  double insertion_rate_tau_s = 0.25;
  double insertion_coast_s = 1.0;
  int64_t ir_match_ns = 5'000'000;  ///< IR pose this close to the first frame initialises
  /// With an IR tracker: after its first pose starts the odometry, the world is aligned to its
  /// poses over this long (IrAlignment), so the world has the noise of ~80 IR poses instead of
  /// one (the simulator's: 0.25 mm and 0.03 deg each) and, over one breath (3-6 s), sits at the
  /// tissue's mean height rather than where the breath was at the start. No window is solved
  /// before ir_settle_s (KeyframeRecord::world_settled). 0: the first pose alone.
  double ir_align_s = 4.0;
  /// The first step of that alignment, with the pairs so far (capped by ir_align_s): windows
  /// are solved from then on, and the rest of ir_align_s moves the world once more. Windows
  /// that waited the whole breath let a wrong gyro calibration run 4 s (seed 32, 0.47 deg/s
  /// off: full's rotation 0.303 -> 0.375 deg).
  double ir_settle_s = 1.0;
  /// How far past the last gyro sample a frame may be (the last rate is held). 0 for recorded
  /// sequences (exact); a live daemon uses a few ms rather than wait up to 4.5 ms (220 Hz) for
  /// the sample after the frame: at 1000 deg/s^2 holding the rate 5 ms costs 0.01 deg.
  int64_t max_gyro_extrapolation_ns = 0;
  /// A window's correction moves the odometry at once but the published pose over this many
  /// frames (1/6 s at 60 Hz), so an AR overlay glides instead of jumping.
  int correction_frames = 10;
  /// What a window resolves: its rotation and its gyro biases are estimates too, a few
  /// hundredths of a degree and of a degree per second off on a calibrated rig
  /// (docs/optimization.md, "Resolution"). A correction is shrunk by it, each part by
  /// max(0, 1 - res^2 / size^2): one far beyond the resolution applies in full, one within it
  /// not at all (the odometry's gyro, exact up to that bias, is better there). 0: in full.
  double correction_resolution_deg = 0;
  double bias_resolution_dps = 0;
  /// The same for the camera centre's move (mm): a window's depth is its least certain part
  /// (a narrow view's rotation-translation ambiguity along the shaft).
  double correction_resolution_mm = 0;
  /// The paper's windowed optimisation (§IV-C) after the keyframes, fed back: "full" is V4 with
  /// it. The odometry does not run it; whoever wires the stages does (trocar replay, trocard).
  bool optimise = false;
  KeyframeOptimizerOptions optimization;
};

struct OdometryEstimate {
  int64_t t_ns = 0;
  SE3d T_w_c;
  TrackingStatus status = TrackingStatus::kInitialising;
  double quality = 0;  ///< 0 … 1: inlier support × reprojection quality
  int tracked = 0;     ///< landmarks supporting the pose
  double rms_px = 0;
  Rejection rejection = Rejection::kNone;  ///< why the status is not tracking, if vision said no
  bool keyframe = false;
  Eigen::Vector3d p_w_trocar = Eigen::Vector3d::Zero();
  bool trocar_trusted = false;
};

class Odometry {
 public:
  Odometry(const SequenceCalibration& calib, const OdometryOptions& options);
  ~Odometry();

  void addImu(const ImuSample& s) { gyro_.add(s); }
  void addMag(const MagSample& s);
  void addIr(const PoseStamped& p);
  /// The source has an IR tracker: wait for its (late) pose to initialise, do not fall back to
  /// gravity and magnetometer.
  void expectIr(bool yes) { expect_ir_ = yes; }
  /// True when the data frame t_ns needs has arrived: IMU samples up to t_ns (true time) for the
  /// variants that use them, and before initialisation the IR pose of t_ns if one is expected.
  bool ready(int64_t t_ns) const;
  /// While the world is aligned to the IR (ir_align_s): the IR pose that may pair with t_ns (up
  /// to ir_match_ns after it) has not come, and the IMU has not gone 200 ms past t_ns without
  /// one (a tracker that dropped out). A replay, which may wait, holds the frame back; a live
  /// source does not (the pair is then missed).
  bool irPairPending(int64_t t_ns) const;
  /// track(frame), then runKeyframeJob() if it asked for a keyframe: everything synchronous.
  OdometryEstimate process(const StereoFrame& frame);
  /// The per-frame step (Algorithm 1 lines 2-5): the pose of `frame`. On a keyframe it keeps
  /// the frame's LK pyramids and requests the keyframe's stereo matching (Algorithm 1 lines
  /// 6-7), which runKeyframeJob() does — on another thread in the daemon, so the real-time
  /// path never waits for ORB. A later track() tracks the new points from the keyframe into
  /// its frame and adds them as landmarks; until then no further keyframe is requested.
  OdometryEstimate track(const StereoFrame& frame);
  /// Runs a requested keyframe's stereo matching. Safe to call from one other thread while
  /// track() runs; returns false if nothing was requested. With a helper that only this thread
  /// posts to (process() passes the eye helper, idle between steps; never while track() may
  /// run), the right image's features are detected on it (StereoMatcher::match).
  bool runKeyframeJob(Helper* helper = nullptr);
  bool keyframeJobRequested() const;
  /// The newest keyframe whose landmarks have been merged, once: swapped into *out (give it a
  /// record reserved like the odometry's, and nothing allocates). False if none is new.
  bool takeKeyframeRecord(KeyframeRecord* out);
  bool keyframeRecordReady() const { return record_ready_; }
  /// Applies a solved window between two frames (never waits, never allocates): the window's
  /// landmarks where it holds them, every other live landmark, the pose, the attitude and a
  /// pending keyframe moved with the window's newest keyframe, and the gyro biases. The
  /// published pose follows over correction_frames. A correction not newer than the last one
  /// applied is ignored (false).
  bool applyCorrection(const MapCorrection& c, CorrectionApplied* out = nullptr);
  /// Tracks the right eye on `helper`'s thread while track() tracks the left (null: both on
  /// the caller's). The estimates are the same bit for bit; a helper late to take the eye
  /// leaves it to track() after helper_pickup_ns (Helper::finish). The helper must serve for as
  /// long as the odometry is used with it.
  void useHelper(Helper* helper) { helper_ = helper; }
  /// Eyes the helper was late for and track() tracked itself.
  uint64_t eyesTakenBack() const;
  /// From now on every track() fills *out with what it did with each landmark (the debug view;
  /// null: stop). Offline only: filling it allocates.
  void inspect(FrameInspection* out) { inspect_ = out; }

 private:
  struct Landmark {
    uint32_t id = 0;
    Eigen::Vector3d p_w;
    Eigen::Vector3d x_c;  ///< in the anchor keyframe's camera frame (eq_res2D_new)
    int anchor = 0;       ///< keyframe index
    Eigen::Vector2f u[2];
    bool seen[2] = {false, false};
  };
  struct Scratch;
  /// What one frame's steps (Algorithm 1 lines 2-5) hand each other.
  struct FrameStep {
    int64_t t = 0;
    SE3d T_pred;             ///< step 1's prediction
    bool have_gyro = false;  ///< the gyro covered [t_prev, t]
    bool images_ok = false;  ///< both pyramids were built
    SE3d T;                  ///< the pose so far
    TrackingStatus status = TrackingStatus::kLost;
    bool refined = false;  ///< refinePose ran (the landmarks' fates are judged)
    double rms = 0;
    int inliers = 0;
    Rejection why = Rejection::kNone;
  };
  bool initialise(int64_t t, SE3d* T_c_w);
  OdometryEstimate startTracking(const StereoFrame& f, const SE3d& T_c_w);
  void predict(FrameStep* s);
  void trackLandmarks(const StereoFrame& f, FrameStep* s);
  struct EyeJob;
  /// One eye's LK into its scratch (EyeJob): its image pushed, each landmark it saw tracked.
  /// Reads the landmarks only: both eyes run at once.
  void trackEye(EyeJob& job);
  void trackKeyframePoints(EyeJob& job);
  void bothEyes(bool again);
  /// A pixel of the level keyframes are matched on, at full resolution.
  Eigen::Vector2f toFullResolution(const Eigen::Vector2d& x) const;
  bool solvePnp(const FrameStep& s, SE3d* T_pnp, Rejection* why);
  bool pivotSane(const SE3d& T_pnp, Rejection* why) const;
  void refinePose(const SE3d& T_pnp, FrameStep* s);
  void keepSupportingLandmarks(FrameStep* s);
  void fuseAttitude(bool attitude_drift, FrameStep* s);
  bool decideKeyframe(const FrameStep& s);
  OdometryEstimate estimate(const FrameStep& s, bool keyframe) const;
  SE3d published(const SE3d& T_w_c);
  bool generalPnp(const SE3d& T_init, SE3d* T_pnp);
  struct KeyframeJob;
  void deferKeyframe(int64_t t, const SE3d& T_c_w, bool tracking, bool shaft_line);
  void startRecord(int64_t t, const SE3d& T_c_w, bool tracking);
  void mergeKeyframe();
  bool usesImu() const { return opt_.variant != Variant::kV2; }
  bool usesVision() const { return opt_.variant != Variant::kV1; }
  bool trocarKnown() const;
  Eigen::Vector3d trocar() const;

  SequenceCalibration calib_;
  OdometryOptions opt_;
  GyroIntegrator gyro_;
  std::unique_ptr<LkTracker> lk_[2];
  int down_ = 0;  ///< halvings from the frames to the level LK tracks and keyframes match
  std::unique_ptr<StereoMatcher> matcher_;
  PoseRefiner refiner_;
  TrocarEstimator trocar_est_;
  KnownRotationPnp pnp_;
  std::unique_ptr<Scratch> scratch_;
  std::vector<PoseStamped> ir_;
  struct {
    bool active = false, settled = false;
    int64_t settle_ns = 0, until_ns = 0;
    IrAlignment before, after;  ///< the pairs before and after settling
  } ir_align_;
  std::vector<Eigen::Vector3d> mag_c_;
  std::vector<Landmark> lms_;
  bool initialised_ = false, expect_ir_ = false;
  int64_t t_prev_ = 0, t_kf_ = 0;
  SE3d T_c_w_prev_, T_c_w_kf_;
  SO3d R_att_c_w_;  ///< the gyro-propagated attitude (V1's rotation; fused with vision's by
                    ///< attitude_gain when gyro_attitude)
  int attitude_updates_ = 0;
  double insertion_rate_ = 0;  ///< m/s, d(depth)/dt
  /// ∂ε/∂δ: the attitude's error ε (world frame, R_w_c_est = Exp(ε) R_w_c) per rad/s of error
  /// δ in the gyro's bias (camera frame) since the bias was last set. The gyro step adds
  /// -R_w_c Δt, each fusion with vision scales it by 1 - gain (a preintegration's bias
  /// Jacobian, for the complementary filter).
  Eigen::Matrix3d bias_jacobian_ = Eigen::Matrix3d::Zero();
  /// The world map that turns the pose by -J δ, δ the biases' change (applyCorrection).
  SE3d biasAttitudeMap() const;
  /// Moves the odometry's state into a world moved by D (p_w_new = D p_w): pose, attitude,
  /// keyframe reference, pending keyframe, record, trocar lines; the published pose follows
  /// over correction_frames. Landmarks are the caller's; `world` false: the pose alone turns
  /// (a bias's attitude map), the trocar's lines stay.
  void moveState(const SE3d& D, bool world);
  /// The IR alignment (ir_align_s): each tracking frame's IR pair added; at the end, applied.
  void accumulateIrAlignment(int64_t t, bool tracking);
  /// The point the gyro's prediction pivots about (predict()).
  Eigen::Vector3d pivotPoint() const;
  /// The insertion rate after frame s (insertion_rate_tau_s), before T_c_w_prev_ moves on.
  void updateInsertionRate(const FrameStep& s);
  void settleIrAlignment();
  void applyIrAlignment();
  /// Moves landmarks and state into the world D (p_w_new = D p_w), recorded in T_align.
  void moveWorld(const SE3d& D);
  /// The biases a correction leaves in use (bias_resolution_dps) into bias_next_.
  void shrinkBiases(const MapCorrection& c);
  /// The world map D a correction's T_total asks for, its rotation shrunk about the camera's
  /// centre by correction_resolution_deg and the centre's move by correction_resolution_mm.
  SE3d shrinkWorldMap(const SE3d& D, bool* shrunk) const;
  std::vector<Eigen::Vector3d> bias_next_;  ///< reserved per board
  /// The inspection (inspect()): the landmarks dropped in this frame are added as they go, the
  /// live ones by finishInspection at the end.
  FrameInspection* inspect_ = nullptr;
  uint32_t inspect_new_id_ = 0;  ///< landmarks with this id or above joined this frame
  void inspectPoint(const Landmark& l, PointFate fate);
  void finishInspection(const FrameStep& s, const OdometryEstimate& e);
  int map_conflicts_ = 0;  ///< consecutive frames whose landmarks do not fit any sane pose
  int keyframes_ = 0;
  std::unique_ptr<KeyframeJob> job_;
  std::unique_ptr<EyeJob> eye_job_[2];
  Helper* helper_ = nullptr;
  uint32_t next_landmark_id_ = 0;
  KeyframeRecord record_;  ///< being filled (deferKeyframe .. mergeKeyframe)
  bool record_ready_ = false;
  uint64_t correction_window_ = 0;
  SE3d T_total_;   ///< the corrections applied so far (map_correction.h)
  SE3d T_align_;   ///< the IR alignment applied (keyframe_record.h)
  SE3d T_blend0_;  ///< published = blend * internal; blend goes from T_blend0_ to identity
  int blend_step_ = 0;
};

}  // namespace trocar
