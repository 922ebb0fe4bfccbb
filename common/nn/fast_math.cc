#include "common/nn/fast_math.h"

#include <immintrin.h>

#include <algorithm>
#include <cmath>

namespace cotrain {

namespace {

// Eigen's generic_fast_tanh_float: tanh(x) ~ x P(x^2) / Q(x^2) on [-7.9, 7.9].
constexpr float kClamp = 7.90531110763549805f;
constexpr float kTiny = 0.0004f;  // below it tanh(x) = x to float precision
constexpr float kA1 = 4.89352455891786e-03f, kA3 = 6.37261928875436e-04f,
                kA5 = 1.48572235717979e-05f, kA7 = 5.12229709037114e-08f,
                kA9 = -8.60467152213735e-11f, kA11 = 2.00018790482477e-13f,
                kA13 = -2.76076847742355e-16f;
constexpr float kB0 = 4.89352518554385e-03f, kB2 = 2.26843463243900e-03f,
                kB4 = 1.18534705686654e-04f, kB6 = 1.19825839466702e-06f;

inline float TanhScalar(float x) {
  const float ax = x < 0 ? -x : x;
  if (ax < kTiny) return x;
  const float c = x > kClamp ? kClamp : (x < -kClamp ? -kClamp : x);
  const float x2 = c * c;
  float p = kA13;
  p = p * x2 + kA11;
  p = p * x2 + kA9;
  p = p * x2 + kA7;
  p = p * x2 + kA5;
  p = p * x2 + kA3;
  p = p * x2 + kA1;
  p = p * c;
  float q = kB6;
  q = q * x2 + kB4;
  q = q * x2 + kB2;
  q = q * x2 + kB0;
  return p / q;
}

void TanhGeneric(float* x, int64_t n) {
  for (int64_t i = 0; i < n; ++i) x[i] = TanhScalar(x[i]);
}

void TanhBackwardGeneric(const float* h, const float* dh, float* dz, int64_t n) {
  for (int64_t i = 0; i < n; ++i) dz[i] = dh[i] * (1.0f - h[i] * h[i]);
}

__attribute__((target("avx2,fma"))) void TanhAvx2(float* x, int64_t n) {
  const __m256 clamp_hi = _mm256_set1_ps(kClamp), clamp_lo = _mm256_set1_ps(-kClamp);
  const __m256 tiny = _mm256_set1_ps(kTiny);
  const __m256 sign_mask = _mm256_set1_ps(-0.0f);
  int64_t i = 0;
  for (; i + 8 <= n; i += 8) {
    const __m256 v = _mm256_loadu_ps(x + i);
    const __m256 c = _mm256_max_ps(clamp_lo, _mm256_min_ps(clamp_hi, v));
    const __m256 x2 = _mm256_mul_ps(c, c);
    __m256 p = _mm256_set1_ps(kA13);
    p = _mm256_fmadd_ps(p, x2, _mm256_set1_ps(kA11));
    p = _mm256_fmadd_ps(p, x2, _mm256_set1_ps(kA9));
    p = _mm256_fmadd_ps(p, x2, _mm256_set1_ps(kA7));
    p = _mm256_fmadd_ps(p, x2, _mm256_set1_ps(kA5));
    p = _mm256_fmadd_ps(p, x2, _mm256_set1_ps(kA3));
    p = _mm256_fmadd_ps(p, x2, _mm256_set1_ps(kA1));
    p = _mm256_mul_ps(p, c);
    __m256 q = _mm256_set1_ps(kB6);
    q = _mm256_fmadd_ps(q, x2, _mm256_set1_ps(kB4));
    q = _mm256_fmadd_ps(q, x2, _mm256_set1_ps(kB2));
    q = _mm256_fmadd_ps(q, x2, _mm256_set1_ps(kB0));
    const __m256 t = _mm256_div_ps(p, q);
    const __m256 small = _mm256_cmp_ps(_mm256_andnot_ps(sign_mask, v), tiny, _CMP_LT_OQ);
    _mm256_storeu_ps(x + i, _mm256_blendv_ps(t, v, small));
  }
  for (; i < n; ++i) x[i] = TanhScalar(x[i]);
}

__attribute__((target("avx2,fma"))) void TanhBackwardAvx2(const float* h, const float* dh,
                                                          float* dz, int64_t n) {
  const __m256 one = _mm256_set1_ps(1.0f);
  int64_t i = 0;
  for (; i + 8 <= n; i += 8) {
    const __m256 hv = _mm256_loadu_ps(h + i);
    const __m256 g = _mm256_fnmadd_ps(hv, hv, one);  // 1 - h^2
    _mm256_storeu_ps(dz + i, _mm256_mul_ps(_mm256_loadu_ps(dh + i), g));
  }
  for (; i < n; ++i) dz[i] = dh[i] * (1.0f - h[i] * h[i]);
}

inline void AdamScalar(float* p, float* m, float* v, float g, float b1, float b2, float step,
                       float inv_sqrt_bc2, float eps) {
  const float mi = b1 * *m + (1.0f - b1) * g;
  const float vi = b2 * *v + (1.0f - b2) * g * g;
  *m = mi;
  *v = vi;
  *p -= step * mi / (std::sqrt(vi) * inv_sqrt_bc2 + eps);
}

// sum over i < n of term(i), a double, added into eight lanes: lane i % 8 for the whole eights, a
// tail after the last whole eight into lane 0, then the lanes in order. SquaredNorm's order, so
// every generic loop that reports a squared norm gives its bits.
template <typename Term>
double EightLaneSum(int64_t n, Term&& term) {
  double acc[8] = {};
  int64_t i = 0;
  for (; i + 8 <= n; i += 8) {
    for (int k = 0; k < 8; ++k) acc[k] += term(i + k);
  }
  for (; i < n; ++i) acc[0] += term(i);
  double sq = 0.0;
  for (double a : acc) sq += a;
  return sq;
}

// Adam on the gradient g[i] * grad_scale; with kNorm also that gradient's squared norm, in
// EightLaneSum's order (else 0).
template <bool kNorm>
double AdamGeneric(float* p, float* m, float* v, const float* g, int64_t n, float b1, float b2,
                   float step, float inv_sqrt_bc2, float eps, float grad_scale = 1.0f) {
  return EightLaneSum(n, [&](int64_t i) {
    const float gi = g[i] * grad_scale;
    AdamScalar(p + i, m + i, v + i, gi, b1, b2, step, inv_sqrt_bc2, eps);
    return kNorm ? static_cast<double>(gi) * gi : 0.0;
  });
}

// SquaredNorm, and with kScale the scaling before it in the same pass.
template <bool kScale, typename F>  // F: const float without kScale
double SquaredNormOf(F* g, int64_t n, float scale) {
  return EightLaneSum(n, [&](int64_t i) {
    if constexpr (kScale) g[i] *= scale;
    return static_cast<double>(g[i]) * g[i];
  });
}

// AdamGeneric<kNorm>, eight wide; with kNorm also EightLaneSum's lanes (0-3 and 4-7 in two
// registers), so its bits. (A float's square is exact in double: fused into the add by the compiler
// or not, the sums are the same.)
template <bool kNorm>
__attribute__((target("avx2,fma"))) double AdamAvx2(float* p, float* m, float* v, const float* g,
                                                    int64_t n, float b1, float b2, float step,
                                                    float inv_sqrt_bc2, float eps,
                                                    float grad_scale = 1.0f) {
  const bool scaled = grad_scale != 1.0f;
  const __m256 vscale = _mm256_set1_ps(grad_scale);
  const __m256 vb1 = _mm256_set1_ps(b1), vc1 = _mm256_set1_ps(1.0f - b1);
  const __m256 vb2 = _mm256_set1_ps(b2), vc2 = _mm256_set1_ps(1.0f - b2);
  const __m256 vstep = _mm256_set1_ps(step), vbc = _mm256_set1_ps(inv_sqrt_bc2);
  const __m256 veps = _mm256_set1_ps(eps);
  __m256d acc_lo = _mm256_setzero_pd(), acc_hi = _mm256_setzero_pd();
  int64_t i = 0;
  for (; i + 8 <= n; i += 8) {
    __m256 gi = _mm256_loadu_ps(g + i);
    if (scaled) gi = _mm256_mul_ps(gi, vscale);
    if constexpr (kNorm) {
      const __m256d lo = _mm256_cvtps_pd(_mm256_castps256_ps128(gi));
      const __m256d hi = _mm256_cvtps_pd(_mm256_extractf128_ps(gi, 1));
      acc_lo = _mm256_add_pd(acc_lo, _mm256_mul_pd(lo, lo));
      acc_hi = _mm256_add_pd(acc_hi, _mm256_mul_pd(hi, hi));
    }
    const __m256 mi = _mm256_fmadd_ps(vb1, _mm256_loadu_ps(m + i), _mm256_mul_ps(vc1, gi));
    const __m256 vi =
        _mm256_fmadd_ps(vb2, _mm256_loadu_ps(v + i), _mm256_mul_ps(_mm256_mul_ps(vc2, gi), gi));
    _mm256_storeu_ps(m + i, mi);
    _mm256_storeu_ps(v + i, vi);
    const __m256 den = _mm256_fmadd_ps(_mm256_sqrt_ps(vi), vbc, veps);
    const __m256 upd = _mm256_div_ps(_mm256_mul_ps(vstep, mi), den);
    _mm256_storeu_ps(p + i, _mm256_sub_ps(_mm256_loadu_ps(p + i), upd));
  }
  double acc[8];
  _mm256_storeu_pd(acc, acc_lo);
  _mm256_storeu_pd(acc + 4, acc_hi);
  for (; i < n; ++i) {
    const float gi = scaled ? g[i] * grad_scale : g[i];
    if constexpr (kNorm) acc[0] += static_cast<double>(gi) * gi;
    AdamScalar(p + i, m + i, v + i, gi, b1, b2, step, inv_sqrt_bc2, eps);
  }
  double sq = 0.0;
  for (double a : acc) sq += a;
  return kNorm ? sq : 0.0;
}

void ColumnSumsGeneric(const float* a, int64_t rows, int64_t cols, int64_t ld, float* out) {
  for (int64_t c = 0; c < cols; ++c) out[c] = 0.0f;
  for (int64_t r = 0; r < rows; ++r) {
    const float* row = a + r * ld;
    for (int64_t c = 0; c < cols; ++c) out[c] += row[c];
  }
}

// Up to 8 vectors of 8 columns summed in registers over all rows; the last vector masked to
// `tail` lanes (1..8). Each lane adds its column's rows in order, as the generic loop does.
template <int V>
__attribute__((target("avx2,fma"))) void ColumnSumsBlock(const float* a, int64_t rows, int64_t ld,
                                                         int tail, float* out) {
  const __m256i mask =
      _mm256_cmpgt_epi32(_mm256_set1_epi32(tail), _mm256_setr_epi32(0, 1, 2, 3, 4, 5, 6, 7));
  __m256 acc[V];
#pragma GCC unroll 8
  for (int v = 0; v < V; ++v) acc[v] = _mm256_setzero_ps();
  for (int64_t r = 0; r < rows; ++r) {
    const float* row = a + r * ld;
#pragma GCC unroll 8
    for (int v = 0; v < V; ++v) {
      const __m256 x =
          v + 1 < V ? _mm256_loadu_ps(row + 8 * v) : _mm256_maskload_ps(row + 8 * v, mask);
      acc[v] = _mm256_add_ps(acc[v], x);
    }
  }
#pragma GCC unroll 8
  for (int v = 0; v + 1 < V; ++v) _mm256_storeu_ps(out + 8 * v, acc[v]);
  _mm256_maskstore_ps(out + 8 * (V - 1), mask, acc[V - 1]);
}

// ColumnSumsBlock<V> for V = vectors (1..8), found by counting down from 8.
template <int V = 8>
__attribute__((target("avx2,fma"))) void ColumnSumsOfWidth(int vectors, const float* a,
                                                           int64_t rows, int64_t ld, int tail,
                                                           float* out) {
  if constexpr (V > 1) {
    if (vectors < V) return ColumnSumsOfWidth<V - 1>(vectors, a, rows, ld, tail, out);
  }
  ColumnSumsBlock<V>(a, rows, ld, tail, out);
}

__attribute__((target("avx2,fma"))) void ColumnSumsAvx2(const float* a, int64_t rows, int64_t cols,
                                                        int64_t ld, float* out) {
  if (cols < 8) {  // one short column block (the value head, the policy's mean): no vector
    ColumnSumsGeneric(a, rows, cols, ld, out);
    return;
  }
  for (int64_t c = 0; c < cols; c += 64) {
    const int64_t width = std::min<int64_t>(64, cols - c);
    const int vectors = static_cast<int>((width + 7) / 8);
    const int tail = static_cast<int>(width - 8 * (vectors - 1));
    ColumnSumsOfWidth(vectors, a + c, rows, ld, tail, out + c);
  }
}

bool HasAvx2Fma() {
  static const bool has = __builtin_cpu_supports("avx2") && __builtin_cpu_supports("fma");
  return has;
}

}  // namespace

void TanhInPlace(float* x, int64_t n) {
  if (HasAvx2Fma()) {
    TanhAvx2(x, n);
  } else {
    TanhGeneric(x, n);
  }
}

void TanhBackward(const float* h, const float* dh, float* dz, int64_t n) {
  if (HasAvx2Fma()) {
    TanhBackwardAvx2(h, dh, dz, n);
  } else {
    TanhBackwardGeneric(h, dh, dz, n);
  }
}

void AdamStep(float* p, float* m, float* v, const float* g, int64_t n, float b1, float b2,
              float step, float inv_sqrt_bc2, float eps) {
  if (HasAvx2Fma()) {
    AdamAvx2<false>(p, m, v, g, n, b1, b2, step, inv_sqrt_bc2, eps);
  } else {
    AdamGeneric<false>(p, m, v, g, n, b1, b2, step, inv_sqrt_bc2, eps);
  }
}

double AdamStepAndSquaredNorm(float* p, float* m, float* v, const float* g, int64_t n, float b1,
                              float b2, float step, float inv_sqrt_bc2, float eps,
                              float grad_scale) {
  return HasAvx2Fma()
             ? AdamAvx2<true>(p, m, v, g, n, b1, b2, step, inv_sqrt_bc2, eps, grad_scale)
             : AdamGeneric<true>(p, m, v, g, n, b1, b2, step, inv_sqrt_bc2, eps, grad_scale);
}

double SquaredNorm(const float* g, int64_t n) { return SquaredNormOf<false>(g, n, 1.0f); }

double ScaleAndSquaredNorm(float* g, int64_t n, float scale) {
  return SquaredNormOf<true>(g, n, scale);
}

void ColumnSums(const float* a, int64_t rows, int64_t cols, int64_t ld, float* out) {
  if (HasAvx2Fma()) {
    ColumnSumsAvx2(a, rows, cols, ld, out);
  } else {
    ColumnSumsGeneric(a, rows, cols, ld, out);
  }
}

int64_t CountAbsAbove(const float* x, int64_t n, float threshold) {
  int64_t count = 0;
  for (int64_t i = 0; i < n; ++i) count += std::fabs(x[i]) > threshold ? 1 : 0;
  return count;
}

bool FastMathVectorised() { return HasAvx2Fma(); }

}  // namespace cotrain
