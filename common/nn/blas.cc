#include "common/nn/blas.h"

#include <dlfcn.h>
#include <torch/torch.h>

#include <algorithm>
#include <cstdint>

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

}  // namespace

void Sgemm(bool trans_a, bool trans_b, int m, int n, int k, const float* a, int lda, const float* b,
           int ldb, float beta, float* c, int ldc) {
  if (m == 0 || n == 0) return;
  if (SgemmFn fn = FindSgemm()) {
    // Row-major C = op(A) op(B) is column-major C^T = op(B)^T op(A)^T: the same buffers, the
    // operands swapped.
    const float one = 1.0f;
    fn(trans_b ? "T" : "N", trans_a ? "T" : "N", &n, &m, &k, &one, b, &ldb, a, &lda, &beta, c,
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

void LinearForward(const float* x, int ldx, int rows, int in, const float* w, const float* b,
                   int out, float* y) {
  for (int r = 0; r < rows; ++r) std::copy(b, b + out, y + static_cast<int64_t>(r) * out);
  Sgemm(false, true, rows, out, in, x, ldx, w, in, 1.0f, y, out);
}

bool SgemmIsDirect() { return FindSgemm() != nullptr; }

}  // namespace cotrain
