#include "core/frontend/lk_tracker.h"

#include "core/frontend/lk_kernels.h"

#include <algorithm>
#include <array>
#include <cmath>
#include <cstring>
#include <stdexcept>
#include <string>
#include <utility>

#if defined(__SSE2__)
#include <emmintrin.h>
#endif

namespace trocar {

namespace {

using lk::kMaxWindow;

// One pyramid level with a replicated border, so that patches near the edge sample unchecked.
struct Level {
  int w = 0, h = 0, pad = 0, stride = 0;
  std::vector<uint8_t> buf;

  void resize(int width, int height, int border) {
    w = width;
    h = height;
    pad = border;
    stride = w + 2 * pad;
    const size_t n = static_cast<size_t>(stride) * static_cast<size_t>(h + 2 * pad);
    if (buf.size() != n) buf.assign(n, 0);  // allocates only when the size changes
  }
  uint8_t* row(int y) { return buf.data() + static_cast<ptrdiff_t>(y + pad) * stride + pad; }
  const uint8_t* row(int y) const {
    return buf.data() + static_cast<ptrdiff_t>(y + pad) * stride + pad;
  }
  void fillBorder() {
    for (int y = 0; y < h; ++y) {
      uint8_t* r = row(y);
      std::memset(r - pad, r[0], static_cast<size_t>(pad));
      std::memset(r + w, r[w - 1], static_cast<size_t>(pad));
    }
    for (int y = 1; y <= pad; ++y) {
      std::memcpy(row(-y) - pad, row(0) - pad, static_cast<size_t>(stride));
      std::memcpy(row(h - 1 + y) - pad, row(h - 1) - pad, static_cast<size_t>(stride));
    }
  }
};

// dst(x, y) = mean of the 2x2 block of src at (2x, 2y), rounded: a level's pixel centre x is
// the previous level's 2x + 0.5. 16 output pixels per SSE2 step (the 1080p halving is the one
// full-resolution pass of LK).
void halve(const uint8_t* src, ptrdiff_t src_stride, int src_w, int src_h, Level* dst, int pad) {
  dst->resize(src_w / 2, src_h / 2, pad);
  for (int y = 0; y < dst->h; ++y) {
    const uint8_t* a = src + 2 * y * src_stride;
    const uint8_t* b = a + src_stride;
    uint8_t* __restrict o = dst->row(y);
    int x = 0;
#if defined(__SSE2__)
    const __m128i lo = _mm_set1_epi16(0x00ff), two = _mm_set1_epi16(2);
    for (; x + 16 <= dst->w; x += 16) {
      const __m128i a0 = _mm_loadu_si128(reinterpret_cast<const __m128i*>(a + 2 * x));
      const __m128i a1 = _mm_loadu_si128(reinterpret_cast<const __m128i*>(a + 2 * x + 16));
      const __m128i b0 = _mm_loadu_si128(reinterpret_cast<const __m128i*>(b + 2 * x));
      const __m128i b1 = _mm_loadu_si128(reinterpret_cast<const __m128i*>(b + 2 * x + 16));
      // Per 16-bit lane: even byte + odd byte of each row, then both rows, + 2, >> 2.
      const auto pairs = [&](__m128i v) {
        return _mm_add_epi16(_mm_and_si128(v, lo), _mm_srli_epi16(v, 8));
      };
      const __m128i s0 = _mm_srli_epi16(_mm_add_epi16(_mm_add_epi16(pairs(a0), pairs(b0)), two), 2);
      const __m128i s1 = _mm_srli_epi16(_mm_add_epi16(_mm_add_epi16(pairs(a1), pairs(b1)), two), 2);
      _mm_storeu_si128(reinterpret_cast<__m128i*>(o + x), _mm_packus_epi16(s0, s1));
    }
#endif
    for (; x < dst->w; ++x) {
      o[x] = static_cast<uint8_t>((a[2 * x] + a[2 * x + 1] + b[2 * x] + b[2 * x + 1] + 2) >> 2);
    }
  }
}

}  // namespace

struct LkTracker::State {
  struct Pyramid {
    std::vector<Level> levels;   // [0] the tracked level
    std::vector<Level> skipped;  // full-resolution side of the tracked level (> 1 halving)
  };
  Pyramid prev, cur, kf;
  bool have_kf = false;
  int count = 0;
  int width = 0, height = 0;  // pushed image size
  int down = 0;               // halvings to the tracked level
};

namespace {

// The ISA this machine runs the kernel with: AVX2+FMA where the CPU has it and the build made
// the kernel (x86-64), the baseline otherwise.
const lk::TrackFn* kernelTable(bool allow_avx2, const char** name) {
#if defined(__x86_64__) || defined(__i386__)
  static const bool avx2 = __builtin_cpu_supports("avx2") && __builtin_cpu_supports("fma");
#else
  static const bool avx2 = false;
#endif
  if (allow_avx2 && avx2 && lk::trackTableAvx2()) {
    if (name) *name = "avx2";
    return lk::trackTableAvx2();
  }
  if (name) *name = "baseline";
  return lk::trackTableBaseline();
}

lk::TrackParams trackParams(const LkOptions& o, double coarse_epsilon) {
  return {o.max_iterations,
          static_cast<float>(o.epsilon),
          static_cast<float>(coarse_epsilon),
          static_cast<float>(o.min_contrast),
          static_cast<float>(o.min_eig),
          static_cast<float>(o.min_ncc)};
}

}  // namespace

LkTracker::LkTracker(const LkOptions& o) : opt_(o), s_(std::make_unique<State>()) {
  if (opt_.window < 5 || opt_.window > kMaxWindow || opt_.window % 2 == 0)
    throw std::invalid_argument("lk.window must be odd and within 5.." +
                                std::to_string(kMaxWindow) + ", got " +
                                std::to_string(opt_.window));
  if (opt_.levels < 0 || opt_.levels > 6)
    throw std::invalid_argument("lk.levels must be within 0..6, got " +
                                std::to_string(opt_.levels));
  if (opt_.max_width < 64) throw std::invalid_argument("lk.max_width must be at least 64");
}
LkTracker::~LkTracker() = default;

int LkTracker::imageCount() const { return s_->count; }
int LkTracker::trackedLevel() const { return s_->down; }

const char* LkTracker::kernel() const {
  const char* name = "";
  kernelTable(opt_.allow_avx2, &name);
  return name;
}

bool LkTracker::refine(const ImageU8& from, const ImageU8& to, const Eigen::Vector2f& u_from,
                       Eigen::Vector2f* u_to, const LkOptions& o) {
  if (o.window < 5 || o.window > kMaxWindow || o.window % 2 == 0 || from.empty() || to.empty())
    return false;
  const lk::TrackFn trackOne = kernelTable(o.allow_avx2, nullptr)[(o.window - 5) / 2];
  const lk::LevelView vf{from.data, from.width, from.height, 0, from.stride};
  const lk::LevelView vt{to.data, to.width, to.height, 0, to.stride};
  const lk::TrackParams p = trackParams(o, o.epsilon);  // one level: it is the tracked one
  float fx = u_to->x() - u_from.x(), fy = u_to->y() - u_from.y();
  if (!trackOne(&vf, &vt, 0, u_from.x(), u_from.y(), &fx, &fy, p)) return false;
  *u_to = u_from + Eigen::Vector2f(fx, fy);
  return true;
}

int LkTracker::trackedLevelFor(int width, int max_width) {
  int down = 0;
  while ((width >> down) > max_width) ++down;
  return down;
}

ImageU8 LkTracker::trackedImage() const {
  ImageU8 im;
  if (s_->count == 0 || s_->cur.levels.empty()) return im;
  Level& L = s_->cur.levels[0];
  im.width = L.w;
  im.height = L.h;
  im.stride = L.stride;
  im.data = L.row(0);
  return im;
}

void LkTracker::reset() {
  s_->count = 0;
  s_->have_kf = false;
}

bool LkTracker::push(const ImageU8& image) {
  if (image.empty()) return false;
  State& s = *s_;
  // The old previous pyramid's buffers become the new current's: no allocation once sizes settle.
  std::swap(s.prev, s.cur);
  const int down = trackedLevelFor(image.width, opt_.max_width);
  const int pad = opt_.window / 2 + 3;
  State::Pyramid& p = s.cur;
  p.levels.resize(static_cast<size_t>(opt_.levels) + 1);
  if (down == 0) {
    Level& L = p.levels[0];
    L.resize(image.width, image.height, pad);
    for (int y = 0; y < image.height; ++y)
      std::memcpy(L.row(y), image.row(y), static_cast<size_t>(image.width));
  } else {
    // Straight from the caller's buffer to the first halving: no full-resolution copy.
    p.skipped.resize(static_cast<size_t>(down - 1));
    const uint8_t* src = image.data;
    ptrdiff_t stride = image.stride;
    int w = image.width, h = image.height;
    for (int k = 0; k < down; ++k) {
      Level& dst = k + 1 == down ? p.levels[0] : p.skipped[static_cast<size_t>(k)];
      halve(src, stride, w, h, &dst, k + 1 == down ? pad : 0);
      src = dst.row(0);
      stride = dst.stride;
      w = dst.w;
      h = dst.h;
    }
  }
  p.levels[0].fillBorder();
  for (size_t l = 1; l < p.levels.size(); ++l) {
    const Level& below = p.levels[l - 1];
    halve(below.row(0), below.stride, below.w, below.h, &p.levels[l], pad);
    p.levels[l].fillBorder();
  }
  const bool same_size = image.width == s.width && image.height == s.height;
  s.width = image.width;
  s.height = image.height;
  s.down = down;
  s.count = (s.count >= 1 && same_size) ? 2 : 1;
  return true;
}

void LkTracker::saveKeyframe() {
  if (s_->count == 0) return;
  s_->kf.levels = s_->cur.levels;  // same sizes after the first: buffers are reused
  s_->have_kf = true;
}

bool LkTracker::hasKeyframe() const { return s_->have_kf; }

ImageU8 LkTracker::keyframeImage() const {
  ImageU8 im;
  if (!s_->have_kf) return im;
  Level& L = s_->kf.levels[0];
  im.width = L.w;
  im.height = L.h;
  im.stride = L.stride;
  im.data = L.row(0);
  return im;
}

void LkTracker::track(const std::vector<Eigen::Vector2f>& pts_prev,
                      std::vector<Eigen::Vector2f>* pts_cur, std::vector<uint8_t>* status) {
  if (pts_cur->size() != pts_prev.size()) *pts_cur = pts_prev;
  status->assign(pts_prev.size(), 0);
  if (s_->count < 2) return;
  trackBetween(false, pts_prev, pts_cur, status);
}

void LkTracker::trackFromKeyframe(const std::vector<Eigen::Vector2f>& pts_kf,
                                  std::vector<Eigen::Vector2f>* pts_cur,
                                  std::vector<uint8_t>* status) {
  if (pts_cur->size() != pts_kf.size()) *pts_cur = pts_kf;
  status->assign(pts_kf.size(), 0);
  if (!s_->have_kf || s_->count < 1 || s_->kf.levels[0].w != s_->cur.levels[0].w ||
      s_->kf.levels[0].h != s_->cur.levels[0].h)
    return;
  trackBetween(true, pts_kf, pts_cur, status);
}

void LkTracker::trackBetween(bool from_keyframe, const std::vector<Eigen::Vector2f>& pts_prev,
                             std::vector<Eigen::Vector2f>* pts_cur, std::vector<uint8_t>* status) {
  const size_t n = pts_prev.size();
  if (n == 0) return;
  const State& s = *s_;
  const State::Pyramid& from = from_keyframe ? s.kf : s.prev;
  const lk::TrackFn trackOne = kernelTable(opt_.allow_avx2, nullptr)[(opt_.window - 5) / 2];
  const int top = static_cast<int>(s.cur.levels.size()) - 1;
  lk::LevelView vf[lk::kMaxLevels], vc[lk::kMaxLevels];
  for (int l = 0; l <= top; ++l) {
    const Level &a = from.levels[static_cast<size_t>(l)], &b = s.cur.levels[static_cast<size_t>(l)];
    vf[l] = {a.row(0), a.w, a.h, a.pad, a.stride};
    vc[l] = {b.row(0), b.w, b.h, b.pad, b.stride};
  }
  const lk::TrackParams p = trackParams(opt_, opt_.coarse_epsilon);
  // Full-resolution u <-> tracked level x: x = (u + 0.5) / 2^down - 0.5.
  const float k = static_cast<float>(1 << s.down), inv_k = 1.0f / k;
  const Eigen::Vector2f half(0.5f, 0.5f);
  const float fb2 = static_cast<float>(opt_.fb_max_px * opt_.fb_max_px) * inv_k * inv_k;
  const float xmax = static_cast<float>(s.width) - 0.5f, ymax = static_cast<float>(s.height) - 0.5f;
  for (size_t i = 0; i < n; ++i) {
    const Eigen::Vector2f x0 = (pts_prev[i] + half) * inv_k - half;
    const Eigen::Vector2f pred = ((*pts_cur)[i] - pts_prev[i]) * inv_k;
    Eigen::Vector2f fwd = pred;
    if (!trackOne(vf, vc, top, x0.x(), x0.y(), &fwd.x(), &fwd.y(), p)) continue;
    // Backward, started at the tracked position minus the *predicted* flow, so that it faces the
    // same prediction error as the forward pass. Started at pts_prev (tracked minus tracked flow)
    // it would begin at the answer, and a forward pass caught in a wrong minimum would pass.
    Eigen::Vector2f bwd = -pred;
    const Eigen::Vector2f x1 = x0 + fwd;
    if (!trackOne(vc, vf, top, x1.x(), x1.y(), &bwd.x(), &bwd.y(), p)) continue;
    const Eigen::Vector2f u = (x0 + fwd + half) * k - half;
    const bool inside = u.x() >= -0.5f && u.y() >= -0.5f && u.x() < xmax && u.y() < ymax;
    if (!inside || (fwd + bwd).squaredNorm() >= fb2) continue;
    (*pts_cur)[i] = u;
    (*status)[i] = 1;
  }
}

namespace lk {
namespace {
template <int... k>
using Seq = std::integer_sequence<int, k...>;
#include "core/frontend/lk_kernels.inc"
constexpr TrackTable kTable = makeTable(std::make_integer_sequence<int, kWindows>());
}  // namespace
const TrackFn* trackTableBaseline() { return kTable.f; }
}  // namespace lk

}  // namespace trocar
