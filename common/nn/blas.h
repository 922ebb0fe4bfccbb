// Single-precision matrix products on row-major float buffers, straight into the BLAS that
// LibTorch itself calls (Debian: OpenBLAS, through libblas.so.3), found at run time. It skips
// LibTorch's per-call dispatch and checks, about 3 us per product: 16 products make a 64x64
// minibatch update, 10% of its time (docs/performance.md). Products of the 64-wide layers go to a
// register-blocked AVX2 kernel of this file instead (SmallSgemmInUse below). The hand-derived
// update (learner/fused_ppo.h) and the actor's inference (actor/sampler.h) use it; ModulePolicy
// (common/nn/torch_policy.h) uses LinearForwardAsLibTorch, which keeps LibTorch's arithmetic;
// everything else keeps LibTorch's ops.
#pragma once

namespace cotrain {

// C = op(A) op(B) + beta C, all row-major: op(A) is [m, k] (A is [m, k] when !trans_a, else a
// [k, m] buffer used transposed), op(B) is [k, n], C is [m, n]; lda, ldb, ldc are row strides in
// elements. beta 0 overwrites C (NaNs in it included).
void Sgemm(bool trans_a, bool trans_b, int m, int n, int k, const float* a, int lda, const float* b,
           int ldb, float beta, float* c, int ldc);

// One linear layer on `rows` inputs: y = x W^T + b, with x [rows, in] (row stride ldx), W the
// [out, in] row-major weight, b [out], y [rows, out] contiguous.
void LinearForward(const float* x, int ldx, int rows, int in, const float* w, const float* b,
                   int out, float* y);

// The same layer computed as LibTorch's torch::nn::Linear computes it on the CPU, bit for bit: b
// copied into every row of y, then the BLAS's sgemm ("T", "N", beta 1) exactly as at::addmm
// calls it (tests/nn/nn_test.cc checks the bits at the policies' shapes), without the
// dispatches. For inference that must give the numbers a LibTorch module gives (ModulePolicy).
void LinearForwardAsLibTorch(const float* x, int ldx, int rows, int in, const float* w,
                             const float* b, int out, float* y);

// True when Sgemm calls the BLAS directly (false: it falls back to LibTorch's addmm).
bool SgemmIsDirect();

// Products up to 64 outputs wide, or with an inner dimension up to 16, and beta 0 or 1, run in
// this project's AVX2 + FMA kernel (register blocks of 6 x 16, no packing) when the CPU has
// them: OpenBLAS spends more on packing and on its beta pass than on such products
// (docs/performance.md, "Small products"). SmallSgemmInUse says whether an output n wide with
// inner dimension k takes it; SetSmallSgemmEnabled(false) sends every product to the BLAS (tests
// and `cotrain bench learner` compare the two).
bool SmallSgemmInUse(int n, int k);
void SetSmallSgemmEnabled(bool enabled);

}  // namespace cotrain
