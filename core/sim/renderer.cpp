#include "core/sim/renderer.h"

#include <algorithm>
#include <cmath>
#include <limits>
#include <thread>

#include "core/rt/helper.h"

// The two loops over every pixel in an AVX2 version too, picked at load time by CPUID (GCC's
// function multiversioning): their 8-wide vector math then takes one instruction instead of
// two SSE ones. No FMA (the TU's ISO mode contracts nothing) and no reassociation, so both
// versions give the same pixels. Only the functions: -mavx2 on the whole file would change
// Eigen's alignment and so the layout of the types shared with other files.
#if defined(__x86_64__) && defined(__GNUC__) && !defined(__clang__)
#define TROCAR_RENDER_CLONES __attribute__((target_clones("avx2", "default")))
#else
#define TROCAR_RENDER_CLONES
#endif

namespace trocar {

namespace {

constexpr int kTile = 16;
constexpr float kRefDistance = 0.08f;  // m: distance at which tissue is exposed at `brightness`

/// Bilinear sample of a tileable n×n texture (n a power of two) at texel coords (x, y).
inline float sampleWrap(const uint8_t* t, int n, float x, float y) {
  const float fx = std::floor(x), fy = std::floor(y);
  const int ix = static_cast<int>(fx) & (n - 1), iy = static_cast<int>(fy) & (n - 1);
  const int jx = (ix + 1) & (n - 1), jy = (iy + 1) & (n - 1);
  const float wx = x - fx, wy = y - fy;
  const float top = t[iy * n + ix] + wx * (t[iy * n + jx] - t[iy * n + ix]);
  const float bot = t[jy * n + ix] + wx * (t[jy * n + jx] - t[jy * n + ix]);
  return (top + wy * (bot - top)) * (1.0f / 255.0f);
}

inline uint32_t hash32(uint32_t x) {
  x ^= x >> 16;
  x *= 0x7feb352dU;
  x ^= x >> 15;
  x *= 0x846ca68bU;
  x ^= x >> 16;
  return x;
}

/// One object per frame, in world coordinates (float), with its bounding cone from the eye.
struct FrameObject {
  int kind;  // 0 sphere, 1 instrument, 2 calibration board
  const CubeTexture* tex;
  float cx, cy, cz, r;         // sphere centre/radius, or instrument entry/radius
  float ax, ay, az, len;       // instrument axis and length
  float ocx, ocy, ocz, cterm;  // sphere: o - c and |o-c|² - r²
  float dir_x, dir_y, dir_z;   // bounding-sphere direction in camera frame
  float cos_a, sin_a;
  bool always;
  // Board: its origin relative to the eye is (cx, cy, cz), its normal (ax, ay, az); the
  // in-plane axes, its checkered extent, a square's size and the margin around.
  float ux, uy, uz, vx, vy, vz, w, h, square, margin;
};

/// The calibration board as a frame object, seen from the eye at o_w (its bounding cone not
/// yet set).
FrameObject boardObject(const SE3d& T_w_b, const BoardOptions& bo, const Eigen::Vector3d& o_w) {
  FrameObject f{};
  f.kind = 2;
  const Eigen::Matrix3d R = T_w_b.so3().matrix();
  const Eigen::Vector3d o = T_w_b.translation() - o_w;
  f.cx = static_cast<float>(o.x()), f.cy = static_cast<float>(o.y()),
  f.cz = static_cast<float>(o.z());
  f.ux = static_cast<float>(R(0, 0)), f.uy = static_cast<float>(R(1, 0)),
  f.uz = static_cast<float>(R(2, 0));
  f.vx = static_cast<float>(R(0, 1)), f.vy = static_cast<float>(R(1, 1)),
  f.vz = static_cast<float>(R(2, 1));
  f.ax = static_cast<float>(R(0, 2)), f.ay = static_cast<float>(R(1, 2)),
  f.az = static_cast<float>(R(2, 2));
  f.square = static_cast<float>(bo.square_m);
  f.w = static_cast<float>(bo.squares[0] * bo.square_m);
  f.h = static_cast<float>(bo.squares[1] * bo.square_m);
  f.margin = static_cast<float>(bo.margin_m);
  return f;
}

/// ∫₀ᵘ of the square wave +1 on [0, s), −1 on [s, 2s): a triangle wave.
inline float squareWaveIntegral(float u, float s) {
  const float p = u - 2 * s * std::floor(u / (2 * s));
  return p < s ? p : 2 * s - p;
}

/// The chessboard's albedo at (u, v) on it, box-filtered over a footprint of `w` (exact for a
/// separable pattern under a separable filter): black 0.03, white 0.5, the margin white (paper
/// at the scope's light, bright but below saturation at 5 cm).
inline float boardAlbedo(const FrameObject& f, float u, float v, float w) {
  if (u < 0 || v < 0 || u > f.w || v > f.h) return 0.5f;
  const float hw = std::max(w, 1e-6f) * 0.5f;
  // At the checkers' outer edge the margin is white, not the next square of the wave: there
  // (the outer edge only, no inner corner) the pattern is sampled, not filtered.
  if (u < hw || v < hw || u > f.w - hw || v > f.h - hw) {
    const bool odd = (static_cast<int>(u / f.square) + static_cast<int>(v / f.square)) & 1;
    return odd ? 0.5f : 0.03f;
  }
  const float gu =
      (squareWaveIntegral(u + hw, f.square) - squareWaveIntegral(u - hw, f.square)) / (2 * hw);
  const float gv =
      (squareWaveIntegral(v + hw, f.square) - squareWaveIntegral(v - hw, f.square)) / (2 * hw);
  // The first square (u, v < square) is black: g = +1 there, so black where gu·gv > 0.
  const float white = 0.5f - 0.5f * gu * gv;
  return 0.03f + 0.47f * white;
}

}  // namespace

// The right eye of one render(), handed to the helper thread (Helper::Job).
struct StereoRenderer::RightEye {
  Helper helper;
  std::thread thread;
  StereoRenderer* renderer = nullptr;
  const SceneState* state = nullptr;
  const std::vector<SE3d>* poses = nullptr;
  float exposure = 0;
  uint64_t seed = 0;
  ImageU8* out = nullptr;
  static void run(void* job) {
    auto* j = static_cast<RightEye*>(job);
    j->renderer->renderOneEye(1, *j->state, *j->poses, j->exposure, j->seed, *j->out);
  }
};

StereoRenderer::StereoRenderer(const AbdomenScene& scene, const StereoRig& rig,
                               const RenderOptions& options, bool helper_thread)
    : scene_(scene), opt_(options) {
  // 2^21 Gaussian deviates (σ = noise_sigma grey levels), drawn once from a fixed seed.
  noise_.resize(size_t{1} << 21);
  uint32_t h = 0x1234567u;
  for (float& n : noise_) {
    // Irwin–Hall sum of 4 uniform bytes: mean 510, σ = 255·sqrt(4/12) ≈ 147.2.
    h = hash32(h + 0x9E3779B9u);
    const float u =
        static_cast<float>((h & 0xFF) + ((h >> 8) & 0xFF) + ((h >> 16) & 0xFF) + (h >> 24));
    n = (u - 510.0f) * static_cast<float>(options.noise_sigma / 147.22);
  }
  setupEye(eyes_[0], rig.cam0, SE3d());
  setupEye(eyes_[1], rig.cam1, rig.T_c0_c1);
  if (helper_thread && std::thread::hardware_concurrency() > 1) {
    right_ = std::make_unique<RightEye>();
    right_->renderer = this;
    right_->thread = std::thread([h = &right_->helper] { h->serve(); });
  }
}

StereoRenderer::~StereoRenderer() {
  if (!right_) return;
  right_->helper.stop();
  right_->thread.join();
}

void StereoRenderer::setupEye(Eye& eye, const PinholeRadtan& cam, const SE3d& T_c0_c) {
  eye.width = cam.width;
  eye.height = cam.height;
  eye.T_c0_c = T_c0_c;
  eye.pixel_angle = static_cast<float>(1.0 / cam.fx);
  const size_t n = static_cast<size_t>(cam.width) * cam.height;
  eye.rx.resize(n), eye.ry.resize(n), eye.rz.resize(n), eye.gain.resize(n);
  const double corner = std::hypot(cam.width * 0.5, cam.height * 0.5);
  for (int y = 0; y < cam.height; ++y) {
    for (int x = 0; x < cam.width; ++x) {
      Eigen::Vector3d b;
      if (!cam.unproject(Eigen::Vector2d(x, y), &b)) b = Eigen::Vector3d(0, 0, 1);
      const size_t i = static_cast<size_t>(y) * cam.width + x;
      eye.rx[i] = static_cast<float>(b.x());
      eye.ry[i] = static_cast<float>(b.y());
      eye.rz[i] = static_cast<float>(b.z());
      // Vignetting: smooth radial loss reaching `vignetting` at the corners.
      const double rr = std::hypot(x - cam.cx, y - cam.cy) / corner;
      const double vig = 1.0 - opt_.vignetting * rr * rr * (1.5 - 0.5 * rr * rr) / 1.0;
      eye.gain[i] = static_cast<float>(255.0 * opt_.brightness * vig * kRefDistance * kRefDistance);
    }
  }
  for (int y0 = 0; y0 < cam.height; y0 += kTile) {
    for (int x0 = 0; x0 < cam.width; x0 += kTile) {
      Tile t{x0, y0, std::min(x0 + kTile, cam.width), std::min(y0 + kTile, cam.height), 0, 0, 0,
             1,  0};
      Eigen::Vector3d c = Eigen::Vector3d::Zero();
      for (int y = t.y0; y < t.y1; ++y)
        for (int x = t.x0; x < t.x1; ++x) {
          const size_t i = static_cast<size_t>(y) * cam.width + x;
          c += Eigen::Vector3d(eye.rx[i], eye.ry[i], eye.rz[i]);
        }
      c.normalize();
      double min_cos = 1.0;
      for (int y = t.y0; y < t.y1; ++y)
        for (int x = t.x0; x < t.x1; ++x) {
          const size_t i = static_cast<size_t>(y) * cam.width + x;
          min_cos = std::min(min_cos, c.dot(Eigen::Vector3d(eye.rx[i], eye.ry[i], eye.rz[i])));
        }
      const double beta = std::acos(std::clamp(min_cos, -1.0, 1.0)) + 1e-3;
      t.cx = static_cast<float>(c.x()), t.cy = static_cast<float>(c.y()),
      t.cz = static_cast<float>(c.z());
      t.cos_b = static_cast<float>(std::cos(beta)), t.sin_b = static_cast<float>(std::sin(beta));
      eye.tiles.push_back(t);
    }
  }
}

void StereoRenderer::render(const SceneState& state, const std::vector<SE3d>& T_w_c0,
                            uint64_t noise_seed, ImageU8& left, ImageU8& right) {
  ImageU8* out[2] = {&left, &right};
  // Auto-exposure, shared by both eyes as on a real stereo head: expose for the nearest of
  // five rays around the centre (what saturates first), like a scope's highlight metering.
  const SE3d& T = T_w_c0[T_w_c0.size() / 2];
  double d = 1.0;
  for (const Eigen::Vector3d& ray : {Eigen::Vector3d(0, 0, 1), Eigen::Vector3d(0.3, 0.2, 1),
                                     Eigen::Vector3d(-0.3, 0.2, 1), Eigen::Vector3d(0.3, -0.2, 1),
                                     Eigen::Vector3d(-0.3, -0.2, 1)}) {
    d = std::min(d, rayDistance(state, T, ray));
  }
  const float exposure =
      0.6f * static_cast<float>(std::clamp(d * d / (kRefDistance * kRefDistance), 0.1, 10.0));
  if (!right_) {
    for (int e = 0; e < 2; ++e) renderOneEye(e, state, T_w_c0, exposure, noise_seed, *out[e]);
    return;
  }
  RightEye& r = *right_;
  r.state = &state, r.poses = &T_w_c0, r.exposure = exposure, r.seed = noise_seed, r.out = &right;
  r.helper.post(&RightEye::run, &r);
  renderOneEye(0, state, T_w_c0, exposure, noise_seed, left);
  r.helper.finish(0);  // not taken by the time the left is done: starved, render it here
}

void StereoRenderer::renderOneEye(int e, const SceneState& state, const std::vector<SE3d>& T_w_c0,
                                  float exposure, uint64_t noise_seed, ImageU8& out) {
  const Eye& eye = eyes_[e];
  std::vector<float>& accum = accum_[e];
  accum.resize(static_cast<size_t>(eye.width) * eye.height);
  for (size_t k = 0; k < T_w_c0.size(); ++k)
    renderEye(eye, state, T_w_c0[k] * eye.T_c0_c, k > 0, accum.data());
  finish(eye, state, accum.data(), exposure / static_cast<float>(T_w_c0.size()),
         noise_seed * 2 + static_cast<uint64_t>(e), out);
}

namespace {

/// What a ray sees, before texturing: enough to shade it, and linear enough across a few
/// pixels to be interpolated (texel and detail coordinates, cos θ, 1/d²).
struct RaySample {
  int obj;   // -1 cavity wall, else index into the frame's objects
  int face;  // cube face (surfaces), -1 for instruments
  float fx, fy, du, dv, c, inv_t2, axial;
};

inline void cubeCoords(float x, float y, float z, int n, float detail_scale, RaySample& r) {
  const float ax = std::fabs(x), ay = std::fabs(y), az = std::fabs(z);
  float u, v, m;
  if (ax >= ay && ax >= az) {
    r.face = x > 0 ? 0 : 1, m = ax, u = z, v = y;
  } else if (ay >= az) {
    r.face = y > 0 ? 2 : 3, m = ay, u = x, v = z;
  } else {
    r.face = z > 0 ? 4 : 5, m = az, u = x, v = y;
  }
  const float im = 1.0f / m;
  u *= im, v *= im;
  r.fx = std::clamp((u + 1.0f) * (0.5f * n) - 0.5f, 0.0f, n - 1.001f);
  r.fy = std::clamp((v + 1.0f) * (0.5f * n) - 0.5f, 0.0f, n - 1.001f);
  r.du = u * detail_scale;
  r.dv = v * detail_scale;
}

/// Bilinear texel read; fx, fy already clamped to [0, n - 1) (done where they are computed).
inline float texel(const uint8_t* face_texels, int n, float fx, float fy) {
  const int ix = static_cast<int>(fx), iy = static_cast<int>(fy);
  const float wx = fx - ix, wy = fy - iy;
  const uint8_t* p = face_texels + iy * n + ix;
  const float top = p[0] + wx * (p[1] - p[0]);
  const float bot = p[n] + wx * (p[n + 1] - p[n]);
  return (top + wy * (bot - top)) * (1.0f / 255.0f);
}

// Eight pixels of a uniform block row at once (GCC vector extensions: SSE2 or NEON, whatever
// the target has). The texture reads are gathers done lane by lane; the rest is vector math.
// Same arithmetic as the scalar shade() path, so both agree to float rounding.
typedef float v8f __attribute__((vector_size(32)));
typedef int v8i __attribute__((vector_size(32)));

inline void shadeSpan8(const uint8_t* ft, int n, const uint8_t* detail, int dn, float spec,
                       float fx, float fy, float du, float dv, float cs, float it, float sfx,
                       float sfy, float sdu, float sdv, float scs, float sit, const float* gain,
                       float* out) {
  const v8f lane = {0, 1, 2, 3, 4, 5, 6, 7};
  const v8f vfx = fx + lane * sfx, vfy = fy + lane * sfy;
  const v8f vdu = du + lane * sdu + static_cast<float>(1 << 20);
  const v8f vdv = dv + lane * sdv + static_cast<float>(1 << 20);
  const v8f c = cs + lane * scs, inv_t2 = it + lane * sit;
  const v8i ix = __builtin_convertvector(vfx, v8i), iy = __builtin_convertvector(vfy, v8i);
  const v8f wx = vfx - __builtin_convertvector(ix, v8f),
            wy = vfy - __builtin_convertvector(iy, v8f);
  const v8i jx = __builtin_convertvector(vdu, v8i) & (dn - 1);
  const v8i jy = __builtin_convertvector(vdv, v8i) & (dn - 1);
  // Gathers built from scalars in registers (lane-wise stores into a vector, then a vector
  // load, would stall on store forwarding).
  const uint8_t* p[8];
  const uint8_t* q[8];
  for (int l = 0; l < 8; ++l) p[l] = ft + iy[l] * n + ix[l], q[l] = detail + jy[l] * dn + jx[l];
  const v8i a = {p[0][0], p[1][0], p[2][0], p[3][0], p[4][0], p[5][0], p[6][0], p[7][0]};
  const v8i b = {p[0][1], p[1][1], p[2][1], p[3][1], p[4][1], p[5][1], p[6][1], p[7][1]};
  const v8i cc = {p[0][n], p[1][n], p[2][n], p[3][n], p[4][n], p[5][n], p[6][n], p[7][n]};
  const v8i d = {p[0][n + 1], p[1][n + 1], p[2][n + 1], p[3][n + 1],
                 p[4][n + 1], p[5][n + 1], p[6][n + 1], p[7][n + 1]};
  const v8i f = {q[0][0], q[1][0], q[2][0], q[3][0], q[4][0], q[5][0], q[6][0], q[7][0]};
  const v8f pa = __builtin_convertvector(a, v8f), pb = __builtin_convertvector(b, v8f);
  const v8f pc = __builtin_convertvector(cc, v8f), pd = __builtin_convertvector(d, v8f);
  const v8f fine = __builtin_convertvector(f, v8f) * (1.0f / 255.0f);
  const v8f top = pa + wx * (pb - pa), bot = pc + wx * (pd - pc);
  const v8f albedo = (top + wy * (bot - top)) * (1.0f / 255.0f) * (0.78f + 0.44f * fine);
  const v8f c2 = c * c, c4 = c2 * c2, c8 = c4 * c4, c16 = c8 * c8, c32 = c16 * c16;
  v8f g;
  __builtin_memcpy(&g, gain, sizeof g);
  const v8f v = g * (albedo * c + spec * c32 * (0.4f + fine)) * inv_t2;
  __builtin_memcpy(out, &v, sizeof v);
}

}  // namespace

#define TROCAR_RENDER_INLINE [[gnu::always_inline]] inline

namespace {
// Rays are traced on a grid this many pixels apart; the blocks between are interpolated.
constexpr int kBlockStep = 8;
}  // namespace

// One eye's view of one frame: the camera, the cavity ellipsoid in its unit-sphere space
// (p' = (p - c) / axes), the frame's objects with their bounding cones, and which of them each
// tile's rays may meet. trace() and the shading run per pixel, inlined into renderEye's clones.
struct StereoRenderer::EyeFrame {
  EyeFrame(const StereoRenderer& r, const Eye& eye, const SceneState& state, const SE3d& T_w_c);

