#include "core/optimization/window_builder.h"

#include <algorithm>
#include <map>
#include <set>

#include "core/odometry/rate_pieces.h"

namespace trocar {

namespace {
constexpr int64_t kMaxGyroGapNs = 50'000'000;  // as GyroIntegrator: longer is missing data
constexpr int64_t kMagMeanNs = 200'000'000;    // 5 samples at 25 Hz
constexpr int kMinMagSamples = 3;
}  // namespace

WindowBuilder::WindowBuilder(const SequenceCalibration& calib, const WindowBuilderOptions& o)
    : calib_(calib), opt_(o), imu_(calib.imus.size()), mag_(calib.imus.size()) {
  for (const ImuCalibration& c : calib_.imus) bias_.push_back(c.intrinsics.b_g);
}

void WindowBuilder::addImu(const ImuSample& s) {
  if (s.imu < 0 || s.imu >= static_cast<int>(imu_.size())) return;
  if (!s.gyro_i.allFinite() || !s.accel_i.allFinite()) return;
  const ImuCalibration& c = calib_.imus[s.imu];
  const int64_t t = s.t_ns - c.time_offset_ns;
  if (!imu_[s.imu].empty() && t <= imu_[s.imu].back().t) return;
  imu_[s.imu].push_back({t, s.gyro_i, c.T_c_i.so3() * c.intrinsics.correctAccel(s.accel_i)});
}

void WindowBuilder::addMag(const MagSample& s) {
  if (s.imu < 0 || s.imu >= static_cast<int>(mag_.size()) || !s.mag_i.allFinite()) return;
  const ImuCalibration& c = calib_.imus[s.imu];
  mag_[s.imu].push_back(
      {s.t_ns - c.time_offset_ns, c.T_c_i.so3() * c.intrinsics.correctMag(s.mag_i)});
}

void WindowBuilder::addKeyframe(const KeyframeRecord& k) {
  // The odometry moved its own world (the IR alignment): what is held moves with it
  // (landmarks are in their anchors, so only the poses and the trocar).
  if (!(k.T_align.matrix() == T_align_.matrix())) {
    const SE3d delta = k.T_align * T_align_.inverse(), delta_inv = delta.inverse();
    for (Kf& h : kfs_) h.T_c_w = h.T_c_w * delta_inv, h.p_w_trocar = delta * h.p_w_trocar;
    T_align_ = k.T_align;
  }
  world_settled_ = k.world_settled;
  Kf kf;
  kf.index = k.index;
  kf.t_ns = k.t_ns;
  // A pose taken before the odometry applied the newest correction is moved into its world.
  kf.T_c_w = k.T_c_w * (T_total_ * k.T_total.inverse()).inverse();
  kf.seen = k.observed;
  kf.seen.insert(kf.seen.end(), k.created_seen.begin(), k.created_seen.end());
  for (const KeyframeLandmark& l : k.created) lms_[l.id] = {k.index, l.x_c};
  kf.p_w_trocar = k.p_w_trocar;
  kf.trocar_known = k.trocar_known;
  kfs_.push_back(std::move(kf));
  ++added_;
  prune();
}

// Keyframes beyond the history, their landmarks, and IMU samples older than the oldest kept.
void WindowBuilder::prune() {
  while (static_cast<int>(kfs_.size()) > std::max(opt_.kept_keyframes, opt_.window))
    kfs_.pop_front();
  const int oldest = kfs_.front().index;
  for (auto it = lms_.begin(); it != lms_.end();)
    it = it->second.anchor < oldest ? lms_.erase(it) : std::next(it);
  const int64_t t0 = kfs_.front().t_ns - opt_.imu_mean_ns - kMagMeanNs;
  for (auto& q : imu_)
    while (q.size() > 1 && q[1].t < t0) q.pop_front();
  for (auto& q : mag_)
    while (!q.empty() && q.front().t < t0) q.pop_front();
}

bool WindowBuilder::due() const {
  return world_settled_ && added_ >= opt_.window && added_ - last_window_at_ >= opt_.trigger;
}

const WindowBuilder::Kf* WindowBuilder::find(int index) const {
  for (const Kf& k : kfs_)
    if (k.index == index) return &k;
  return nullptr;
}

bool WindowBuilder::pose(int index, SE3d* T_c_w) const {
  const Kf* k = find(index);
  if (k) *T_c_w = k->T_c_w;
  return k != nullptr;
}

// The window's keyframes (from `first` in kfs_) preceded by the older ones that anchor
// landmarks they see, oldest first.
std::vector<const WindowBuilder::Kf*> WindowBuilder::keyframesOf(size_t first) const {
  std::set<int> anchors;
  for (size_t i = first; i < kfs_.size(); ++i)
    for (const KeyframeObservation& o : kfs_[i].seen) {
      const auto it = lms_.find(o.landmark);
      if (it != lms_.end() && it->second.anchor < kfs_[first].index)
        anchors.insert(it->second.anchor);
    }
  std::vector<const Kf*> out;
  for (int a : anchors)
    if (const Kf* k = find(a)) out.push_back(k);
  for (size_t i = first; i < kfs_.size(); ++i) out.push_back(&kfs_[i]);
  return out;
}

void WindowBuilder::addLandmarksAndObservations(const std::vector<const Kf*>& kfs,
                                                Window* w) const {
  std::map<int, int> pos;  // keyframe index -> position in the window
  for (size_t p = 0; p < kfs.size(); ++p) pos[kfs[p]->index] = static_cast<int>(p);
  std::unordered_map<uint32_t, int> lm_of;
  built_lm_id_.clear();
  // The window's keyframes bring the landmarks; fixed keyframes (their anchors) only add what
  // they saw of those.
  for (size_t p = 0; p < kfs.size(); ++p) {
    if (w->keyframes[p].fixed) continue;
    for (const KeyframeObservation& o : kfs[p]->seen) {
      const auto it = lms_.find(o.landmark);
      if (it == lms_.end() || !pos.count(it->second.anchor)) continue;
      auto [lm, added] = lm_of.try_emplace(o.landmark, static_cast<int>(w->landmarks.size()));
      if (added) {
        w->landmarks.push_back({pos[it->second.anchor], it->second.x_c});
        built_lm_id_.push_back(o.landmark);
      }
      for (int eye = 0; eye < 2; ++eye)
        if (o.seen[eye])
          w->observations.push_back(
              {static_cast<int>(p), lm->second, eye, o.u[eye].cast<double>()});
    }
  }
  for (size_t p = 0; p < kfs.size() && w->keyframes[p].fixed; ++p)
    for (const KeyframeObservation& o : kfs[p]->seen) {
      const auto lm = lm_of.find(o.landmark);
      if (lm == lm_of.end()) continue;
      for (int eye = 0; eye < 2; ++eye)
        if (o.seen[eye])
          w->observations.push_back(
              {static_cast<int>(p), lm->second, eye, o.u[eye].cast<double>()});
    }
}

Window WindowBuilder::build() const {
  Window w;
  w.g_w = calib_.g_w;
  w.m_w = calib_.m_w;
  built_kf_index_.clear();
  if (static_cast<int>(kfs_.size()) < opt_.window) return w;
  // The trocar the odometry pivots about now (V4: its online estimate).
  w.p_w_trocar = kfs_.back().p_w_trocar;
  w.has_trocar = kfs_.back().trocar_known;
  const size_t first = kfs_.size() - static_cast<size_t>(opt_.window);
  const std::vector<const Kf*> kfs = keyframesOf(first);
  for (const Kf* k : kfs) {
    WindowKeyframe wk;
    wk.t_ns = k->t_ns;
    wk.T_c_w = k->T_c_w;
    wk.fixed = k->index < kfs_[first].index;
    if (!wk.fixed) wk.imu = means(k->t_ns);
    w.keyframes.push_back(std::move(wk));
    built_kf_index_.push_back(k->index);
  }
  addLandmarksAndObservations(kfs, &w);
  for (size_t p = 0; p + 1 < kfs.size(); ++p) {
    if (w.keyframes[p].fixed) continue;
    for (int b = 0; b < static_cast<int>(imu_.size()); ++b) {
      WindowGyro g{static_cast<int>(p), b, {}};
      if (preintegrate(b, kfs[p]->t_ns, kfs[p + 1]->t_ns, &g.preintegration)) w.gyro.push_back(g);
    }
  }
  w.bias_prior = bias_;
  w.bias_prior_sigma.assign(bias_.size(), opt_.bias_prior_sigma);
  return w;
}

// The rate linear between samples over [t1, t2] (core/odometry/rate_pieces.h), as the odometry.
bool WindowBuilder::preintegrate(int board, int64_t t1, int64_t t2, GyroPreintegration* out) const {
  const ImuCalibration& c = calib_.imus[board];
  GyroPreintegration p(c.T_c_i.so3(), bias_[board], c.noise.gyro_noise_density);
  if (!forEachRatePiece(
          imu_[board], t1, t2, kMaxGyroGapNs, kMaxGyroGapNs, [](const Imu& s) { return s.w_i; },
          [&](const Eigen::Vector3d& w, double dt) { p.add(w, dt); }))
    return false;
  *out = p;
  return true;
}

// Each board's mean specific force (as measured gravity, -f) and field around t.
std::vector<WindowImuMean> WindowBuilder::means(int64_t t) const {
  std::vector<WindowImuMean> out;
  for (int b = 0; b < static_cast<int>(imu_.size()); ++b) {
    WindowImuMean m;
    m.board = b;
    Eigen::Vector3d f = Eigen::Vector3d::Zero(), field = Eigen::Vector3d::Zero();
    int nf = 0, nm = 0;
    // Centred on t: a window that ends at t lags half its length (at 4 °/s and 200 ms, 0.4°).
    for (const Imu& s : imu_[b])
      if (std::abs(s.t - t) <= opt_.imu_mean_ns / 2) f += s.f_c, ++nf;
    for (const Mag& s : mag_[b])
      if (std::abs(s.t - t) <= kMagMeanNs / 2) field += s.m_c, ++nm;
    m.has_gravity = nf > 0;
    if (nf > 0) m.g_c = -f / nf;
    m.has_field = nm >= kMinMagSamples;
    if (m.has_field) m.m_c = field / nm;
    if (m.has_gravity || m.has_field) out.push_back(m);
  }
  return out;
}

bool WindowBuilder::apply(const Window& w, const WindowResult& r) {
  last_window_at_ = added_;
  if (!r.ok || r.T_c_w.size() != w.keyframes.size() || w.keyframes.empty()) return false;
  // The newest keyframe's move is the world map the odometry follows: p_new = D p_old.
  const SE3d D = r.T_c_w.back().inverse() * w.keyframes.back().T_c_w;
  T_total_ = D * T_total_;
  ++applied_;
  for (size_t p = 0; p < w.keyframes.size(); ++p) {
    if (w.keyframes[p].fixed) continue;
    for (Kf& k : kfs_)
      if (k.index == built_kf_index_[p]) k.T_c_w = r.T_c_w[p];
  }
  for (size_t i = 0; i < built_lm_id_.size() && i < r.x_c.size(); ++i) {
    const auto it = lms_.find(built_lm_id_[i]);
    if (it != lms_.end()) it->second.x_c = r.x_c[i];
  }
  // The bias of the last gyro interval, for the next window's preintegration and prior.
  if (w.keyframes.size() >= 2 && !r.bias.empty())
    for (size_t b = 0; b < bias_.size() && b < r.bias[w.keyframes.size() - 2].size(); ++b)
      bias_[b] = r.bias[w.keyframes.size() - 2][b];
  return true;
}

void WindowBuilder::correction(MapCorrection* out) const {
  out->window = applied_;
  out->keyframe = kfs_.empty() ? 0 : kfs_.back().index;
  out->T_total = T_total_;
  out->landmarks.clear();
  for (uint32_t id : built_lm_id_) {
    const auto it = lms_.find(id);
    const Kf* a = it == lms_.end() ? nullptr : find(it->second.anchor);
    if (a) out->landmarks.push_back({id, a->T_c_w.inverse() * it->second.x_c});
  }
  std::sort(out->landmarks.begin(), out->landmarks.end(),
            [](const CorrectedLandmark& a, const CorrectedLandmark& b) { return a.id < b.id; });
  out->gyro_bias = bias_;
}

}  // namespace trocar
