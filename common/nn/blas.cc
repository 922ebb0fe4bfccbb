#include "common/nn/blas.h"

#include <dlfcn.h>
#include <immintrin.h>
#include <torch/torch.h>

#include <algorithm>
#include <atomic>
#include <cstdint>
#include <cstring>
#include <vector>

#include "common/nn/fast_math.h"

namespace cotrain {

namespace {

// The Fortran BLAS interface (column-major; every argument by pointer).
using SgemmFn = void (*)(const char* transa, const char* transb, const int* m, const int* n,
                         const int* k, const float* alpha, const float* a, const int* lda,
                         const float* b, const int* ldb, const float* beta, float* c,
                         const int* ldc);

SgemmFn FindSgemm() {
  static const SgemmFn fn = reinterpret_cast<SgemmFn>(::dlsym(RTLD_DEFAULT, "sgemm_"));
  return fn;
}

std::atomic<bool> small_kernel_enabled{true};

// Lanes [0, w) of an 8-float mask (w in 1..8).
__attribute__((target("avx2,fma"))) inline __m256i LaneMask(int w) {
  return _mm256_cmpgt_epi32(_mm256_set1_epi32(w), _mm256_setr_epi32(0, 1, 2, 3, 4, 5, 6, 7));
}

// C[R rows, 8 V columns] = beta C + op(A) B over k, in registers: 2 V R accumulators (R <= 6,
// V <= 2: at most 12, with the two B vectors and the broadcast 15 of the 16 ymm registers). The
// last vector stores only `mask`'s lanes when kMasked. A[r, p] is a[r lda + p], or a[p lda + r]
// when kTransA; B[p, j] is b[p ldb + j]. No packing: B's rows are contiguous, and a block of
// them (16 x k floats) stays in L1 while the block row of A streams by.
template <bool kTransA, int R, int V, bool kMasked>
__attribute__((target("avx2,fma"))) inline void Block(int k, const float* a, int lda,
                                                      const float* b, int ldb, bool accumulate,
                                                      float* c, int ldc, __m256i mask) {
  __m256 acc[R][V];
#pragma GCC unroll 6
  for (int r = 0; r < R; ++r) {
#pragma GCC unroll 2
    for (int v = 0; v < V; ++v) acc[r][v] = _mm256_setzero_ps();
  }
  for (int p = 0; p < k; ++p) {
    const float* bp = b + static_cast<int64_t>(p) * ldb;
    __m256 bv[V];
#pragma GCC unroll 2
    for (int v = 0; v < V; ++v) {
      bv[v] = (kMasked && v == V - 1) ? _mm256_maskload_ps(bp + 8 * v, mask)
                                      : _mm256_loadu_ps(bp + 8 * v);
    }
#pragma GCC unroll 6
    for (int r = 0; r < R; ++r) {
      const __m256 ar = _mm256_broadcast_ss(kTransA ? a + static_cast<int64_t>(p) * lda + r
                                                    : a + static_cast<int64_t>(r) * lda + p);
#pragma GCC unroll 2
      for (int v = 0; v < V; ++v) acc[r][v] = _mm256_fmadd_ps(ar, bv[v], acc[r][v]);
    }
  }
#pragma GCC unroll 6
  for (int r = 0; r < R; ++r) {
    float* cr = c + static_cast<int64_t>(r) * ldc;
#pragma GCC unroll 2
    for (int v = 0; v < V; ++v) {
      const bool masked = kMasked && v == V - 1;
      __m256 out = acc[r][v];
      if (accumulate) {
        out = _mm256_add_ps(
            out, masked ? _mm256_maskload_ps(cr + 8 * v, mask) : _mm256_loadu_ps(cr + 8 * v));
      }
      if (masked) {
        _mm256_maskstore_ps(cr + 8 * v, mask, out);
      } else {
        _mm256_storeu_ps(cr + 8 * v, out);
      }
    }
  }
}

// The last rows (< 6) of a column block: Block for R = rows, found by counting down from 5.
template <bool kTransA, int V, bool kMasked, int R = 5>
__attribute__((target("avx2,fma"))) inline void TailBlock(int rows, int k, const float* a, int lda,
                                                          const float* b, int ldb, bool accumulate,
                                                          float* c, int ldc, __m256i mask) {
  if constexpr (R > 0) {
    if (rows == R) {
      Block<kTransA, R, V, kMasked>(k, a, lda, b, ldb, accumulate, c, ldc, mask);
    } else {
      TailBlock<kTransA, V, kMasked, R - 1>(rows, k, a, lda, b, ldb, accumulate, c, ldc, mask);
    }
  }
}

// Every block row of one column block (V vectors wide) of C.
template <bool kTransA, int V, bool kMasked>
__attribute__((target("avx2,fma"))) void ColumnBlock(int m, int k, const float* a, int lda,
                                                     const float* b, int ldb, bool accumulate,
                                                     float* c, int ldc, __m256i mask) {
  const auto a_at = [&](int i) { return kTransA ? a + i : a + static_cast<int64_t>(i) * lda; };
  int i = 0;
  for (; i + 6 <= m; i += 6) {
    Block<kTransA, 6, V, kMasked>(k, a_at(i), lda, b, ldb, accumulate,
                                  c + static_cast<int64_t>(i) * ldc, ldc, mask);
  }
  TailBlock<kTransA, V, kMasked>(m - i, k, a_at(i), lda, b, ldb, accumulate,
                                 c + static_cast<int64_t>(i) * ldc, ldc, mask);
}

// Row-major C = op(A) B + beta C with beta 0 or 1, column blocks of 16, then 8, then a masked one.
template <bool kTransA>
__attribute__((target("avx2,fma"))) void SmallSgemm(int m, int n, int k, const float* a, int lda,
                                                    const float* b, int ldb, bool accumulate,
                                                    float* c, int ldc) {
  const __m256i all = _mm256_set1_epi32(-1);
  int j = 0;
  for (; j + 16 <= n; j += 16) {
    ColumnBlock<kTransA, 2, false>(m, k, a, lda, b + j, ldb, accumulate, c + j, ldc, all);
  }
  const int rest = n - j;
  if (rest > 8) {
    ColumnBlock<kTransA, 2, true>(m, k, a, lda, b + j, ldb, accumulate, c + j, ldc,
                                  LaneMask(rest - 8));
  } else if (rest == 8) {
    ColumnBlock<kTransA, 1, false>(m, k, a, lda, b + j, ldb, accumulate, c + j, ldc, all);
  } else if (rest > 0) {
    ColumnBlock<kTransA, 1, true>(m, k, a, lda, b + j, ldb, accumulate, c + j, ldc, LaneMask(rest));
  }
}

// Where the kernel above beats OpenBLAS on this machine (docs/performance.md, "Small products"):
// outputs up to 64 wide, whose packing and beta pass cost OpenBLAS more than the product, and any
// product with a short inner dimension. Wider ones (paper.yaml's 256) stay with the BLAS.
bool UseSmallKernel(int n, int k, float beta) {
  return (beta == 0.0f || beta == 1.0f) && (n <= 64 || k <= 16) &&
         small_kernel_enabled.load(std::memory_order_relaxed) && FastMathVectorised();
}

}  // namespace

void SetSmallSgemmEnabled(bool enabled) { small_kernel_enabled.store(enabled); }

bool SmallSgemmInUse(int n, int k) { return UseSmallKernel(n, k, 0.0f); }

namespace {

// Sgemm's product in the BLAS LibTorch calls (or, without one, LibTorch's addmm): never the small
// kernel, so that LinearForwardAsLibTorch keeps LibTorch's arithmetic.
void BlasSgemm(bool trans_a, bool trans_b, int m, int n, int k, const float* a, int lda,
               const float* b, int ldb, float beta, float* c, int ldc) {
  if (SgemmFn fn = FindSgemm()) {
    // Row-major C = op(A) op(B) is column-major C^T = op(B)^T op(A)^T: the same buffers, the
    // operands swapped.
    const float one = 1.0f;
    float beta_blas = beta;
    if (beta == 0.0f) {
      // OpenBLAS zeroes C for beta 0 in a pass of its own (sgemm_beta_ZEN, 4% of paper.yaml's
      // learner samples) and then adds the product to it; a memset of the rows and beta 1 does
      // the same additions onto the same zeros, faster.
      for (int r = 0; r < m; ++r)
        std::memset(c + static_cast<int64_t>(r) * ldc, 0, sizeof(float) * n);
      beta_blas = 1.0f;
    }
    fn(trans_b ? "T" : "N", trans_a ? "T" : "N", &n, &m, &k, &one, b, &ldb, a, &lda, &beta_blas, c,
       &ldc);
    return;
  }
  torch::NoGradGuard ng;
  const auto view = [](const float* p, int rows, int cols, int ld) {
    return torch::from_blob(const_cast<float*>(p), {rows, cols}, {ld, 1}, torch::kFloat32);
  };
  const torch::Tensor ta = trans_a ? view(a, k, m, lda).t() : view(a, m, k, lda);
  const torch::Tensor tb = trans_b ? view(b, n, k, ldb).t() : view(b, k, n, ldb);
  torch::Tensor tc = view(c, m, n, ldc);
  if (beta == 0.0f) tc.zero_();
  tc.addmm_(ta, tb, beta == 0.0f ? 1.0f : beta, 1.0f);
}

}  // namespace

void Sgemm(bool trans_a, bool trans_b, int m, int n, int k, const float* a, int lda, const float* b,
           int ldb, float beta, float* c, int ldc) {
  if (m == 0 || n == 0) return;
  if (UseSmallKernel(n, k, beta)) {
    const bool accumulate = beta == 1.0f;
    if (trans_b) {
      // op(B) = B^T with B [n, k]: its [k, n] transpose, row-major, in a buffer of this thread
      // (k x n floats, 1/m of the product's work).
      thread_local std::vector<float> bt;
      bt.resize(static_cast<size_t>(k) * n);
      for (int j = 0; j < n; ++j) {
        const float* row = b + static_cast<int64_t>(j) * ldb;
        for (int p = 0; p < k; ++p) bt[static_cast<size_t>(p) * n + j] = row[p];
      }
      b = bt.data();
      ldb = n;
    }
    if (trans_a) {
      SmallSgemm<true>(m, n, k, a, lda, b, ldb, accumulate, c, ldc);
    } else {
      SmallSgemm<false>(m, n, k, a, lda, b, ldb, accumulate, c, ldc);
    }
    return;
  }
  BlasSgemm(trans_a, trans_b, m, n, k, a, lda, b, ldb, beta, c, ldc);
}

namespace {

// y[r, :] = b for every row: the bias a linear layer's product is then added onto (beta 1).
void FillRows(const float* b, int rows, int out, float* y) {
  for (int r = 0; r < rows; ++r) std::copy(b, b + out, y + static_cast<int64_t>(r) * out);
}

}  // namespace

void LinearForward(const float* x, int ldx, int rows, int in, const float* w, const float* b,
                   int out, float* y) {
  FillRows(b, rows, out, y);
  Sgemm(false, true, rows, out, in, x, ldx, w, in, 1.0f, y, out);
}

void LinearForwardAsLibTorch(const float* x, int ldx, int rows, int in, const float* w,
                             const float* b, int out, float* y) {
  if (rows == 0 || out == 0) return;
  FillRows(b, rows, out, y);
  // at::addmm's call for a row-major [rows, out] result: the bias copied in, then sgemm with
  // beta 1, "T" for W and "N" for x as the column-major BLAS sees them; the same as Sgemm's.
  BlasSgemm(false, true, rows, out, in, x, ldx, w, in, 1.0f, y, out);
}

bool SgemmIsDirect() { return FindSgemm() != nullptr; }

}  // namespace cotrain