  /// Exact trace of the ray of pixel i = (x, y).
  TROCAR_RENDER_INLINE RaySample trace(size_t i, int x, int y) const;
  /// The radiance of one traced ray, before the eye's gain and 1/d².
  TROCAR_RENDER_INLINE float radiance(const RaySample& r) const;
  TROCAR_RENDER_INLINE float shade(const uint8_t* face_texels, int n, float fx, float fy, float du,
                                   float dv, float c) const;
  TROCAR_RENDER_INLINE float shadeInstrument(const RaySample& r) const;
  TROCAR_RENDER_INLINE float shadeBoard(const RaySample& r) const;
  TROCAR_RENDER_INLINE const uint8_t* faceOf(int obj, int face, int* n) const;
  /// A block whose four corner rays (a b / c d) see one face of one surface: the ray samples
  /// interpolated, so a pixel costs two texture reads.
  TROCAR_RENDER_INLINE void shadeBlock(const RaySample& a, const RaySample& b, const RaySample& c,
                                       const RaySample& d, int x0, int x1, int x_end, int y0,
                                       int y1, int y_end, bool add, float* accum) const;

  const Eye& eye;
  Eigen::Matrix3f R;
  float iax, iay, iaz, opx, opy, opz, cc;
  const CubeTexture& wall;
  float wall_detail;
  std::vector<FrameObject> objs;
  std::vector<float> obj_detail;
  int tiles_x;
  std::vector<uint8_t> cand_n, cand;  ///< per tile: how many candidates, and up to 32 of them
  float spec;
  const uint8_t* detail;
  int dn, dmask;

