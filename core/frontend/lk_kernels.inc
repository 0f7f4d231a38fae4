// The LK kernel (see lk_kernels.h), included inside an anonymous namespace by each ISA's
// translation unit: every function here has internal linkage. Only builtins, no library calls.
//
// Inverse compositional: per level the normalised template T and its gradients g are fixed;
// each iteration samples the current patch I at x + h, normalises it, and h -= H^-1 g (I - T).

// Bilinear samples of the n x n patch whose top-left sample is at (x, y). One sub-pixel offset
// for the whole patch, so the four weights are constant. False if it leaves the padded level.
template <int n>
inline bool sample(const LevelView& L, float x, float y, float* __restrict out) {
  const float fx = __builtin_floorf(x), fy = __builtin_floorf(y);
  const int ix = static_cast<int>(fx), iy = static_cast<int>(fy);
  if (ix < -L.pad || iy < -L.pad || ix + n + 1 > L.w + L.pad || iy + n + 1 > L.h + L.pad)
    return false;
  const float ax = x - fx, ay = y - fy;
  const float w00 = (1 - ax) * (1 - ay), w01 = ax * (1 - ay), w10 = (1 - ax) * ay, w11 = ax * ay;
  for (int r = 0; r < n; ++r) {
    const uint8_t* a = L.origin + static_cast<ptrdiff_t>(iy + r) * L.stride + ix;
    const uint8_t* b = a + L.stride;
    float* __restrict o = out + r * n;
    for (int c = 0; c < n; ++c) o[c] = w00 * a[c] + w01 * a[c + 1] + w10 * b[c] + w11 * b[c + 1];
  }
  return true;
}

// Mean and standard deviation of n values.
template <int n>
inline void moments(const float* __restrict v, float* mean, float* sd) {
  float s = 0;
  for (int i = 0; i < n; ++i) s += v[i];
  const float m = s / static_cast<float>(n);
  float q = 0;
  for (int i = 0; i < n; ++i) q += (v[i] - m) * (v[i] - m);
  *mean = m;
  *sd = __builtin_sqrtf(q / static_cast<float>(n));
}

template <int W>
bool trackPoint(const LevelView* from, const LevelView* to, int top, float x0, float y0,
                float* flow_x, float* flow_y, const TrackParams& p) {
  constexpr int n = W * W, S = W + 2;
  constexpr float r = static_cast<float>(W / 2);
  alignas(32) float T2[S * S], T[n], Gx[n], Gy[n], I[n];
  float hx = *flow_x / static_cast<float>(1 << top), hy = *flow_y / static_cast<float>(1 << top);
  for (int l = top; l >= 0; --l) {
    const float s = 1.0f / static_cast<float>(1 << l);
    const float xl = (x0 + 0.5f) * s - 0.5f, yl = (y0 + 0.5f) * s - 0.5f;
    if (!sample<S>(from[l], xl - r - 1, yl - r - 1, T2)) return false;
    for (int y = 0; y < W; ++y) {
      const float* c = T2 + (y + 1) * S + 1;
      for (int x = 0; x < W; ++x) {
        T[y * W + x] = c[x];
        Gx[y * W + x] = 0.5f * (c[x + 1] - c[x - 1]);
        Gy[y * W + x] = 0.5f * (c[x + S] - c[x - S]);
      }
    }
    float mt, sdt;
    moments<n>(T, &mt, &sdt);
    const bool finest = l == 0;
    if (sdt < (finest ? p.min_contrast : 1e-3f)) {
      if (finest) return false;
      hx *= 2.0f, hy *= 2.0f;  // a flat coarse patch says nothing: keep the guess
      continue;
    }
    const float inv = 1.0f / sdt;
    float hxx = 0, hxy = 0, hyy = 0;
    for (int i = 0; i < n; ++i) {
      T[i] = (T[i] - mt) * inv;
      Gx[i] *= inv;
      Gy[i] *= inv;
      hxx += Gx[i] * Gx[i];
      hxy += Gx[i] * Gy[i];
      hyy += Gy[i] * Gy[i];
    }
    const float tr = 0.5f * (hxx + hyy), disc = tr * tr - (hxx * hyy - hxy * hxy);
    const float lmin = tr - __builtin_sqrtf(disc > 0 ? disc : 0.0f);
    if (lmin / static_cast<float>(n) < (finest ? p.min_eig : 1e-6f)) {
      if (finest) return false;
      hx *= 2.0f, hy *= 2.0f;
      continue;
    }
    const float det = hxx * hyy - hxy * hxy;
    const float eps = finest ? p.epsilon : p.coarse_epsilon;
    float ncc = 0;
    for (int it = 0; it < p.iterations; ++it) {
      if (!sample<W>(to[l], xl + hx - r, yl + hy - r, I)) return false;
      float mi, sdi;
      moments<n>(I, &mi, &sdi);
      if (sdi < 1e-3f) return false;
      const float invi = 1.0f / sdi;
      float bx = 0, by = 0, ee = 0;
      for (int i = 0; i < n; ++i) {
        const float e = (I[i] - mi) * invi - T[i];
        bx += Gx[i] * e;
        by += Gy[i] * e;
        ee += e * e;
      }
      ncc = 1.0f - 0.5f * ee / static_cast<float>(n);  // |a - b|^2 = 2 n (1 - ncc), unit patches
      const float dx = (hyy * bx - hxy * by) / det, dy = (hxx * by - hxy * bx) / det;
      hx -= dx;
      hy -= dy;
      if (dx * dx + dy * dy < eps * eps) break;
    }
    if (finest && ncc < p.min_ncc) return false;  // converged, but to a different patch
    if (l > 0) hx *= 2.0f, hy *= 2.0f;
  }
  *flow_x = hx;
  *flow_y = hy;
  return true;
}

// The window is a compile-time constant in the inner loops (they unroll and vectorise).
template <int... k>
constexpr TrackTable makeTable(Seq<k...>) {
  return {{&trackPoint<2 * k + 5>...}};
}