 private:
  void addObjects(const StereoRenderer& r, const SceneState& state, const SE3d& T_w_c);
  void cullTiles();
};

namespace {
// Detail texels of ~0.12 mm on every surface: repetitions of the detail tile per unit face
// coordinate = (face arc length) / (detail size · 0.12 mm).
constexpr float kDetailTexel = 0.00012f;
// Detail coordinates are biased positive so truncation floors them.
constexpr float kDetailBias = 1 << 20;
}  // namespace

StereoRenderer::EyeFrame::EyeFrame(const StereoRenderer& r, const Eye& e, const SceneState& state,
                                   const SE3d& T_w_c)
    : eye(e), wall(r.scene_.textures()[0]) {
  R = T_w_c.so3().matrix().cast<float>();
  const Eigen::Vector3d o_w = T_w_c.translation();
  const Eigen::Vector3d inv_ax = state.cavity_axes.cwiseInverse();
  const Eigen::Vector3d op = (o_w - state.cavity_c_w).cwiseProduct(inv_ax);
  iax = static_cast<float>(inv_ax.x()), iay = static_cast<float>(inv_ax.y()),
  iaz = static_cast<float>(inv_ax.z());
  opx = static_cast<float>(op.x()), opy = static_cast<float>(op.y()),
  opz = static_cast<float>(op.z());
  cc = static_cast<float>(op.squaredNorm() - 1.0);
  dn = r.scene_.detailSize();
  wall_detail = static_cast<float>(state.cavity_axes.mean()) * 0.785f / kDetailTexel;
  addObjects(r, state, T_w_c);
  cullTiles();
  spec = static_cast<float>(r.opt_.specular);
  detail = r.scene_.detail().data();
  dmask = dn - 1;
}

// Organs, instruments and the board as the rays see them, each with its bounding cone.
void StereoRenderer::EyeFrame::addObjects(const StereoRenderer& r, const SceneState& state,
                                          const SE3d& T_w_c) {
  const Eigen::Vector3d o_w = T_w_c.translation();
  objs.reserve(state.organs.size() + state.instruments.size());
  auto cone = [&](FrameObject& f, const Eigen::Vector3d& centre, double radius) {
    const Eigen::Vector3d d_c = T_w_c.so3().inverse() * (centre - o_w);
    const double dist = d_c.norm();
    f.always = dist <= radius * 1.001;
    const Eigen::Vector3d u = d_c / std::max(dist, 1e-9);
    f.dir_x = static_cast<float>(u.x()), f.dir_y = static_cast<float>(u.y()),
    f.dir_z = static_cast<float>(u.z());
    const double a = f.always ? M_PI : std::asin(radius / dist);
    f.cos_a = static_cast<float>(std::cos(a)), f.sin_a = static_cast<float>(std::sin(a));
  };
  for (const Sphere& s : state.organs) {
    FrameObject f{};
    f.kind = 0;
    f.tex = &r.scene_.textures()[s.texture];
    f.cx = static_cast<float>(s.c_w.x()), f.cy = static_cast<float>(s.c_w.y()),
    f.cz = static_cast<float>(s.c_w.z());
    f.r = static_cast<float>(s.r);
    const Eigen::Vector3d oc = o_w - s.c_w;
    f.ocx = static_cast<float>(oc.x()), f.ocy = static_cast<float>(oc.y()),
    f.ocz = static_cast<float>(oc.z());
    f.cterm = static_cast<float>(oc.squaredNorm() - s.r * s.r);
    cone(f, s.c_w, s.r);
    objs.push_back(f);
    obj_detail.push_back(static_cast<float>(s.r) * 0.785f / kDetailTexel);
  }
  for (const Instrument& ins : state.instruments) {
    FrameObject f{};
    f.kind = 1;
    const Eigen::Vector3d w = o_w - ins.entry_w;  // ray origin relative to the port
    f.cx = static_cast<float>(w.x()), f.cy = static_cast<float>(w.y()),
    f.cz = static_cast<float>(w.z());
    f.ax = static_cast<float>(ins.axis_w.x()), f.ay = static_cast<float>(ins.axis_w.y()),
    f.az = static_cast<float>(ins.axis_w.z());
    f.len = static_cast<float>(ins.length);
    f.r = static_cast<float>(ins.r);
    cone(f, ins.entry_w + 0.5 * ins.length * ins.axis_w, 0.5 * ins.length + ins.r);
    objs.push_back(f);
    obj_detail.push_back(0.0f);
  }
  if (state.board) {
    FrameObject f = boardObject(state.T_w_b, r.scene_.board().options(), o_w);
    cone(f, state.T_w_b * Eigen::Vector3d(f.w / 2, f.h / 2, 0),
         std::hypot(f.w / 2 + f.margin, f.h / 2 + f.margin));
    objs.push_back(f);
    obj_detail.push_back(0.0f);
  }
}

// Candidates per tile: the objects whose bounding cone meets the tile's cone.
void StereoRenderer::EyeFrame::cullTiles() {
  tiles_x = (eye.width + kTile - 1) / kTile;
  cand_n.assign(eye.tiles.size(), 0);
  cand.assign(eye.tiles.size() * 32, 0);
  for (size_t ti = 0; ti < eye.tiles.size(); ++ti) {
    const Tile& tile = eye.tiles[ti];
    int nc = 0;
    for (size_t k = 0; k < objs.size() && nc < 32; ++k) {
      const FrameObject& f = objs[k];
      const float cos_t = tile.cx * f.dir_x + tile.cy * f.dir_y + tile.cz * f.dir_z;
      const float cos_ab = f.cos_a * tile.cos_b - f.sin_a * tile.sin_b;
      if (f.always || f.sin_a * tile.cos_b + f.cos_a * tile.sin_b < 0 || cos_t >= cos_ab) {
        cand[ti * 32 + nc++] = static_cast<uint8_t>(k);
      }
    }
    cand_n[ti] = static_cast<uint8_t>(nc);
  }
}

RaySample StereoRenderer::EyeFrame::trace(size_t i, int x, int y) const {
  const size_t ti = static_cast<size_t>(y / kTile) * tiles_x + x / kTile;
  const float cx = eye.rx[i], cy = eye.ry[i], cz = eye.rz[i];
  const float dx = R(0, 0) * cx + R(0, 1) * cy + R(0, 2) * cz;
  const float dy = R(1, 0) * cx + R(1, 1) * cy + R(1, 2) * cz;
  const float dz = R(2, 0) * cx + R(2, 1) * cy + R(2, 2) * cz;
  // Cavity: inside the ellipsoid, the far root of |op + t dp|² = 1.
  const float dpx = dx * iax, dpy = dy * iay, dpz = dz * iaz;
  const float a = dpx * dpx + dpy * dpy + dpz * dpz;
  const float b = opx * dpx + opy * dpy + opz * dpz;
  float t = (-b + std::sqrt(std::max(0.0f, b * b - a * cc))) / a;
  RaySample r{-1, 0, 0, 0, 0, 0, 0, 0, 0};
  for (int k = 0; k < cand_n[ti]; ++k) {
    const int o = cand[ti * 32 + k];
    const FrameObject& f = objs[o];
    if (f.kind == 2) {
      const float dn_ = dx * f.ax + dy * f.ay + dz * f.az;
      if (std::fabs(dn_) < 1e-6f) continue;
      const float th = (f.cx * f.ax + f.cy * f.ay + f.cz * f.az) / dn_;
      if (!(th > 1e-4f && th < t)) continue;
      const float qx = th * dx - f.cx, qy = th * dy - f.cy, qz = th * dz - f.cz;
      const float u = qx * f.ux + qy * f.uy + qz * f.uz, v = qx * f.vx + qy * f.vy + qz * f.vz;
      if (u < -f.margin || v < -f.margin || u > f.w + f.margin || v > f.h + f.margin) continue;
      t = th, r.obj = o, r.axial = u, r.fx = v, r.fy = std::fabs(dn_);
    } else if (f.kind == 0) {
      const float bb = f.ocx * dx + f.ocy * dy + f.ocz * dz;
      const float disc = bb * bb - f.cterm;
      if (disc <= 0) continue;
      const float th = -bb - std::sqrt(disc);
      if (th > 1e-4f && th < t) t = th, r.obj = o;
    } else {
      const float da = dx * f.ax + dy * f.ay + dz * f.az;
      const float wa = f.cx * f.ax + f.cy * f.ay + f.cz * f.az;
      const float px = dx - da * f.ax, py = dy - da * f.ay, pz = dz - da * f.az;
      const float qx = f.cx - wa * f.ax, qy = f.cy - wa * f.ay, qz = f.cz - wa * f.az;
      const float A = px * px + py * py + pz * pz;
      const float B = qx * px + qy * py + qz * pz;
      const float C = qx * qx + qy * qy + qz * qz - f.r * f.r;
      const float disc = B * B - A * C;
      if (disc <= 0 || A < 1e-12f) continue;
      const float th = (-B - std::sqrt(disc)) / A;
      const float s = wa + th * da;
      if (th > 1e-4f && th < t && s >= 0 && s <= f.len) t = th, r.obj = o, r.axial = s;
    }
  }
  float nx, ny, nz;
  if (r.obj < 0) {
    const float qx = opx + t * dpx, qy = opy + t * dpy, qz = opz + t * dpz;
    nx = qx * iax, ny = qy * iay, nz = qz * iaz;
    cubeCoords(qx, qy, qz, wall.n, wall_detail, r);
  } else if (objs[r.obj].kind == 2) {
    const FrameObject& f = objs[r.obj];
    nx = f.ax, ny = f.ay, nz = f.az;
    r.face = -2;
  } else if (objs[r.obj].kind == 0) {
    const FrameObject& f = objs[r.obj];
    nx = f.ocx + t * dx, ny = f.ocy + t * dy, nz = f.ocz + t * dz;
    cubeCoords(nx, ny, nz, f.tex->n, obj_detail[r.obj], r);
  } else {
    const FrameObject& f = objs[r.obj];
    nx = f.cx + t * dx - r.axial * f.ax, ny = f.cy + t * dy - r.axial * f.ay,
    nz = f.cz + t * dz - r.axial * f.az;
    r.face = -1;
  }
  // The ray is a unit vector from the light (at the lens): cos θ = |n·d| / |n|.
  r.c = std::fabs(nx * dx + ny * dy + nz * dz) / std::sqrt(nx * nx + ny * ny + nz * nz);
  r.inv_t2 = 1.0f / (t * t);
  return r;
}

float StereoRenderer::EyeFrame::shade(const uint8_t* face_texels, int n, float fx, float fy,
                                      float du, float dv, float c) const {
  const float c2 = c * c, c4 = c2 * c2, c8 = c4 * c4, c16 = c8 * c8, c32 = c16 * c16;
  // The detail tile is finer than a texel of the cube map: nearest sampling suffices.
  const int ix = static_cast<int>(du + kDetailBias) & dmask,
            iy = static_cast<int>(dv + kDetailBias) & dmask;
  const float fine = detail[iy * dn + ix] * (1.0f / 255.0f);
  const float albedo = texel(face_texels, n, fx, fy) * (0.78f + 0.44f * fine);
  return albedo * c + spec * c32 * (0.4f + fine);
}

const uint8_t* StereoRenderer::EyeFrame::faceOf(int obj, int face, int* n) const {
  const CubeTexture& tex = obj < 0 ? wall : *objs[obj].tex;
  *n = tex.n;
  return tex.texels.data() + static_cast<size_t>(face) * tex.n * tex.n;
}

float StereoRenderer::EyeFrame::shadeInstrument(const RaySample& r) const {
  const float band = std::fmod(r.axial * 150.0f, 1.0f) < 0.12f ? 0.55f : 0.0f;
  const float c2 = r.c * r.c, c4 = c2 * c2, c8 = c4 * c4, c16 = c8 * c8, c32 = c16 * c16;
  return (0.22f + band) * r.c + 2.5f * spec * c32;
}

// A printed board: matte, a faint sheen. Its footprint: a pixel's angle at distance t,
// stretched by the incidence (r.fy = |cos|).
float StereoRenderer::EyeFrame::shadeBoard(const RaySample& r) const {
  const float t = 1.0f / std::sqrt(r.inv_t2);
  const float w = t * eye.pixel_angle / std::max(r.fy, 0.05f);
  const float c2 = r.c * r.c, c4 = c2 * c2, c8 = c4 * c4, c16 = c8 * c8, c32 = c16 * c16;
  return boardAlbedo(objs[r.obj], r.axial, r.fx, w) * r.c + 0.05f * spec * c32;
}

float StereoRenderer::EyeFrame::radiance(const RaySample& r) const {
  if (r.face == -2) return shadeBoard(r);
  if (r.face < 0) return shadeInstrument(r);
  int n;
  const uint8_t* ft = faceOf(r.obj, r.face, &n);
  return shade(ft, n, r.fx, r.fy, r.du, r.dv, r.c);
}

void StereoRenderer::EyeFrame::shadeBlock(const RaySample& a, const RaySample& b,
                                          const RaySample& c, const RaySample& d, int x0, int x1,
                                          int x_end, int y0, int y1, int y_end, bool add,
                                          float* accum) const {
  int tn = 0;
  const uint8_t* ft = a.face >= 0 ? faceOf(a.obj, a.face, &tn) : nullptr;
  const float inv_w = 1.0f / static_cast<float>(x1 - x0),
              inv_h = 1.0f / static_cast<float>(y1 - y0);
  for (int y = y0; y < y_end; ++y) {
    const float wy = (y - y0) * inv_h;
    // Left and right edges of this row, then step along it.
    auto lerp = [wy](float p, float q) { return p + wy * (q - p); };
    float fx = lerp(a.fx, c.fx), fy = lerp(a.fy, c.fy), du = lerp(a.du, c.du),
          dv = lerp(a.dv, c.dv), cs = lerp(a.c, c.c), it = lerp(a.inv_t2, c.inv_t2);
    const float sfx = (lerp(b.fx, d.fx) - fx) * inv_w, sfy = (lerp(b.fy, d.fy) - fy) * inv_w,
                sdu = (lerp(b.du, d.du) - du) * inv_w, sdv = (lerp(b.dv, d.dv) - dv) * inv_w,
                scs = (lerp(b.c, d.c) - cs) * inv_w, sit = (lerp(b.inv_t2, d.inv_t2) - it) * inv_w;
    const size_t row = static_cast<size_t>(y) * eye.width;
    if (a.face < 0) {  // one instrument: interpolate its axial coordinate too
      RaySample r = a;
      r.axial = lerp(a.axial, c.axial);
      const float sax = (lerp(b.axial, d.axial) - r.axial) * inv_w;
      for (int x = x0; x < x_end; ++x) {
        r.c = cs, r.inv_t2 = it;
        const float v = eye.gain[row + x] * shadeInstrument(r) * it;
        accum[row + x] = add ? accum[row + x] + v : v;
        cs += scs, it += sit, r.axial += sax;
      }
      continue;
    }
    if (x_end - x0 == kBlockStep && !add) {
      shadeSpan8(ft, tn, detail, dn, spec, fx, fy, du, dv, cs, it, sfx, sfy, sdu, sdv, scs, sit,
                 &eye.gain[row + x0], &accum[row + x0]);
      continue;
    }
    for (int x = x0; x < x_end; ++x) {
      const float v = eye.gain[row + x] * shade(ft, tn, fx, fy, du, dv, cs) * it;
      accum[row + x] = add ? accum[row + x] + v : v;
      fx += sfx, fy += sfy, du += sdu, dv += sdv, cs += scs, it += sit;
    }
  }
}

// Trace a grid every kBlockStep pixels; shade blocks whose corners see one face of one surface by
// interpolating the ray samples (EyeFrame::shadeBlock), the rest pixel by pixel.
TROCAR_RENDER_CLONES void StereoRenderer::renderEye(const Eye& eye, const SceneState& state,
                                                    const SE3d& T_w_c, bool add,
                                                    float* accum) const {
  const EyeFrame ef(*this, eye, state, T_w_c);
  std::vector<int> gx, gy;
  for (int x = 0; x < eye.width - 1; x += kBlockStep) gx.push_back(x);
  gx.push_back(eye.width - 1);
  for (int y = 0; y < eye.height - 1; y += kBlockStep) gy.push_back(y);
  gy.push_back(eye.height - 1);
  const size_t gw = gx.size();
  std::vector<RaySample> grid(gw * gy.size());
  for (size_t j = 0; j < gy.size(); ++j)
    for (size_t k = 0; k < gw; ++k)
      grid[j * gw + k] = ef.trace(static_cast<size_t>(gy[j]) * eye.width + gx[k], gx[k], gy[j]);

  for (size_t j = 0; j + 1 < gy.size(); ++j) {
    const int y0 = gy[j], y1 = gy[j + 1];
    const int y_end = j + 2 == gy.size() ? y1 + 1 : y1;  // the last block includes its bottom row
    for (size_t k = 0; k + 1 < gw; ++k) {
      const int x0 = gx[k], x1 = gx[k + 1];
      const int x_end = k + 2 == gw ? x1 + 1 : x1;
      const RaySample& a = grid[j * gw + k];
      const RaySample& b = grid[j * gw + k + 1];
      const RaySample& c = grid[(j + 1) * gw + k];
      const RaySample& d = grid[(j + 1) * gw + k + 1];
      // A board's squares are finer than a block: traced pixel by pixel.
      const bool uniform = a.obj == b.obj && a.obj == c.obj && a.obj == d.obj && a.face == b.face &&
                           a.face == c.face && a.face == d.face && a.face != -2;
      if (uniform) {
        ef.shadeBlock(a, b, c, d, x0, x1, x_end, y0, y1, y_end, add, accum);
        continue;
      }
      for (int y = y0; y < y_end; ++y) {
        for (int x = x0; x < x_end; ++x) {
          const size_t i = static_cast<size_t>(y) * eye.width + x;
          const RaySample r = ef.trace(i, x, y);
          const float v = eye.gain[i] * ef.radiance(r) * r.inv_t2;
          accum[i] = add ? accum[i] + v : v;
        }
      }
    }
  }
}

TROCAR_RENDER_CLONES void StereoRenderer::finish(const Eye& eye, const SceneState& state,
                                                 const float* accum, float scale,
                                                 uint64_t noise_seed, ImageU8& out) const {
  out.allocate(eye.width, eye.height);
  const uint32_t seed = hash32(static_cast<uint32_t>(noise_seed) ^
                               hash32(static_cast<uint32_t>(noise_seed >> 32) + 0x9e3779b9U));
  const float smoke = static_cast<float>(state.smoke), fog = static_cast<float>(state.fog);
  const uint8_t* st = scene_.smokeTexture().data();
  const int sn = scene_.smokeSize();
  const float drift = static_cast<float>(state.t_s) * 12.0f;
  const size_t mask = noise_.size() - 1;
  const int w = eye.width;
  const bool hazy = smoke > 0 || fog > 0;
  std::vector<float> haze(hazy ? static_cast<size_t>(w) : 0);
  // Branch-free clamps and restrict pointers, so these loops vectorise (a uint8_t store may
  // alias anything otherwise).
  auto clamp255 = [](float v) { return std::min(std::max(v, 0.0f), 255.0f); };
  // Gamma-2 encoding, as cameras output: compresses the 1/d² range of the scope's light.
  auto tone = [](float linear) { return std::sqrt(255.0f * std::min(linear, 255.0f)); };
  for (int y = 0; y < eye.height; ++y) {
    uint8_t* __restrict dst = out.row(y);
    const float* __restrict src = accum + static_cast<size_t>(y) * w;
    // Sensor noise: a window of the pre-drawn Gaussian table at a random place per row and frame.
    const size_t start = hash32(seed + static_cast<uint32_t>(y) * 0x9E3779B1U) & mask;
    const float* __restrict noise = noise_.data() + std::min(start, noise_.size() - w);
    if (!hazy) {
      for (int x = 0; x < w; ++x) {
        dst[x] = static_cast<uint8_t>(clamp255(tone(src[x] * scale) + noise[x] + 0.5f));
      }
      continue;
    }
    // The haze varies over ~8 px (one smoke texel): sample it every 8 px, interpolate between.
    const float yy = y * 0.12f - 0.5f * drift;
    float* __restrict hs = haze.data();
    float s0 = sampleWrap(st, sn, drift, yy);
    for (int x0 = 0; x0 < w; x0 += 8) {
      const float s1 = sampleWrap(st, sn, (x0 + 8) * 0.12f + drift, yy);
      const float ds = (s1 - s0) * 0.125f;
      for (int l = 0; l < 8 && x0 + l < w; ++l) hs[x0 + l] = s0 + ds * static_cast<float>(l);
      s0 = s1;
    }
    for (int x = 0; x < w; ++x) {
      const float h = hs[x];
      float v = tone(src[x] * scale);
      const float beta = smoke * (0.55f + 0.45f * h);
      v = (1 - beta) * v + beta * (150.0f + 40.0f * h);
      v = (1 - fog) * v + fog * (185.0f + 15.0f * h);
      dst[x] = static_cast<uint8_t>(clamp255(v + noise[x] + 0.5f));
    }
  }
}

double StereoRenderer::rayDistance(const SceneState& state, const SE3d& T_w_c,
                                   const Eigen::Vector3d& ray_c) const {
  const Eigen::Vector3d d = T_w_c.so3() * ray_c.normalized();
  const Eigen::Vector3d o = T_w_c.translation();
  const Eigen::Vector3d ia = state.cavity_axes.cwiseInverse();
  const Eigen::Vector3d op = (o - state.cavity_c_w).cwiseProduct(ia), dp = d.cwiseProduct(ia);
  const double a = dp.squaredNorm(), b = op.dot(dp), c = op.squaredNorm() - 1;
  double t = (-b + std::sqrt(std::max(0.0, b * b - a * c))) / a;
  for (const Sphere& s : state.organs) {
    const Eigen::Vector3d oc = o - s.c_w;
    const double bb = oc.dot(d), disc = bb * bb - (oc.squaredNorm() - s.r * s.r);
    if (disc > 0 && -bb - std::sqrt(disc) > 1e-6) t = std::min(t, -bb - std::sqrt(disc));
  }
  return t;
}

}  // namespace trocar
